// toml++ as every reader of this program includes it (the run config, params and calibration
// files: all three must include it through here, so that the header-only library is compiled the
// same way everywhere). Its internal assertions are off: fuzzing found inputs (`x = [0, 0,}`, a
// date-time running into a string, a table header `[+kf]`) on which toml++ 3.3 asserts and the
// process aborts; with them off it reports a parse error with its position, which the readers turn
// into "file:line:column: ...". (toml_precheck.hpp refuses the inputs that reach undefined
// behaviour instead.)
#pragma once

#ifdef TOML_ASSERT
#error "toml++ must be included through ahrs/firmware/io/toml.hpp only"
#endif
#define TOML_ASSERT(expr) static_assert(true)
#include <toml++/toml.h>
