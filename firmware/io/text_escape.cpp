// Escaping for the writers (text_escape.hpp).
#include "ahrs/firmware/io/text_escape.hpp"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

namespace ahrs::firmware::io {

namespace {

// The length of the well-formed UTF-8 sequence at s[i] (1..4), or 0 when it is not one
// (Unicode 15, table 3-7).
std::size_t utf8_sequence(std::string_view s, std::size_t i) noexcept {
  const auto b = [&](std::size_t k) { return static_cast<unsigned char>(s[k]); };
  const unsigned char c = b(i);
  if (c < 0x80) return 1;
  std::size_t n = 0;
  unsigned char lo = 0x80, hi = 0xBF;
  if (c >= 0xC2 && c <= 0xDF)
    n = 2;
  else if (c == 0xE0)
    n = 3, lo = 0xA0;
  else if (c == 0xED)
    n = 3, hi = 0x9F;  // no surrogates
  else if (c >= 0xE1 && c <= 0xEF)
    n = 3;
  else if (c == 0xF0)
    n = 4, lo = 0x90;
  else if (c >= 0xF1 && c <= 0xF3)
    n = 4;
  else if (c == 0xF4)
    n = 4, hi = 0x8F;  // at most U+10FFFF
  else
    return 0;
  if (i + n > s.size()) return 0;
  if (b(i + 1) < lo || b(i + 1) > hi) return 0;
  for (std::size_t k = 2; k < n; ++k)
    if (b(i + k) < 0x80 || b(i + k) > 0xBF) return 0;
  return n;
}

// The code point of the well-formed n-byte sequence at s[i].
std::uint32_t code_point(std::string_view s, std::size_t i, std::size_t n) noexcept {
  const auto b = [&](std::size_t k) {
    return static_cast<std::uint32_t>(static_cast<unsigned char>(s[i + k]));
  };
  if (n == 2) return ((b(0) & 0x1Fu) << 6) | (b(1) & 0x3Fu);
  if (n == 3) return ((b(0) & 0x0Fu) << 12) | ((b(1) & 0x3Fu) << 6) | (b(2) & 0x3Fu);
  return ((b(0) & 0x07u) << 18) | ((b(1) & 0x3Fu) << 12) | ((b(2) & 0x3Fu) << 6) | (b(3) & 0x3Fu);
}

// ascii_only: non-ASCII characters as \uXXXX / \UXXXXXXXX (TOML; the program's TOML readers accept
// only ASCII outside comments, see toml_precheck.hpp); else as their UTF-8 bytes (JSON).
std::string quote(std::string_view s, bool ascii_only) {
  std::string r = "\"";
  r.reserve(s.size() + 2);
  for (std::size_t i = 0; i < s.size();) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    const std::size_t n = utf8_sequence(s, i);
    if (n == 0) {
      r += ascii_only ? "\\ufffd" : "\xEF\xBF\xBD";  // U+FFFD: callers refuse such values before writing
      ++i;
      continue;
    }
    if (n > 1) {
      if (ascii_only) {
        const std::uint32_t cp = code_point(s, i, n);
        char u[16];
        if (cp <= 0xFFFFu)
          std::snprintf(u, sizeof u, "\\u%04x", static_cast<unsigned>(cp));
        else
          std::snprintf(u, sizeof u, "\\U%08x", static_cast<unsigned>(cp));
        r += u;
      } else {
        r.append(s.substr(i, n));
      }
      i += n;
      continue;
    }
    ++i;
    switch (c) {
      case '"':
        r += "\\\"";
        break;
      case '\\':
        r += "\\\\";
        break;
      case '\b':
        r += "\\b";
        break;
      case '\t':
        r += "\\t";
        break;
      case '\n':
        r += "\\n";
        break;
      case '\f':
        r += "\\f";
        break;
      case '\r':
        r += "\\r";
        break;
      default:
        if (c < 0x20 || c == 0x7F) {
          char u[8];
          std::snprintf(u, sizeof u, "\\u%04x", static_cast<unsigned>(c));
          r += u;
        } else {
          r += static_cast<char>(c);
        }
    }
  }
  return r + "\"";
}

std::string float_text(double v, bool from_float) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char b[40];
  std::snprintf(b, sizeof b, "%.9g", v);
  const bool same =
      from_float ? std::strtof(b, nullptr) == static_cast<float>(v) : std::strtod(b, nullptr) == v;
  if (!same) std::snprintf(b, sizeof b, "%.17g", v);
  std::string s = b;
  if (s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}

}  // namespace

bool valid_utf8(std::string_view s, std::size_t* bad_offset) noexcept {
  for (std::size_t i = 0; i < s.size();) {
    const std::size_t n = utf8_sequence(s, i);
    if (n == 0) {
      if (bad_offset != nullptr) *bad_offset = i;
      return false;
    }
    i += n;
  }
  return true;
}

std::string toml_string(std::string_view s) { return quote(s, true); }
std::string json_string(std::string_view s) { return quote(s, false); }

std::string toml_float(double v) { return float_text(v, false); }
std::string toml_float(float v) { return float_text(static_cast<double>(v), true); }

std::string toml_comment(std::string_view text) {
  std::string r;
  if (text.empty()) return r;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t nl = text.find('\n', start);
    const std::string_view line =
        text.substr(start, nl == std::string_view::npos ? std::string_view::npos : nl - start);
    r += "# ";
    for (std::size_t i = 0; i < line.size();) {
      const std::size_t n = utf8_sequence(line, i);
      const unsigned char c = static_cast<unsigned char>(line[i]);
      if (n == 0 || (n == 1 && ((c < 0x20 && c != '\t') || c == 0x7F))) {
        r += '?';
        ++i;
      } else {
        r.append(line.substr(i, n));
        i += n;
      }
    }
    r += '\n';
    if (nl == std::string_view::npos) break;
    start = nl + 1;
    if (start == text.size()) break;  // a trailing newline ends the last line, no empty comment after it
  }
  return r;
}

std::string refuse_non_utf8(std::string_view key, std::string_view value) {
  std::size_t at = 0;
  if (valid_utf8(value, &at)) return {};
  char b[96];
  std::snprintf(b, sizeof b, ": not valid UTF-8 at byte %zu (0x%02x): not written", at,
                static_cast<unsigned>(static_cast<unsigned char>(value[at])));
  return std::string(key) + b;
}

}  // namespace ahrs::firmware::io
