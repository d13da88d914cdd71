#include "fuzz_check.hpp"

#include <cstdio>
#include <cstdlib>

namespace ahrs::fuzz {

void fail(const char* file, int line, const char* cond, const std::string& detail) {
  std::fprintf(stderr, "%s:%d: fuzz property failed: %s\n  %s\n", file, line, cond, detail.c_str());
  std::fflush(stderr);
  std::abort();
}

}  // namespace ahrs::fuzz
