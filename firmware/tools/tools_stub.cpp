// Placeholder until the tools land: says so and fails. Never fakes output.
#include <cstdio>

#include "ahrs/firmware/commands.hpp"

namespace ahrs::firmware {
namespace {
int missing(const char* what) {
  std::fprintf(stderr, "%s: not implemented yet (issue #3)\n", what);
  return 1;
}
}  // namespace
int cmd_replay(int, char** argv) { return missing(argv[0]); }
int cmd_tune(int, char** argv) { return missing(argv[0]); }
int cmd_eval(int, char** argv) { return missing(argv[0]); }
}  // namespace ahrs::firmware
