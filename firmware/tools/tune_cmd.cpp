#include <cstdio>

#include "ahrs/firmware/commands.hpp"

namespace ahrs::firmware {
int cmd_tune(int, char** argv) {
  std::fprintf(stderr, "%s: not implemented yet (issue #3)\n", argv[0]);
  return 1;
}
}  // namespace ahrs::firmware
