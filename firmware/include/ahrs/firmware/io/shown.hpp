// How an error message shows a value the user gave (a TOML string, a CSV field, a command-line
// value, a path): bounded, so that a 10 MB value does not come back whole on stderr, and with the
// control characters escaped, so that it cannot rewrite the terminal. Every reader and command
// echoes user values through shown().
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace ahrs::firmware::io {

// The most bytes of a value an error message shows.
inline constexpr std::size_t kShownMaxBytes = 80;

// `v` as is when it has at most kShownMaxBytes bytes; else its first kShownMaxBytes bytes (not
// cutting a UTF-8 sequence) then "... (N bytes)". Control characters (below 0x20, 0x7f) are shown
// as \xNN (\t, \n, \r as such); other bytes are kept.
[[nodiscard]] std::string shown(std::string_view v);

// A whole message from elsewhere (CLI11's, toml++'s, or one a command is about to print) bounded:
// every run of non-blank characters longer than kShownMaxWordBytes (longer than any path: PATH_MAX
// is 4096) goes through shown(), control characters are escaped, and the result is cut at
// kShownMaxMessageBytes ("... (N bytes)").
inline constexpr std::size_t kShownMaxWordBytes = 4096;
inline constexpr std::size_t kShownMaxMessageBytes = 8192;
[[nodiscard]] std::string shown_message(std::string_view msg);

}  // namespace ahrs::firmware::io
