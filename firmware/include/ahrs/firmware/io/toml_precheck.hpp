// A check of TOML text before toml++ parses it, for two inputs on which toml++ 3.3 misbehaves (found
// by fuzzing, host_tests/fuzz): a table header whose name starts with a character a key cannot
// start with (toml++ asserts: the process aborts), and a non-ASCII character outside comments
// (toml++ can reach __builtin_unreachable, undefined behaviour, on one outside a string, and even
// inside a string on a malformed line). Our files need neither (keys, paths and names are ASCII;
// comments may hold any UTF-8), so they are refused here with "name:line:column: what".
#pragma once

#include <string>

namespace ahrs::firmware::io {

// "" when the text may be handed to toml++, else the error.
[[nodiscard]] std::string toml_precheck(const std::string& name, const std::string& text);

}  // namespace ahrs::firmware::io
