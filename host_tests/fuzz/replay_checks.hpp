// What every successful or failed replay CSV read must satisfy (REPLAY_FORMAT.md and replay_csv.hpp),
// shared by the plain and gzip targets.
#pragma once

#include <string>

#include "ahrs/firmware/io/replay_csv.hpp"

namespace ahrs::fuzz {

// After a read of `path` that returned `ok`: the error names the file; the rows keep the rules
// (t_s finite and strictly increasing, nan only where a status bit allows it, absent columns at
// their defaults, at most max_rows rows).
void check_replay_result(const std::string& path, bool ok, const std::string& error,
                         const firmware::io::ReplayData& d, const firmware::io::ReadOptions& o);
// Two reads of the same bytes agree: same verdict, same error, same rows (bit for bit) and info.
void check_same_replay(bool ok_a, const std::string& err_a, const firmware::io::ReplayData& a, bool ok_b,
                       const std::string& err_b, const firmware::io::ReplayData& b, const char* what);

// The same rows, bit for bit.
void check_same_rows(const firmware::io::ReplayData& a, const firmware::io::ReplayData& b, const char* what);

}  // namespace ahrs::fuzz
