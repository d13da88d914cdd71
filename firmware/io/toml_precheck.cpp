// toml_precheck: a small scanner of TOML's strings, comments and table headers. See the header.
#include "ahrs/firmware/io/toml_precheck.hpp"

#include "ahrs/firmware/io/shown.hpp"

#include <cerrno>
#include <cstddef>
#include <cstring>
#include <fstream>
#include <string_view>
#include <utility>

namespace ahrs::firmware::io {

namespace {

constexpr const char* kNonAscii = "a non-ASCII character (only ASCII is accepted outside comments)";

std::string where_of(const std::string& name, std::size_t line, std::size_t col) {
  return name + ":" + std::to_string(line) + ":" + std::to_string(col) + ": ";
}

bool bare_key_char(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
}

struct Scanner {
  const std::string& t;
  std::size_t i = 0, line = 1, col = 1;

  char at(std::size_t k) const { return k < t.size() ? t[k] : '\0'; }
  void advance() {
    if (t[i] == '\n') {
      ++line;
      col = 1;
    } else {
      ++col;
    }
    ++i;
  }
  bool starts(const char* s) const { return t.compare(i, std::char_traits<char>::length(s), s) == 0; }
  bool non_ascii = false;  // skip_string() met a byte >= 0x80 (at line/col)
  std::size_t bad_line = 0, bad_col = 0;
  // Skips a string starting at i (basic, literal, multi-line); false when it does not end or holds
  // a non-ASCII byte (toml++ 3.3 can reach undefined behaviour on one even inside a string when
  // the line around it is malformed: found by fuzzing).
  bool skip_string() {
    const char q = t[i];
    const bool multi = (q == '"' && starts("\"\"\"")) || (q == '\'' && starts("'''"));
    const std::size_t open = multi ? 3 : 1;
    for (std::size_t k = 0; k < open; ++k) advance();
    while (i < t.size()) {
      if (!multi && t[i] == '\n') return false;
      if (q == '"' && t[i] == '\\') {
        advance();
        if (i < t.size()) advance();
        continue;
      }
      if (static_cast<unsigned char>(t[i]) >= 0x80) {
        non_ascii = true;
        bad_line = line;
        bad_col = col;
        return false;
      }
      if (multi ? starts(q == '"' ? "\"\"\"" : "'''") : t[i] == q) {
        for (std::size_t k = 0; k < open; ++k) advance();
        return true;
      }
      advance();
    }
    return false;
  }
};

// "a.b.'c'" up to `stop` ('=' after a key, ']' after a table header's '['), counting its parts:
// "" or the error past kTomlMaxKeyParts. Stops without an error on anything else (a newline, a
// character a key cannot hold): toml++ or the main scan reports it.
std::string scan_key(Scanner& s, const std::string& name, char stop) {
  std::size_t parts = 1;
  while (s.i < s.t.size()) {
    const char c = s.t[s.i];
    if (c == stop || c == '\n') break;
    if (c == '"' || c == '\'') {
      const std::size_t line = s.line, col = s.col;
      if (!s.skip_string()) {
        if (s.non_ascii) return where_of(name, s.bad_line, s.bad_col) + kNonAscii;
        return where_of(name, line, col) + "a string that does not end";
      }
      continue;
    }
    if (c == '.') {
      if (++parts > kTomlMaxKeyParts)
        return where_of(name, s.line, s.col) + "a " + (stop == ']' ? "table name" : "key") +
               " of more than " + std::to_string(kTomlMaxKeyParts) + " dotted parts (refused before parsing)";
    } else if (!bare_key_char(c) && c != ' ' && c != '\t') {
      break;
    }
    s.advance();
  }
  return {};
}

}  // namespace

std::string toml_precheck(const std::string& name, const std::string& text) {
  Scanner s{text};
  bool line_start = true;  // only whitespace since the last newline
  // The '[' (arrays) and '{' (inline tables) of values open, innermost last (a '[' at a line start
  // inside one is not a table header).
  char open[kTomlMaxNesting];
  std::size_t depth = 0;
  bool key_next = false;  // just after an inline table's '{' or ',': a key comes
  auto where = [&]() { return where_of(name, s.line, s.col); };
  while (s.i < text.size()) {
    const char c = text[s.i];
    if (c == '#') {
      while (s.i < text.size() && text[s.i] != '\n') s.advance();
      continue;
    }
    const bool key_here = (line_start && depth == 0) || (key_next && depth > 0 && open[depth - 1] == '{');
    if (key_here && (bare_key_char(c) || c == '"' || c == '\'')) {
      if (std::string e = scan_key(s, name, '='); !e.empty()) return e;
      line_start = key_next = false;
      continue;
    }
    if (c == '"' || c == '\'') {
      const std::string w = where();
      if (!s.skip_string())
        return s.non_ascii ? where_of(name, s.bad_line, s.bad_col) + kNonAscii
                           : w + "a string that does not end";
      line_start = key_next = false;
      continue;
    }
    if (c == '[' && line_start && depth == 0) {
      s.advance();
      if (s.at(s.i) == '[') s.advance();
      while (s.at(s.i) == ' ' || s.at(s.i) == '\t') s.advance();
      const char k = s.at(s.i);
      if (!bare_key_char(k) && k != '"' && k != '\'')
        return where() + "a table name must start with a letter, a digit, '_', '-' or a quote";
      if (std::string e = scan_key(s, name, ']'); !e.empty()) return e;
      line_start = false;
      continue;
    }
    if (static_cast<unsigned char>(c) >= 0x80) return where() + kNonAscii;
    if (c == '[' || c == '{') {
      if (depth == kTomlMaxNesting)
        return where() + "arrays and inline tables nested more than " + std::to_string(kTomlMaxNesting) +
               " deep (refused before parsing)";
      open[depth++] = c;
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
    if (c == '{' || (c == ',' && depth > 0 && open[depth - 1] == '{'))
      key_next = true;
    else if (c != ' ' && c != '\t')
      key_next = false;
    if (c == '\n') line_start = true;
    else if (c != ' ' && c != '\t' && c != '\r') line_start = false;
    s.advance();
  }
  return {};
}

std::string toml_where(const std::string& name, const toml::source_region& r) {
  return name + ":" + std::to_string(r.begin.line) + ":" + std::to_string(r.begin.column);
}

bool parse_toml(const std::string& name, const std::string& text_in, toml::table& root, std::string& error) {
  constexpr std::string_view kBom = "\xEF\xBB\xBF";
  const std::string_view text =
      std::string_view(text_in).substr(text_in.rfind(kBom, 0) == 0 ? kBom.size() : 0);
  if (std::string pre = toml_precheck(name, std::string(text)); !pre.empty()) {
    error = pre;
    return false;
  }
  try {
    root = toml::parse(text, name);
  } catch (const toml::parse_error& e) {
    error = toml_where(name, e.source()) + ": " + shown_message(e.description());
    return false;
  }
  return true;
}

bool read_text_file(const std::string& path, std::string& text, std::string& error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    error = shown(path) + ": cannot open: " + std::strerror(errno);
    return false;
  }
  // At most one byte more than the limit, in blocks (a pipe or a FIFO has no size to ask for).
  std::string all;
  char block[16384];
  while (all.size() <= kTomlMaxFileBytes && in.read(block, sizeof block).gcount() > 0)
    all.append(block, static_cast<std::size_t>(in.gcount()));
  if (in.bad()) {  // e.g. EIO, or a directory
    error = shown(path) + ": read error: " + std::strerror(errno);
    return false;
  }
  if (all.size() > kTomlMaxFileBytes) {
    error = shown(path) + ": more than " + std::to_string(kTomlMaxFileBytes) +
            " bytes: not a configuration, parameter or calibration file of this program (they have a few kB)";
    return false;
  }
  text = std::move(all);
  return true;
}

}  // namespace ahrs::firmware::io
