// A check of TOML text before toml++ parses it, for two inputs on which toml++ 3.3 misbehaves (found
// by fuzzing, host_tests/fuzz): a table header whose name starts with a character a key cannot
// start with (toml++ asserts: the process aborts), and a non-ASCII character outside strings and
// comments (toml++ reaches __builtin_unreachable: undefined behaviour). Both are errors in our
// files anyway (keys are ASCII), so they are refused here with "name:line:column: what".
#pragma once

#include <string>

namespace ahrs::firmware::io {

// "" when the text may be handed to toml++, else the error.
[[nodiscard]] std::string toml_precheck(const std::string& name, const std::string& text);

}  // namespace ahrs::firmware::io
