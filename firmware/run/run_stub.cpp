// Placeholder until the firmware loop lands: says so and fails. Never fakes output.
#include <cstdio>

#include "ahrs/firmware/commands.hpp"

namespace ahrs::firmware {
int cmd_run(int, char** argv) {
  std::fprintf(stderr, "%s: not implemented yet (issues #4, #5)\n", argv[0]);
  return 1;
}
}  // namespace ahrs::firmware
