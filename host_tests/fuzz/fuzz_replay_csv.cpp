// io::parse_replay_csv on arbitrary text, with three option sets: whole file, truncated last line
// allowed with a reference required, and max_rows = 3 (a prefix of the whole file's rows).
#include <string>

#include "ahrs/firmware/io/replay_csv.hpp"
#include "fuzz_check.hpp"
#include "replay_checks.hpp"
#include "targets.hpp"

namespace ahrs::fuzz {

int fuzz_replay_csv(const std::uint8_t* data, std::size_t size) {
  namespace io = firmware::io;
  const std::string path = "fuzz.csv";
  const std::string text(reinterpret_cast<const char*>(data), size);

  io::ReplayData all;
  std::string err_all;
  const bool ok_all = io::parse_replay_csv(path, text, all, err_all);
  check_replay_result(path, ok_all, err_all, all, {});

  io::ReadOptions lenient;
  lenient.allow_truncated_last_line = true;
  lenient.require_reference = true;
  io::ReplayData d;
  std::string err;
  const bool ok = io::parse_replay_csv(path, text, d, err, lenient);
  check_replay_result(path, ok, err, d, lenient);

  io::ReadOptions first3;
  first3.max_rows = 3;
  io::ReplayData p;
  std::string err_p;
  const bool ok_p = io::parse_replay_csv(path, text, p, err_p, first3);
  check_replay_result(path, ok_p, err_p, p, first3);
  if (ok_all) {
    AHRS_FUZZ_CHECK(ok_p, "max_rows = 3 fails where the whole file reads: " + err_p);
    io::ReplayData prefix = all;
    if (prefix.rows.size() > 3) prefix.rows.resize(3);
    check_same_rows(prefix, p, "max_rows = 3 vs the whole file");
  }
  return 0;
}

}  // namespace ahrs::fuzz
