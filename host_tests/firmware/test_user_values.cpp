// Issue #20, hostile inputs of the TOML files (run config, params, calibration): a huge value is
// echoed cut, with its length; nesting is bounded before toml++ parses; a byte order mark is
// skipped; a file far larger than ours is refused unread.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/firmware/io/calibration_file.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/shown.hpp"
#include "ahrs/firmware/io/toml_precheck.hpp"
#include "ahrs/firmware/run/config.hpp"

using namespace ahrs::firmware;

namespace {

const std::string kBig(1024 * 1024, 'v');  // 1 MB (10 MB once: RunConfigErrorsShowAHugeValueCut)
const std::string kBigShown = std::string(80, 'v') + "... (1048576 bytes)";

std::string config_error(const std::string& text) {
  run::RunConfig c;
  return run::load_config_string(text, "c.toml", c);
}

std::string params_error(const std::string& text) {
  ahrs::core::EstimatorParams p;
  std::string err;
  EXPECT_FALSE(io::parse_params_text("p.toml", text, p, err)) << text.substr(0, 200);
  return err;
}

std::string calibration_error(const std::string& text) {
  io::CalibrationFile c;
  std::string err;
  EXPECT_FALSE(io::parse_calibration_text("cal.toml", text, c, err)) << text.substr(0, 200);
  return err;
}

// The error is short and shows the value cut, with its length.
void expect_cut(const std::string& err, const std::string& what) {
  EXPECT_LT(err.size(), 1000u) << what << ": " << err.substr(0, 300) << "...";
  EXPECT_NE(err.find(kBigShown), std::string::npos) << what << ": " << err.substr(0, 300);
}

// [[a]], [[a.a]], ... down to `levels` parts: toml++ took 55 s and 204 MB on 10,000 of them.
std::string nested_headers(std::size_t levels) {
  std::string t, name = "a";
  for (std::size_t k = 0; k < levels; ++k) {
    t += "[[" + name + "]]\n";
    name += ".a";
  }
  return t;
}

}  // namespace

TEST(Shown, ShortValuesAsTheyAreLongOnesCutWithTheirLength) {
  EXPECT_EQ(io::shown("sim-spi:x.csv"), "sim-spi:x.csv");
  EXPECT_EQ(io::shown(std::string(80, 'x')), std::string(80, 'x'));
  EXPECT_EQ(io::shown(std::string(81, 'x')), std::string(80, 'x') + "... (81 bytes)");
  EXPECT_EQ(io::shown(kBig), kBigShown);
  EXPECT_EQ(io::shown(std::string(10 * 1024 * 1024, 'v')), std::string(80, 'v') + "... (10485760 bytes)");
  // a terminal escape cannot reach the terminal; a UTF-8 character is not cut in two
  EXPECT_EQ(io::shown("a\x1b[2Jb\tc\n"), "a\\x1b[2Jb\\tc\\n");
  EXPECT_EQ(io::shown(std::string(79, 'x') + "\xC3\xA9" + "yy"), std::string(79, 'x') + "... (83 bytes)");
  EXPECT_EQ(io::shown(std::string(78, 'x') + "\xC3\xA9" + "yy"),
            std::string(78, 'x') + "\xC3\xA9... (82 bytes)");
  // a whole message: each long word cut, then the message bounded
  EXPECT_EQ(io::shown_message("--seed: Value " + kBig + " could not be converted"),
            "--seed: Value " + kBigShown + " could not be converted");
  std::string words;
  for (int i = 0; i < 10000; ++i) words += "word ";
  for (int i = 0; i < 10000; ++i) words += "word ";
  const std::string m = io::shown_message(words);
  EXPECT_LT(m.size(), 8300u);
  EXPECT_NE(m.find("... (100000 bytes)"), std::string::npos) << m.substr(m.size() - 40);
  const std::string path = "/" + std::string(200, 'p') + "/rec.csv: cannot open";
  EXPECT_EQ(io::shown_message(path), path) << "a long path is no huge value";
}

// Each string the run config echoes, 10 MB long: the message shows 80 bytes and the length.
TEST(UserValues, RunConfigErrorsShowAHugeValueCut) {
  const std::vector<std::pair<const char*, const char*>> keys = {
      {"device", "device"},      {"device", "drdy"},         {"output", "protocol"}, {"output", "web"},
      {"output", "attitude"},    {"recording", "on_error"},  {"estimator", "kind"},  {"estimator", "frame"},
      {"estimator", "vertical"}, {"estimator", "regulator"}, {"estimator", "params"}};
  for (const auto& [section, key] : keys)
    expect_cut(config_error(std::string("[") + section + "]\n" + key + " = \"" + kBig + "\"\n"),
               std::string(section) + "." + key);
  expect_cut(config_error("[output]\n" + kBig + " = 1\n"), "an unknown key");
  const std::string err =
      config_error("[output]\nprotocol = \"" + std::string(10 * 1024 * 1024, 'v') + "\"\n");
  EXPECT_EQ(err, "c.toml:2:12: output.protocol: protocol '" + std::string(80, 'v') +
                     "... (10485760 bytes)' is not one of " + ahrs::firmware::run::encoder_names() +
                     " (comma-separated), or none");
  expect_cut(config_error("[" + kBig + "]\n"), "an unknown section");
  // the parts of a spec: an I2C address, a drdy line, a web port
  const std::string big_num(1024 * 1024, '9');
  run::DeviceSpec d;
  EXPECT_NE(run::parse_device("i2c:/dev/i2c-1:" + big_num, d).find("... (1048576 bytes)' is not in"),
            std::string::npos);
  run::DrdySpec r;
  EXPECT_LT(run::parse_drdy("gpio:chip:" + big_num, r).size(), 1000u);
  run::ListenAddress a;
  EXPECT_LT(run::parse_listen_address("127.0.0.1:" + big_num, a).size(), 1000u);
}

