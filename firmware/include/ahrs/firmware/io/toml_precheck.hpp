// A check of TOML text before toml++ parses it, for two inputs on which toml++ 3.3 misbehaves (found
// by fuzzing, host_tests/fuzz): a table header whose name starts with a character a key cannot
// start with (toml++ asserts: the process aborts), and a non-ASCII character outside comments
// (toml++ can reach __builtin_unreachable, undefined behaviour, on one outside a string, and even
// inside a string on a malformed line). Our files need neither (keys, paths and names are ASCII;
// comments may hold any UTF-8), so they are refused here with "name:line:column: what".
// It also bounds the nesting before toml++ builds anything: 10,000 lines [[a]], [[a.a]], ... took
// toml++ 55 s and 204 MB to parse (then the schema refused [a]); our files need 3 levels at most.
#pragma once

#include <cstddef>
#include <string>

#include "ahrs/firmware/io/toml.hpp"

namespace ahrs::firmware::io {

// The most dotted parts of a key or a table name ([a.b.c] has 3), and the deepest nesting of arrays
// and inline tables in a value; beyond them the text is refused before it is parsed.
inline constexpr std::size_t kTomlMaxKeyParts = 16;
inline constexpr std::size_t kTomlMaxNesting = 16;
// The largest TOML file read_text_file() reads (ours have a few kB).
inline constexpr std::size_t kTomlMaxFileBytes = 1024 * 1024;

// "" when the text may be handed to toml++, else the error.
[[nodiscard]] std::string toml_precheck(const std::string& name, const std::string& text);

// The one way our TOML files (run config, params, calibration) are read: a UTF-8 byte order mark
// at the start skipped (editors on Windows write one; the columns are then counted after it), the
// pre-check above, then toml++. True with `root`; else false with `error` = "name:line:column: what".
[[nodiscard]] bool parse_toml(const std::string& name, const std::string& text, toml::table& root,
                              std::string& error);
// "name:line:column" of a place in a TOML file (for the readers' messages).
[[nodiscard]] std::string toml_where(const std::string& name, const toml::source_region& r);
// A whole file into `text`; false with `error` = "path: cannot open: reason", or "path: ... larger
// than" kTomlMaxFileBytes (the path shown as io::shown() shows values).
[[nodiscard]] bool read_text_file(const std::string& path, std::string& text, std::string& error);

}  // namespace ahrs::firmware::io
