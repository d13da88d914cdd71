// Writers of the replay CSV (ReplayCsvWriter: recordings) and of the estimate CSV
// (EstimateCsvWriter): usable from the firmware loop, i.e. no heap per row. Rows are formatted with
// snprintf straight into a fixed block of whole lines; the block is written with write(2) when it
// is full and on flush(). A write that fails part-way is cut back (ftruncate) to the last complete
// line, so the file never ends mid-line; the rows lost are counted (rows_dropped()) and the error
// kept (error_number()). Writing goes on at the next block: a disk that frees up is written again.
// A path ending in ".gz" is written gzip-compressed (zlib, set up at open(); each block is one
// deflate with a sync flush, so the rows counted written are in the file): a failed write cuts
// the compressed stream there, and nothing more is written (torn(), compressed()).
// Also here: same_file() / check_distinct_paths(), the check that two outputs (or an output and an
// input) of a command are not one file.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "ahrs/core/attitude_report.hpp"
#include "ahrs/core/estimator.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"

namespace ahrs::firmware::io {

// What the two CSV writers share: the file (owned, or attached and not closed), the metadata
// lines before the header, the row counts, flush and close.
// open()/metadata() may allocate; write_row() and flush() do not.
class CsvOutput {
 public:
  static constexpr std::size_t kMaxLine = 512;     // longest line (metadata longer: cut, still one line)
  static constexpr std::size_t kBlockBytes = 4096;  // lines collected before one write(2)

  CsvOutput() noexcept;
  CsvOutput(const CsvOutput&) = delete;
  CsvOutput& operator=(const CsvOutput&) = delete;
  ~CsvOutput();

  // `# key: value` lines; only before the first row. Newlines in key/value are replaced by spaces.
  [[nodiscard]] bool metadata(const char* key, const char* value) noexcept;
  // Writes the collected lines. False when a write failed (rows lost: rows_dropped()).
  [[nodiscard]] bool flush() noexcept;
  // flush() and close the file (when owned). False when rows were lost now or the close failed.
  [[nodiscard]] bool close() noexcept;
  // Rows that reached the file as complete lines.
  [[nodiscard]] std::size_t rows_written() const noexcept { return rows_; }
  // Rows lost to failed writes (and rows refused after the file could not be cut back).
  [[nodiscard]] std::size_t rows_dropped() const noexcept { return dropped_; }
  // Rows accepted and not yet written (0 after flush()/close()).
  [[nodiscard]] std::size_t rows_pending() const noexcept { return block_rows_; }
  // write(2) calls that failed or wrote short.
  [[nodiscard]] std::uint64_t write_failures() const noexcept { return write_failures_; }
  // errno of the last failed write (0: none).
  [[nodiscard]] int error_number() const noexcept { return errno_; }
  // True when a failed write left a partial line that could not be cut off (not a regular file):
  // nothing is written after it.
  [[nodiscard]] bool torn() const noexcept { return torn_; }
  // True when the file is written gzip-compressed (a path ending in ".gz").
  [[nodiscard]] bool compressed() const noexcept { return gz_ != nullptr; }
  // The path given to open() ("-" = standard output).
  [[nodiscard]] const char* path() const noexcept { return path_.c_str(); }

 protected:
  [[nodiscard]] bool open_path(const std::string& path, std::string& error);  // "-" = stdout
  // Room for one line of up to kMaxLine bytes at line(): writes the block first when needed.
  // False when that write lost rows (the line can still be committed).
  [[nodiscard]] bool make_room() noexcept;
  [[nodiscard]] char* line() noexcept { return block_.data() + len_; }
  // The `n` bytes at line() (ending in '\n') become part of the block.
  void commit(std::size_t n, bool is_row) noexcept;
  [[nodiscard]] bool write_block() noexcept;
  [[nodiscard]] bool is_open() const noexcept { return fd_ >= 0; }
  // A row that cannot be written (no header in the file, or too long): counted as dropped.
  [[nodiscard]] bool refuse_row() noexcept {
    ++dropped_;
    return false;
  }

