// Strings and numbers as the program's writers emit them, so that what they write reads back
// identically: TOML basic strings and floats (calibration and parameter files), TOML comments, and
// JSON strings (the live view's /api/info).
//
// TOML (v1.0) and JSON strings must be UTF-8: a byte string that is not valid UTF-8 cannot be written
// so that it reads back as the same bytes, so writers refuse it (valid_utf8 says where it breaks).
// Everything else is escaped: '"', '\\', and every control character (U+0000..U+001F, U+007F), as
// \b \t \n \f \r or \uXXXX. Non-ASCII characters: TOML strings escape them too (\uXXXX, \UXXXXXXXX),
// since the program's TOML readers accept only ASCII outside comments (toml_precheck.hpp); JSON
// strings carry them as UTF-8.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace ahrs::firmware::io {

// True when `s` is well-formed UTF-8 (no overlong forms, no surrogates, at most U+10FFFF). False
// with `bad_offset` (when given) = the offset of the first byte that is not.
[[nodiscard]] bool valid_utf8(std::string_view s, std::size_t* bad_offset = nullptr) noexcept;

// `s` as a TOML basic string with its quotes. `s` must be valid UTF-8 (invalid bytes are written as
// U+FFFD: callers check valid_utf8 first and refuse the value).
[[nodiscard]] std::string toml_string(std::string_view s);

// `s` as a JSON string with its quotes (as toml_string, but non-ASCII characters stay UTF-8).
[[nodiscard]] std::string json_string(std::string_view s);

// A TOML float that reads back to the same value: the fewest of 9 (all a float holds) or 17
// significant digits that do; always with a '.' or an exponent, so that -0.0 stays a float (TOML's
// integer -0 is 0); nan / inf / -inf as TOML spells them.
[[nodiscard]] std::string toml_float(double v);
[[nodiscard]] std::string toml_float(float v);

// `text` as TOML comment lines ("# ..." each, ending in '\n'): one per line of `text`; control
// characters other than TAB (not allowed in a TOML comment) and invalid UTF-8 bytes become '?'.
[[nodiscard]] std::string toml_comment(std::string_view text);

// "key: not valid UTF-8 at byte N (0xHH): not written" when `value` is not valid UTF-8, else "".
[[nodiscard]] std::string refuse_non_utf8(std::string_view key, std::string_view value);

}  // namespace ahrs::firmware::io
