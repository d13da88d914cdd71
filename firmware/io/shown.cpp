// shown(): a user's value as error messages show it. See the header.
#include "ahrs/firmware/io/shown.hpp"

#include <cstdio>

namespace ahrs::firmware::io {

namespace {

// Appends `v`, control characters escaped.
void append_escaped(std::string& out, std::string_view v) {
  for (const char c : v) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '\t')
      out += "\\t";
    else if (c == '\n')
      out += "\\n";
    else if (c == '\r')
      out += "\\r";
    else if (u < 0x20 || u == 0x7f) {
      char b[8];
      std::snprintf(b, sizeof b, "\\x%02x", static_cast<unsigned>(u));
      out += b;
    } else {
      out += c;
    }
  }
}

// The length of the first `max` bytes of `v` (v.size() > max), shortened so as not to end inside a
// UTF-8 sequence: a cut before a continuation byte (10xxxxxx) moves back to the sequence's lead byte.
std::size_t cut_at(std::string_view v, std::size_t max) {
  std::size_t n = max;
  for (int k = 0; k < 3 && n > 0 && (static_cast<unsigned char>(v[n]) & 0xC0) == 0x80; ++k) --n;
  return n;
}

std::string cut(std::string_view v, std::size_t max) {
  std::string out;
  if (v.size() <= max) {
    append_escaped(out, v);
    return out;
  }
  append_escaped(out, v.substr(0, cut_at(v, max)));
  out += "... (" + std::to_string(v.size()) + " bytes)";
  return out;
}

bool blank(char c) { return c == ' ' || c == '\n' || c == '\t'; }

}  // namespace

std::string shown(std::string_view v) { return cut(v, kShownMaxBytes); }

std::string shown_message(std::string_view msg) {
  std::string out;
  std::size_t i = 0;
  while (i < msg.size()) {
    if (blank(msg[i])) {
      out += msg[i++];
      continue;
    }
    std::size_t j = i;
    while (j < msg.size() && !blank(msg[j])) ++j;
    const std::string_view word = msg.substr(i, j - i);
    if (word.size() > kShownMaxWordBytes)
      out += shown(word);
    else
      append_escaped(out, word);
    i = j;
  }
  if (out.size() <= kShownMaxMessageBytes) return out;
  const std::size_t n = cut_at(out, kShownMaxMessageBytes);
  return out.substr(0, n) + "... (" + std::to_string(out.size()) + " bytes)";
}

}  // namespace ahrs::firmware::io
