// ahrs: one program, several commands (see `ahrs --help`).
#include <cstdio>
#include <cstring>
#include <string>

#include "ahrs/firmware/commands.hpp"

#ifndef AHRS_VERSION
#define AHRS_VERSION "unknown"
#endif

namespace {

struct Command {
  const char* name;
  int (*fn)(int, char**);
  const char* summary;
};

constexpr Command kCommands[] = {
    {"run", ahrs::firmware::cmd_run,
     "the firmware: read a device (i2c:, spi:, sim-i2c:, sim-spi:), estimate, stream attitude"},
    {"replay", ahrs::firmware::cmd_replay,
     "run the estimator over a recording (replay CSV, plain or gzip); estimates and metrics"},
    {"tune", ahrs::firmware::cmd_tune,
     "fit compensator gains (least squares, cross-validated) or search EKF parameters"},
    {"eval", ahrs::firmware::cmd_eval, "evaluate every recording of a folder; per-file tables and means"},
    {"bench", ahrs::firmware::cmd_bench, "time the estimator step over an in-memory buffer"},
    {"calibrate", ahrs::firmware::cmd_calibrate, "fit gyro bias, accelerometer or magnetometer calibration from a recording"},
    {"params", ahrs::firmware::cmd_params, "list the estimators' parameters: keys, units, ranges, defaults"},
};

void usage(std::FILE* out) {
  std::fprintf(out,
               "ahrs %s: attitude and heading reference system for the MPU-9250\n\n"
               "usage: ahrs <command> [options]   (ahrs <command> --help for its options)\n\n"
               "commands:\n",
               AHRS_VERSION);
  for (const Command& c : kCommands) std::fprintf(out, "  %-10s %s\n", c.name, c.summary);
  std::fprintf(out, "\n  --help     this text\n  --version  print the version\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    usage(stderr);
    return 2;
  }
  const char* cmd = argv[1];
  if (std::strcmp(cmd, "--help") == 0 || std::strcmp(cmd, "-h") == 0 || std::strcmp(cmd, "help") == 0) {
    usage(stdout);
    return 0;
  }
  if (std::strcmp(cmd, "--version") == 0) {
    std::printf("ahrs %s\n", AHRS_VERSION);
    return 0;
  }
  for (const Command& c : kCommands) {
    if (std::strcmp(cmd, c.name) == 0) {
      std::string name = std::string("ahrs ") + c.name;
      argv[1] = name.data();
      return c.fn(argc - 1, argv + 1);
    }
  }
  std::fprintf(stderr, "ahrs: unknown command '%s'\n\n", cmd);
  usage(stderr);
  return 2;
}
