// CLI11 parse errors of an `ahrs` command: --help (and other successful exits) as CLI11 prints
// them, exit 0; every other error on stderr as "<ahrs command>: <message>" with a hint, exit 2.
#pragma once

#include <CLI/CLI.hpp>

#include <cstdio>

namespace ahrs::firmware {

inline int cli_parse_error(CLI::App& app, const CLI::ParseError& e, const char* prog) {
  if (e.get_exit_code() == 0) return app.exit(e);
  std::fprintf(stderr, "%s: %s\n%s: run with --help for more information\n", prog, e.what(), prog);
  return 2;
}

}  // namespace ahrs::firmware
