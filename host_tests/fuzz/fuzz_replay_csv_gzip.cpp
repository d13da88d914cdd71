// io::read_replay_csv and io::ReplayStream on a .csv.gz file in a temporary folder. An input that
// starts with the gzip magic is written as it is (corrupt or truncated streams); any other input
// is gzip-compressed first and must then read exactly as parse_replay_csv reads the text.
#include <unistd.h>
#include <zlib.h>

#include <string>

#include "ahrs/firmware/io/replay_csv.hpp"
#include "fuzz_check.hpp"
#include "replay_checks.hpp"
#include "targets.hpp"

namespace ahrs::fuzz {

namespace {

namespace io = firmware::io;

const std::string& temp_path() {
  static const std::string p = [] {
    const char* dir = std::getenv("TMPDIR");
    return std::string(dir != nullptr && *dir != '\0' ? dir : "/tmp") + "/ahrs_fuzz_" + std::to_string(getpid()) +
           ".csv.gz";
  }();
  return p;
}

void write_file(const std::string& path, const std::uint8_t* data, std::size_t size, bool compress) {
  if (!compress) {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    AHRS_FUZZ_CHECK(f != nullptr, "cannot write " + path);
    AHRS_FUZZ_CHECK(size == 0 || std::fwrite(data, 1, size, f) == size, "write " + path);
    AHRS_FUZZ_CHECK(std::fclose(f) == 0, "close " + path);
    return;
  }
  gzFile g = gzopen(path.c_str(), "wb");
  AHRS_FUZZ_CHECK(g != nullptr, "cannot write " + path);
  AHRS_FUZZ_CHECK(size == 0 || gzwrite(g, data, static_cast<unsigned>(size)) == static_cast<int>(size), "gzwrite");
  AHRS_FUZZ_CHECK(gzclose(g) == Z_OK, "gzclose");
}

// The rows of a ReplayStream (its verdict in `ok`, its error in `err`).
void read_stream(const std::string& path, const io::ReadOptions& o, bool& ok, std::string& err, io::ReplayData& d) {
  io::ReplayStream s;
  ok = s.open(path, err, o);
  if (!ok) return;
  io::ReplayRow row;
  io::ReplayStream::Next n;
  while ((n = s.next(row)) == io::ReplayStream::Next::Row) d.rows.push_back(row);
  AHRS_FUZZ_CHECK(s.rows() == d.rows.size(), "ReplayStream::rows()");
  ok = n == io::ReplayStream::Next::End;
  err = ok ? std::string() : s.error();
  AHRS_FUZZ_CHECK(s.next(row) == n, "ReplayStream: a call after End/Error returns something else");
  static_cast<io::ReplayInfo&>(d) = s.info();
}

}  // namespace

int fuzz_replay_csv_gzip(const std::uint8_t* data, std::size_t size) {
  const std::string& path = temp_path();
  const bool raw = size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
  write_file(path, data, size, !raw);

  io::ReplayData file;
  std::string err_file;
  const bool ok_file = io::read_replay_csv(path, file, err_file);
  check_replay_result(path, ok_file, err_file, file, {});

  bool ok_stream = false;
  std::string err_stream;
  io::ReplayData stream;
  read_stream(path, {}, ok_stream, err_stream, stream);
  check_replay_result(path, ok_stream, err_stream, stream, {});
  AHRS_FUZZ_CHECK(ok_stream == ok_file, "ReplayStream and read_replay_csv disagree: '" + err_stream + "' / '" +
                                            err_file + "'");
  if (ok_file) check_same_rows(file, stream, "ReplayStream vs read_replay_csv");

  if (!raw) {
    io::ReplayData text;
    std::string err_text;
    const bool ok_text =
        io::parse_replay_csv(path, std::string(reinterpret_cast<const char*>(data), size), text, err_text);
    check_same_replay(ok_file, err_file, file, ok_text, err_text, text, "gzip file vs the same text");
  }
  std::remove(path.c_str());
  return 0;
}

}  // namespace ahrs::fuzz