  bool header_done_ = false;

 private:
  void reset_counts() noexcept;
  struct Gz;
  [[nodiscard]] bool write_all(const unsigned char* p, std::size_t n, int& err) noexcept;
  [[nodiscard]] bool deflate_out(const char* data, std::size_t n, int mode, int& err) noexcept;
  [[nodiscard]] bool write_gz_block() noexcept;
  std::unique_ptr<Gz> gz_;  // the deflate state of a .gz file (null: plain text)
  int fd_ = -1;
  bool owned_ = false;
  bool regular_ = false;  // a regular file: a partial line can be cut off
  bool torn_ = false;
  int errno_ = 0;
  std::size_t rows_ = 0;
  std::size_t dropped_ = 0;
  std::size_t block_rows_ = 0;  // rows in the block (a block holds rows or metadata, not both)
  std::uint64_t write_failures_ = 0;
  std::size_t len_ = 0;
  std::string path_;
  std::array<char, kBlockBytes + kMaxLine> block_{};
};

class ReplayCsvWriter : public CsvOutput {
 public:
  // Writes the replay CSV: metadata, header
  //   t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z[,ref_qw,ref_qx,ref_qy,ref_qz,moving],status
  // then one row per write_row(). Floats with 9 significant digits (exact float32 round trip).
  // Opens `path` for writing ("-" = stdout). Returns false with `error` set.
  [[nodiscard]] bool open(const std::string& path, bool with_reference, std::string& error);
  // Header, written to the file at once (written by the first write_row if not called).
  [[nodiscard]] bool header() noexcept;
  // One sample. t_s in seconds; status = SampleFlag bits (+ kStatusSensorDropout). False when
  // this row, or rows written by this call, were lost (rows_dropped()).
  [[nodiscard]] bool write_row(double t_s, const core::Vec3f& gyr_rads, const core::Vec3f& acc_ms2,
                               const core::Vec3f& mag_uT, std::uint32_t status) noexcept;
  [[nodiscard]] bool write_row(const ReplayRow& row) noexcept;

 private:
  bool with_ref_ = false;
};

// Writes the estimate CSV:
//   t_s,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,roll_comp_deg,pitch_comp_deg,yaw_comp_deg,flags
// with metadata (program version, estimator and parameters, source, nav frame of the Euler angles).
class EstimateCsvWriter : public CsvOutput {
 public:
  [[nodiscard]] bool open(const std::string& path, std::string& error);
  // Standard metadata block: program, version, estimator kind and every parameter, source, frame,
  // north (magnetic: the rows are the estimator's own attitude).
  [[nodiscard]] bool standard_metadata(const core::EstimatorParams& params, const char* source) noexcept;
  // `declination_deg`: the declination `ahrs run` turned its telemetry streams to true north with
  // (this file stays relative to magnetic north), or "none".
  [[nodiscard]] bool declination_metadata(const core::Declination& d) noexcept;
  [[nodiscard]] bool header() noexcept;
  [[nodiscard]] bool write_row(double t_s, const core::Output& out) noexcept;
};

// True when paths `a` and `b` name one file: by device and inode when both exist (symlinks
// followed, hard links equal), else by the absolute normalised path (a dangling symlink taken to
// its target, which opening for writing would create). "-" is the standard output (its file when
// redirected). Character devices of the memory driver (/dev/null, /dev/zero, /dev/full) are never
// the same file: nothing written there is kept.
[[nodiscard]] bool same_file(const std::string& a, const std::string& b);

// A path a command reads or writes, with the option that named it ("--record", "FILE").
struct NamedPath {
  std::string option;
  std::string path;  // "" = not given (skipped)
  bool output = true;
};
// Every output must be a file of its own, apart from the other outputs and from every input.
// "" or "OPT 'PATH' and OPT2 'PATH2' are the same file: ..." for the first pair that is not.
[[nodiscard]] std::string check_distinct_paths(const std::vector<NamedPath>& paths);

}  // namespace ahrs::firmware::io
