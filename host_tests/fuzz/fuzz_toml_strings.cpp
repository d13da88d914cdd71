// The writers' strings on arbitrary bytes: a byte string written by format_calibration (the
// [device] strings) or format_params (the comment) reads back identically when it is valid UTF-8;
// when it is not, save_calibration_file's check (refuse_non_utf8) refuses it and valid_utf8 says
// where it breaks. The escaped text never holds a raw control character (TOML forbids them in
// strings and comments) and a TOML string is ASCII (what the readers accept); JSON strings too hold
// no raw control character.
#include <string>

#include "ahrs/firmware/io/calibration_file.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/text_escape.hpp"
#include "fuzz_check.hpp"
#include "targets.hpp"

namespace ahrs::fuzz {

namespace {

namespace io = firmware::io;

bool has_raw_control(const std::string& s) {
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    if ((c < 0x20 && c != '\n' && c != '\t') || c == 0x7F) return true;
  }
  return false;
}

}  // namespace

int fuzz_toml_strings(const std::uint8_t* data, std::size_t size) {
  const std::string s(reinterpret_cast<const char*>(data), size);
  std::size_t bad = 0;
  const bool utf8 = io::valid_utf8(s, &bad);
  const std::string refusal = io::refuse_non_utf8("[device] bus", s);
  AHRS_FUZZ_CHECK(utf8 == refusal.empty(), "valid_utf8 and refuse_non_utf8 disagree: '" + refusal + "'");
  if (!utf8) AHRS_FUZZ_CHECK(bad < s.size(), "the bad offset is outside the string");

  const std::string quoted = io::toml_string(s);
  AHRS_FUZZ_CHECK(!has_raw_control(quoted) && quoted.find('\n') == std::string::npos,
                  "a raw control character in the TOML string " + quoted);
  for (const char ch : quoted)
    AHRS_FUZZ_CHECK(static_cast<unsigned char>(ch) < 0x80, "a non-ASCII byte in the TOML string " + quoted);
  const std::string json = io::json_string(s);
  AHRS_FUZZ_CHECK(!has_raw_control(json) && json.find('\n') == std::string::npos,
                  "a raw control character in the JSON string " + json);
  if (utf8) AHRS_FUZZ_CHECK(io::valid_utf8(json), "the JSON string of valid UTF-8 is not UTF-8");

  // The calibration file's strings.
  io::CalibrationFile c;
  c.bus = s;
  c.who_am_i = s;
  c.date = s;
  const std::string once = io::format_calibration(c);
  io::CalibrationFile d;
  std::string err;
  const bool parsed = io::parse_calibration_text("formatted", once, d, err);
  if (utf8) {
    AHRS_FUZZ_CHECK(parsed, "a valid UTF-8 string does not read back: " + err + "\n" + once);
    AHRS_FUZZ_CHECK(d.bus == s && d.who_am_i == s && d.date == s, "a string read back differs:\n" + once);
    AHRS_FUZZ_CHECK(io::format_calibration(d) == once, "format -> parse -> format differs");
  }

  // The parameter file's comment: any bytes, the file still parses to the same parameters.
  static const core::EstimatorParams kBase = io::default_params();
  const std::string text = io::format_params(kBase, s);
  AHRS_FUZZ_CHECK(!has_raw_control(text), "a raw control character in the parameter file");
  core::EstimatorParams q = kBase;
  AHRS_FUZZ_CHECK(io::parse_params_text("formatted", text, q, err),
                  "the commented parameters do not parse: " + err);
  AHRS_FUZZ_CHECK(io::format_params(q, "") == io::format_params(kBase, ""),
                  "the comment changed the parameters");
  return 0;
}

}  // namespace ahrs::fuzz
