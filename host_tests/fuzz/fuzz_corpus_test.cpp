// Every fuzz target over its seed corpus (corpus/NAME/), the decoders against known frames, and
// the regression inputs of what fuzzing found. A target aborts when a property fails.
#include <cmath>
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <random>
#include <fstream>
#include <iterator>
#include <span>
#include <string>
#include <vector>

#include "ahrs/firmware/io/calibration_file.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/text_escape.hpp"
#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/sim_device.hpp"
#include "ahrs/firmware/run/telemetry.hpp"
#include "decoders.hpp"
#include "targets.hpp"

namespace ahrs::fuzz {
namespace {

namespace fs = std::filesystem;

std::vector<std::uint8_t> read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// Runs `target` over corpus/<name>/*; returns the number of inputs.
std::size_t replay_corpus(const char* name, int (*target)(const std::uint8_t*, std::size_t)) {
  std::size_t n = 0;
  const fs::path dir = fs::path(AHRS_FUZZ_CORPUS_DIR) / name;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    const std::vector<std::uint8_t> b = read_bytes(e.path());
    SCOPED_TRACE(e.path().string());
    EXPECT_EQ(target(b.data(), b.size()), 0);
    ++n;
  }
  return n;
}

int run_text(int (*target)(const std::uint8_t*, std::size_t), const std::string& s) {
  return target(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
}

TEST(FuzzCorpus, ReplayCsv) { EXPECT_GE(replay_corpus("replay_csv", fuzz_replay_csv), 5u); }
TEST(FuzzCorpus, ReplayCsvGzip) { EXPECT_GE(replay_corpus("replay_csv_gzip", fuzz_replay_csv_gzip), 3u); }
TEST(FuzzCorpus, RunConfig) { EXPECT_GE(replay_corpus("run_config", fuzz_run_config), 3u); }
TEST(FuzzCorpus, Params) { EXPECT_GE(replay_corpus("params", fuzz_params), 3u); }
TEST(FuzzCorpus, Calibration) { EXPECT_GE(replay_corpus("calibration", fuzz_calibration), 3u); }
TEST(FuzzCorpus, CliSpecs) { EXPECT_GE(replay_corpus("cli_specs", fuzz_cli_specs), 5u); }
TEST(FuzzCorpus, TomlStrings) { EXPECT_GE(replay_corpus("toml_strings", fuzz_toml_strings), 5u); }
TEST(FuzzCorpus, MavlinkIn) { EXPECT_GE(replay_corpus("mavlink_in", fuzz_mavlink_in), 6u); }
// The seeds of mavlink_in mutated from a fixed seed (byte flips, insertions, deletions, splices of
// two seeds), 20000 inputs: deterministic, so also a regression test between libFuzzer runs.
TEST(FuzzCorpus, MavlinkInSeededMutations) {
  std::vector<std::vector<std::uint8_t>> seeds;
  for (const auto& e : fs::directory_iterator(fs::path(AHRS_FUZZ_CORPUS_DIR) / "mavlink_in"))
    if (e.is_regular_file()) seeds.push_back(read_bytes(e.path()));
  ASSERT_GE(seeds.size(), 6u);
  std::mt19937 rng(1);
  for (int i = 0; i < 20000; ++i) {
    std::vector<std::uint8_t> b = seeds[rng() % seeds.size()];
    const int edits = 1 + static_cast<int>(rng() % 8);
    for (int k = 0; k < edits && !b.empty(); ++k) {
      const std::size_t at = rng() % b.size();
      switch (rng() % 4) {
        case 0:
          b[at] = static_cast<std::uint8_t>(rng());
          break;
        case 1:
          b.insert(b.begin() + static_cast<std::ptrdiff_t>(at), static_cast<std::uint8_t>(rng()));
          break;
        case 2:
          b.erase(b.begin() + static_cast<std::ptrdiff_t>(at));
          break;
        default: {
          const std::vector<std::uint8_t>& o = seeds[rng() % seeds.size()];
          b.insert(b.begin() + static_cast<std::ptrdiff_t>(at), o.begin(), o.end());
        }
      }
    }
    ASSERT_EQ(fuzz_mavlink_in(b.data(), b.size()), 0);
  }
}
TEST(FuzzCorpus, MagFit) { EXPECT_GE(replay_corpus("mag_fit", fuzz_mag_fit), 4u); }
// fuzz_mag_fit on inputs from a fixed seed (random bytes of both decodings, and field samples on a
// sphere, a plane, a line and one point with noise): deterministic and short.
TEST(FuzzCorpus, MagFitSeededInputs) {
  std::mt19937 rng(20261222);
  for (int n = 0; n < 60; ++n) {
    std::vector<std::uint8_t> b(1 + 12 * (20 + rng() % 300));
    for (std::uint8_t& x : b) x = static_cast<std::uint8_t>(rng());
    const int shape = n % 5;  // 0: random bytes; 1 sphere, 2 plane, 3 line, 4 one point (int16 records)
    if (shape > 0) {
      b[0] = static_cast<std::uint8_t>(1u | (rng() & 2u));
      std::normal_distribution<double> g(0.0, 1.0);
      for (std::size_t i = 1; i + 12 <= b.size(); i += 12) {
        double v[3] = {g(rng), g(rng), g(rng)};
        const double r = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) + 1e-9;
        for (double& x : v) x = 50.0 * x / r;
        if (shape == 2) v[2] = 0.0;
        if (shape == 3) v[1] = v[2] = 0.0;
        if (shape == 4) v[0] = v[1] = v[2] = 20.0;
        const double off[3] = {25.0, -15.0, 10.0};
        for (int k = 0; k < 3; ++k) {
          const auto q = static_cast<std::int16_t>(std::lround((v[k] + off[k] + 0.3 * g(rng)) / 0.005));
          std::memcpy(&b[i + 2 * static_cast<std::size_t>(k)], &q, 2);
        }
      }
    }
    SCOPED_TRACE(n);
    EXPECT_EQ(fuzz_mag_fit(b.data(), b.size()), 0);
  }
}
TEST(FuzzCorpus, Telemetry) { EXPECT_GE(replay_corpus("telemetry", fuzz_telemetry), 3u); }
TEST(FuzzCorpus, Http) {
#ifdef AHRS_TEST_UNDER_EMULATOR
  // The target starts the live view's server threads: qemu-user hangs (aarch64) or crashes (arm) in
  // pthread_create on this workplace's kernel (docs/known-limits.md), as for firmware_web_test.
  GTEST_SKIP() << "qemu-user: no server threads";
#else
  EXPECT_GE(replay_corpus("http", fuzz_http), 8u);
#endif
}

// ---- the decoders reject what is wrong --------------------------------------------------------

TEST(FuzzDecoders, Crc16CheckValue) {
  const std::string s = "123456789";
  EXPECT_EQ(crc16_mcrf4xx({reinterpret_cast<const std::uint8_t*>(s.data()), s.size()}), 0x6F91);
}

TEST(FuzzDecoders, MavlinkFrameAcceptedThenEachCorruptionRefused) {
  firmware::run::MavlinkEncoder enc(7, 9);
  core::AttitudeReport r;
  r.rpy_rad = {0.1f, -0.2f, 3.0f};
  std::array<std::uint8_t, firmware::run::mavlink::kMaxFrame> buf{};
  const std::size_t n = enc.attitude(buf, 1234, r);
  MavlinkFrame f;
  ASSERT_EQ(parse_mavlink({buf.data(), n}, f), "");
  EXPECT_EQ(f.msgid, 30u);
  EXPECT_EQ(f.u32(0), 1234u);
  EXPECT_EQ(f.sysid, 7);
  EXPECT_EQ(f.compid, 9);
  for (std::size_t i : {std::size_t{0}, std::size_t{1}, std::size_t{7}, std::size_t{12}, n - 1}) {
    std::array<std::uint8_t, firmware::run::mavlink::kMaxFrame> bad = buf;
    bad[i] = static_cast<std::uint8_t>(bad[i] ^ 0x01);
    EXPECT_NE(parse_mavlink({bad.data(), n}, f), "") << "byte " << i;
  }
  EXPECT_NE(parse_mavlink({buf.data(), n - 1}, f), "");
}

TEST(FuzzDecoders, NmeaChecksumLengthAndReservedCharacters) {
  NmeaSentence s;
  EXPECT_EQ(parse_nmea("$HCHDT,12.5,T*1F\r\n", s), "");  // checksum by hand: XOR of HCHDT,12.5,T
  EXPECT_EQ(s.address, "HCHDT");
  ASSERT_EQ(s.fields.size(), 2u);
  EXPECT_EQ(s.fields[0], "12.5");
  EXPECT_NE(parse_nmea("$HCHDT,12.5,T*1E\r\n", s), "");
  EXPECT_NE(parse_nmea("$HCHDT,12.5,T*1f\r\n", s), "");
  EXPECT_NE(parse_nmea("$HCHDT,12.5,T*1F\n", s), "");
  EXPECT_NE(parse_nmea("$HCH!T,12.5,T*1F\r\n", s), "");
  EXPECT_NE(parse_nmea("$P," + std::string(80, '1') + "*00\r\n", s), "");
}

TEST(FuzzDecoders, TextLineAndNumbers) {
  std::vector<std::pair<std::string, std::string>> kv;
  EXPECT_EQ(parse_text_line("a=1 b=x\n", kv), "");
  EXPECT_EQ(kv.size(), 2u);
  EXPECT_NE(parse_text_line("a=1  b=x\n", kv), "");
  EXPECT_NE(parse_text_line("a=1 b=x", kv), "");
  EXPECT_NE(parse_text_line("a=1 b=\n", kv), "");
  double v = 0.0;
  EXPECT_TRUE(parse_fixed("-12.50", 2, v));
  EXPECT_EQ(v, -12.5);
  EXPECT_FALSE(parse_fixed("-12.5", 2, v));
  EXPECT_FALSE(parse_fixed("1e3", -1, v));
  EXPECT_FALSE(parse_fixed("nan", -1, v));
  EXPECT_FALSE(parse_fixed("12.", -1, v));
}

// ---- what fuzzing found ----------------------------------------------------------------------

// toml++ asserted (SIGABRT, exit 134) on a table header that starts with a character a key cannot
// start with; the config and params readers must report it with file:line:column instead.
TEST(FuzzFinding, ConfigTableHeaderWithANonKeyCharacterIsAnErrorNotAnAbort) {
  firmware::run::RunConfig cfg;
  const std::string err = firmware::run::load_config_string("[device]\n[+kf]\n", "bad.toml", cfg);
  EXPECT_EQ(err.rfind("bad.toml:2:2: ", 0), 0u) << err;
  EXPECT_EQ(run_text(fuzz_run_config, "[+kf]\n"), 0);
}

// The same class: toml++ asserts in parse_value ("[0, 0,}") and parse_time (a date-time whose
// time part runs into a string); each must be a file:line:column error of every TOML reader.
TEST(FuzzFinding, TomlValueAndTimeAssertionsAreErrorsNotAborts) {
  const std::string texts[] = {"x = [0, 0,}\n",
                               "\neate =0026-06-16T\"2026-06-!6T22:41:006r16T22:41:0Z\"\nte2mperature"};
  for (const std::string& text : texts) {
    firmware::run::RunConfig cfg;
    const std::string err = firmware::run::load_config_string(text, "bad.toml", cfg);
    EXPECT_EQ(err.rfind("bad.toml:", 0), 0u) << err;
    EXPECT_EQ(run_text(fuzz_params, text), 0);
    EXPECT_EQ(run_text(fuzz_calibration, text), 0);
  }
}

// toml++ 3.3 also reached __builtin_unreachable (UBSan) on a non-ASCII character inside a literal
// string when the line before it was malformed (found by the CI fuzz stage, target calibration):
// the pre-check now accepts non-ASCII in comments only.
TEST(FuzzFinding, NonAsciiInsideAStringOnAMalformedLineIsAnError) {
  const std::string text = "ooooooorsion = 2oooooooo1ooooo\x04ooooofo'etroorsio\xd1\x96" "formaoofg'etr/aoon1]o\n";
  firmware::io::CalibrationFile c;
  std::string err;
  EXPECT_FALSE(firmware::io::parse_calibration_text("bad.toml", text, c, err));
  EXPECT_NE(err.find("only ASCII is accepted outside comments"), std::string::npos) << err;
  EXPECT_EQ(run_text(fuzz_calibration, text), 0);
  firmware::run::RunConfig cfg;
  EXPECT_NE(firmware::run::load_config_string("# µT in a comment is fine\n", "ok.toml", cfg).find("ok.toml"), 0u);
}

TEST(FuzzFinding, ParamsTableHeaderWithANonKeyCharacterIsAnErrorNotAnAbort) {
  core::EstimatorParams p = firmware::io::default_params();
  std::string err;
  EXPECT_FALSE(firmware::io::parse_params_text("bad.params", "estimator = \"ekf\"\n[+kf]\nx = 1\n", p, err));
  EXPECT_EQ(err.rfind("bad.params:2:2", 0), 0u) << err;
  EXPECT_EQ(run_text(fuzz_params, "estimator = \"ekf\"\n[+kf]\nsigma_g_\x87" "ads = 1.01\n"), 0);
}

// The CI fuzz stage (fuzz_calibration, a seed with `offset_ms2 = [0.05, -0.0, 0.2]`): the writer
// printed the float -0 as "-0", which TOML reads as the integer 0, so format -> parse -> format lost
// the sign. Numbers are now written as TOML floats that read back to the same value.
TEST(FuzzFinding, CalibrationNegativeZeroSurvivesTheRoundTrip) {
  const std::string text =
      "format_version = 1\n[accel]\noffset_ms2 = [0.05, -0.0, 0.2]\n"
      "matrix = [[1.01, 0.002, 0], [0, 0.99, 0.001], [0, 0, 1.0]]\nresidual_ms2 = 0.004\nposes = 6\n";
  firmware::io::CalibrationFile c;
  std::string err;
  ASSERT_TRUE(firmware::io::parse_calibration_text("neg0.toml", text, c, err)) << err;
  ASSERT_TRUE(std::signbit(c.cal.acc_offset_ms2[1]));
  const std::string once = firmware::io::format_calibration(c);
  EXPECT_NE(once.find("offset_ms2 = [0.0500000007, -0.0, 0.200000003]"), std::string::npos) << once;
  firmware::io::CalibrationFile d;
  ASSERT_TRUE(firmware::io::parse_calibration_text("formatted", once, d, err)) << err;
  EXPECT_TRUE(std::signbit(d.cal.acc_offset_ms2[1]));
  EXPECT_EQ(firmware::io::format_calibration(d), once);
  EXPECT_EQ(d.cal.acc_matrix[2][2], 1.0f);
  EXPECT_EQ(run_text(fuzz_calibration, text), 0);
}

// A clean-clone CI run (main 023ae03, fuzz_calibration, 10 random seconds): a calibration whose
// [device] bus held a control character (read from `bus = "sim\u0005..."`) was written raw, and the
// formatted file did not parse ("unescaped control characters other than TAB are explicitly
// prohibited"). Every string the writers emit is now escaped (io::toml_string).
TEST(FuzzFinding, CalibrationStringWithAControlCharacterReadsBack) {
  const std::string text = "format_version = 1\n[device]\nbus = \"sim\\u0005:x\\n\\\"q\\\"\\\\\"\n";
  firmware::io::CalibrationFile c;
  std::string err;
  ASSERT_TRUE(firmware::io::parse_calibration_text("ctl.toml", text, c, err)) << err;
  ASSERT_EQ(c.bus, std::string("sim\x05:x\n\"q\"\\"));
  const std::string once = firmware::io::format_calibration(c);
  EXPECT_NE(once.find("bus = \"sim\\u0005:x\\n\\\"q\\\"\\\\\"\n"), std::string::npos) << once;
  firmware::io::CalibrationFile d;
  ASSERT_TRUE(firmware::io::parse_calibration_text("formatted", once, d, err)) << err << "\n" << once;
  EXPECT_EQ(d.bus, c.bus);
  EXPECT_EQ(run_text(fuzz_calibration, text), 0);
}

// The property over byte strings, deterministic: every string of one byte, every two-byte string
// with one of 32 bytes that matter (controls, quotes, backslash, UTF-8 lead and continuation bytes,
// surrogate and overlong leads) first or second, then 6,000 seeded random strings of up to 24 bytes
// drawn mostly from those. (scripts/fuzz toml_strings SECONDS explores further, at random.)
// fuzz_toml_strings aborts on a failure; here it also counts that both branches were taken.
TEST(TomlStrings, EveryShortByteStringReadsBackOrIsRefused) {
  std::size_t valid = 0, refused = 0;
  const auto one = [&](const std::string& s) {
    ASSERT_EQ(run_text(fuzz_toml_strings, s), 0) << "input of " << s.size() << " bytes";
    (firmware::io::valid_utf8(s) ? valid : refused) += 1;
  };
  static const unsigned char kInteresting[] = {0x00, 0x01, 0x08, 0x09, 0x0A, 0x0C, 0x0D, 0x1F, 0x7F, '"', '\\', '\'',
                                               '#',  '=',  'a',  ' ',  0x80, 0xBF, 0xC0, 0xC2, 0xDF, 0xE0, 0xED, 0xEF,
                                               0xF0, 0xF4, 0xF5, 0xFF, 0xA0, 0x9F, 0x90, 0x8F};
  for (int a = 0; a < 256; ++a) {
    one(std::string(1, static_cast<char>(a)));
    for (const unsigned char b : kInteresting) {
      one(std::string{static_cast<char>(a), static_cast<char>(b)});
      one(std::string{static_cast<char>(b), static_cast<char>(a)});
    }
  }
  std::mt19937 rng(20261222u);
  std::uniform_int_distribution<int> len(0, 24), pick(0, sizeof kInteresting - 1), any(0, 255), coin(0, 3);
  for (int i = 0; i < 6000; ++i) {
    std::string s;
    for (int k = len(rng); k > 0; --k)
      s += static_cast<char>(coin(rng) == 0 ? any(rng) : kInteresting[static_cast<std::size_t>(pick(rng))]);
    one(s);
  }
  EXPECT_GT(valid, 3000u);
  EXPECT_GT(refused, 3000u);
}

TEST(TomlStrings, EscapesAndRefusals) {
  namespace io = firmware::io;
  EXPECT_EQ(io::toml_string("a\"b\\c\td\ne\x01\x7f\xc3\xa9\xf0\x9f\x98\x80"),
            "\"a\\\"b\\\\c\\td\\ne\\u0001\\u007f\\u00e9\\U0001f600\"");
  EXPECT_EQ(io::json_string("\xc3\xa9"), "\"\xc3\xa9\"");
  EXPECT_EQ(io::json_string("x\x1fy"), "\"x\\u001fy\"");
  std::size_t at = 99;
  EXPECT_FALSE(io::valid_utf8("ab\xed\xa0\x80", &at));  // a surrogate
  EXPECT_EQ(at, 2u);
  EXPECT_FALSE(io::valid_utf8("\xc0\xaf"));            // overlong '/'
  EXPECT_FALSE(io::valid_utf8("\xf4\x90\x80\x80"));    // above U+10FFFF
  EXPECT_FALSE(io::valid_utf8("\xe2\x82"));            // cut short
  EXPECT_TRUE(io::valid_utf8("\xf0\x9f\x98\x80 \xe2\x82\xac"));
  EXPECT_EQ(io::refuse_non_utf8("[device] bus", "ok\xff"), "[device] bus: not valid UTF-8 at byte 2 (0xff): not written");
  EXPECT_EQ(io::toml_comment("one\ntwo\x01\n"), "# one\n# two?\n");
  EXPECT_EQ(io::toml_comment(""), "");
  EXPECT_EQ(io::toml_float(-0.0f), "-0.0");
  EXPECT_EQ(io::toml_float(1.0f), "1.0");
  EXPECT_EQ(io::toml_float(0.1), "0.1");
  EXPECT_EQ(io::toml_float(1.0 / 3.0), "0.33333333333333331");
}

// save_calibration_file refuses a string that is not UTF-8 and names the key; nothing is written.
TEST(TomlStrings, SavingANonUtf8StringIsRefusedNamingTheKey) {
  firmware::io::CalibrationFile c;
  c.bus = "spi:/dev/spidev\xff";
  const fs::path p = fs::temp_directory_path() / "ahrs_nonutf8_cal.toml";
  fs::remove(p);
  std::string err;
  EXPECT_FALSE(firmware::io::save_calibration_file(p.string(), c, err));
  EXPECT_NE(err.find("[device] bus: not valid UTF-8 at byte 15"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(p));
  EXPECT_FALSE(fs::exists(p.string() + ".tmp"));
}

// --inject drdy-miss:4294967296 was accepted and stored as 0 (the fault silently off);
// fail-every:99999999999999999999 as 4294967295. A count must fit the 32-bit counter or be refused.
TEST(FuzzFinding, InjectCountThatDoesNotFit32BitsIsRefused) {
  for (const char* spec : {"drdy-miss:4294967296", "drdy-late:4294967297", "fail-every:99999999999999999999"}) {
    firmware::run::FaultSpec f;
    const std::string err = firmware::run::parse_fault_spec(spec, 200.0, f);
    EXPECT_NE(err, "") << spec << " accepted: miss " << f.drdy.miss_every_nth << ", late " << f.drdy.late_every_nth
                       << ", fail " << f.chip.fail_every_nth;
    EXPECT_EQ(run_text(fuzz_cli_specs, spec), 0);
  }
  firmware::run::FaultSpec ok;
  EXPECT_EQ(firmware::run::parse_fault_spec("drdy-miss:4294967295", 200.0, ok), "");
  EXPECT_EQ(ok.drdy.miss_every_nth, 4294967295u);
}

// toml++ 3.3 reaches __builtin_unreachable() (undefined behaviour; UBSan: "execution reached an
// unreachable program point", unicode_autogenerated.h:44) when it tests a non-ASCII character such
// as U+00E9 or U+FEFB for whitespace, e.g. at the start of a key. The readers must refuse such a
// file with file:line:column. Fails in the ASan+UBSan build (scripts/test stage asan) until fixed.
TEST(FuzzFinding, NonAsciiCharacterOutsideAStringIsAnErrorWithoutUndefinedBehaviour) {
  for (const char* text : {"\xC3\xA9 = 1\n", "[device]\nsample_rate_hz = 200 \xC2\xA1\n", "\xEF\xBB\xBB = 1\n"}) {
    firmware::run::RunConfig cfg;
    const std::string err = firmware::run::load_config_string(text, "bad.toml", cfg);
    EXPECT_EQ(err.rfind("bad.toml:", 0), 0u) << err;
    core::EstimatorParams p = firmware::io::default_params();
    std::string perr;
    EXPECT_FALSE(firmware::io::parse_params_text("bad.params", text, p, perr));
    EXPECT_EQ(perr.rfind("bad.params:", 0), 0u) << perr;
    EXPECT_EQ(run_text(fuzz_run_config, text), 0);
    EXPECT_EQ(run_text(fuzz_params, text), 0);
    EXPECT_EQ(run_text(fuzz_calibration, text), 0);
  }
}

}  // namespace
}  // namespace ahrs::fuzz
