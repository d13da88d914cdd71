// CLI11 parse errors of an `ahrs` command: --help (and other successful exits) as CLI11 prints
// them, exit 0; every other error on stderr as "<ahrs command>: <message>" with a hint, exit 2.
// The message is bounded as io::shown_message() bounds it (CLI11 quotes a value whole).
#pragma once

#include <CLI/CLI.hpp>

#include <cstdint>
#include <cstdio>
#include <string>

#include "ahrs/firmware/io/shown.hpp"

namespace ahrs::firmware {

inline int cli_parse_error(CLI::App& app, const CLI::ParseError& e, const char* prog) {
  if (e.get_exit_code() == 0) return app.exit(e);
  std::fprintf(stderr, "%s: %s\n%s: run with --help for more information\n", prog,
               io::shown_message(e.what()).c_str(), prog);
  return 2;
}

// The check of an unsigned integer option (a seed, a count): decimal digits only, at most 2^64 - 1.
// CLI11 alone reads it with strtoull, which takes "-1" as 2^64 - 1, "010" as 8 and "0x10" as 16;
// leading zeros are dropped here, so that "010" is 10 (use it with ->transform(): it rewrites the value).
inline const CLI::Validator kUnsignedDecimal(
    [](std::string& s) -> std::string {
      const std::string expected =
          "expected a decimal integer from 0 to 18446744073709551615 (digits only), found ";
      if (s.empty()) return expected + "an empty value";
      std::uint64_t v = 0;
      for (const char c : s) {
        if (c < '0' || c > '9') return expected + "'" + io::shown(s) + "'";
        const auto d = static_cast<std::uint64_t>(c - '0');
        if (v > (UINT64_MAX - d) / 10) return expected + "'" + io::shown(s) + "', which is larger";
        v = v * 10 + d;
      }
      s = std::to_string(v);
      return {};
    },
    "", "unsigned decimal");

}  // namespace ahrs::firmware
