// The property check of the fuzz targets: on failure, prints what failed (and where) and aborts,
// which libFuzzer reports as a crash with the input that caused it.
#pragma once

#include <string>

namespace ahrs::fuzz {

[[noreturn]] void fail(const char* file, int line, const char* cond, const std::string& detail);

}  // namespace ahrs::fuzz

#define AHRS_FUZZ_CHECK(cond, detail)                                        \
  do {                                                                       \
    if (!(cond)) ::ahrs::fuzz::fail(__FILE__, __LINE__, #cond, (detail));    \
  } while (0)