TEST(UserValues, ParamsAndCalibrationErrorsShowAHugeValueCut) {
  expect_cut(params_error("estimator = \"" + kBig + "\"\n"), "estimator");
  expect_cut(params_error("[ekf]\nframe = \"" + kBig + "\"\n"), "ekf.frame");
  expect_cut(params_error("[compensator]\nregulator = \"" + kBig + "\"\n"), "compensator.regulator");
  expect_cut(params_error("[robust]\n" + kBig + " = 1\n"), "an unknown [robust] key");
  expect_cut(params_error(kBig + " = 1\n"), "an unknown key");
  expect_cut(calibration_error("format_version = 1\n" + kBig + " = 1\n"), "an unknown key");
  expect_cut(calibration_error("format_version = 1\n[gyro]\n" + kBig + " = 1\n"), "an unknown [gyro] key");
  // a path that cannot be opened
  std::string err;
  ahrs::core::EstimatorParams p;
  EXPECT_FALSE(io::load_params_file("/" + kBig, p, err));
  EXPECT_LT(err.size(), 1000u);
  EXPECT_NE(err.find("... (1048577 bytes): cannot open"), std::string::npos) << err.substr(0, 300);
}

// The generated input of the issue, at 2,000 levels (4 MB): refused at the 17th header.
TEST(TomlNesting, DeepTableHeadersAreRefusedBeforeParsing) {
  const std::string deep = nested_headers(2000);
  EXPECT_EQ(config_error(deep).rfind(
                "c.toml:17:34: a table name of more than 16 dotted parts (refused before parsing)", 0),
            0u)
      << config_error(deep);
  EXPECT_EQ(params_error(deep).rfind("p.toml:17:34: a table name of more than 16 dotted parts", 0), 0u)
      << params_error(deep);
  EXPECT_EQ(calibration_error("format_version = 1\n" + deep)
                .rfind("cal.toml:18:34: a table name of more than 16", 0),
            0u);
  // 16 parts pass the pre-check (and then meet the schema)
  EXPECT_EQ(io::toml_precheck("x", nested_headers(16)), "");
  EXPECT_EQ(io::toml_precheck("x", "[ \"a.b\" . 'c' . d ]\n"), "") << "quoted parts hold dots";
}

TEST(TomlNesting, DeepDottedKeysAndValuesAreRefusedBeforeParsing) {
  std::string key = "a";
  for (int k = 1; k < 10000; ++k) key += ".a";
  EXPECT_EQ(config_error(key + " = 1\n"),
            "c.toml:1:32: a key of more than 16 dotted parts (refused before parsing)");
  EXPECT_EQ(params_error("[robust]\n" + key + " = 1\n").rfind("p.toml:2:32: a key of more than 16", 0), 0u);
  const std::string inline_key = config_error("[output]\nx = { y = 1, " + key + " = 2 }\n");
  EXPECT_EQ(inline_key.rfind("c.toml:2:45: a key of more than 16", 0), 0u)
      << "a key inside an inline table: " << inline_key;
  const std::string arrays = "x = " + std::string(10000, '[') + std::string(10000, ']') + "\n";
  EXPECT_EQ(config_error(arrays),
            "c.toml:1:21: arrays and inline tables nested more than 16 deep (refused before parsing)");
  std::string tables = "x = ";
  for (int k = 0; k < 10000; ++k) tables += "{a=";
  EXPECT_EQ(
      config_error(tables + "1\n").rfind("c.toml:1:53: arrays and inline tables nested more than 16 deep", 0),
      0u);
  // the mount matrix (an array of arrays over several lines) and strings holding brackets pass
  EXPECT_EQ(io::toml_precheck(
                "x", "matrix = [\n  [1, 0, 0],\n  [0, 1, 0],\n  [0, 0, 1],\n]\ns = \"[[[[[[[[[[[[[[[[[[\"\n"),
            "");
}

// A byte order mark (Windows editors write one) before the first line is skipped.
TEST(TomlByteOrderMark, IsSkippedInEveryFile) {
  const std::string bom = "\xEF\xBB\xBF";
  run::RunConfig c;
  EXPECT_EQ(run::load_config_string(bom + "[output]\nrate_hz = 10\n", "c.toml", c), "");
  EXPECT_EQ(c.output_rate_hz, 10.0);
  ahrs::core::EstimatorParams p;
  std::string err;
  EXPECT_TRUE(io::parse_params_text("p.toml", bom + "estimator = \"ekf\"\n", p, err)) << err;
  EXPECT_EQ(p.kind, ahrs::core::EstimatorKind::Ekf);
  io::CalibrationFile cal;
  EXPECT_TRUE(io::parse_calibration_text("cal.toml", bom + "format_version = 1\n", cal, err)) << err;
  // elsewhere it is a non-ASCII character as before
  EXPECT_EQ(config_error("[output]\n" + bom + "rate_hz = 10\n").rfind("c.toml:2:1: a non-ASCII character", 0),
            0u);
}

TEST(TomlFiles, AFileFarLargerThanOursIsRefusedUnread) {
  const std::string path = ::testing::TempDir() + "/ahrs_user_values_big.toml";
  {
    std::ofstream o(path, std::ios::binary);
    o << "[output]\nprotocol = \"" << std::string(io::kTomlMaxFileBytes, 'x') << "\"\n";
  }
  run::RunConfig c;
  const std::string err = run::load_config_file(path, c);
  EXPECT_NE(err.find(path + ": more than 1048576 bytes"), std::string::npos) << err.substr(0, 300);
  EXPECT_LT(err.size(), 400u);
  std::remove(path.c_str());
}
