// The replay CSV format (../shared/design/REPLAY_FORMAT.md): reader and writers.
//
// Readers: plain or gzip files (zlib reads both). read_replay_csv loads every row into memory (for
// the tools that need the whole file); ReplayStream yields one row at a time through a fixed line
// buffer (memory independent of the file's length). Both run the same line parser: every rule of
// REPLAY_FORMAT.md is enforced; errors read "file:line:column: expected ..., found ...".
//
// Writers (ReplayCsvWriter, EstimateCsvWriter): usable from the firmware loop, i.e. no heap per
// row: each row is formatted into a fixed member buffer with snprintf and written with fwrite.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/sample_conditioner.hpp"

namespace ahrs::firmware::io {

// Bits of the optional `status` column that the reader interprets itself (the column holds the
// drivers' SampleFlag bits, drivers/include/ahrs/drivers/imu_sample.hpp, plus this one).
// kStatusSensorDropout: the recorder had no gyro/accel sample for this row; nan is allowed in the
// gyr_* and acc_* columns of that row only.
inline constexpr std::uint32_t kStatusSensorDropout = 1u << 31;
// SampleFlag bits that allow nan in mag_* (kSampleMagOverflow | kSampleMagInvalid) and that make a
// row's magnetometer not fresh (additionally kSampleMagStale).
inline constexpr std::uint32_t kStatusMagUnusable = (1u << 2) | (1u << 9);
inline constexpr std::uint32_t kStatusMagNotFresh = kStatusMagUnusable | (1u << 1);
// The driver's saturation flags (SampleFlag kSampleAccSaturated, kSampleGyrSaturated): the row's
// accelerometer / gyro is not used by the estimator (Sample::acc_valid / gyr_valid).
inline constexpr std::uint32_t kStatusAccSaturated = 1u << 3;
inline constexpr std::uint32_t kStatusGyrSaturated = 1u << 4;

struct ReplayRow {
  double t_s = 0.0;
  core::Vec3f gyr_rads{};
  core::Vec3f acc_ms2{};
  core::Vec3f mag_uT{};
  core::Quatf ref_q{};    // nan where unknown or when the file has no ref_* columns
  std::int8_t moving = -1;  // 0/1; -1 when the file has no `moving` column
  std::uint32_t status = 0; // 0 when the file has no `status` column
  bool mag_fresh = true;    // from `status` (not stale/overflow/invalid) and finite mag
  float temp_degC = std::numeric_limits<float>::quiet_NaN();  // optional `temp_degC` column; nan without
};

struct ReplayWarning {
  std::string text;  // "file:line:column: ..." or "file: ..."
};

// Everything of a recording but its rows.
struct ReplayInfo {
  std::string path;
  std::vector<std::pair<std::string, std::string>> metadata;  // `# key: value`, in file order
  std::vector<std::string> columns;                           // header, as written
  bool has_ref = false;
  bool has_moving = false;
  bool has_status = false;
  bool has_temp = false;  // a `temp_degC` column (die temperature): ahrs calibrate gyro-temperature --from
  double rate_hz = 0.0;       // metadata rate_hz, else 1 / median(dt) (ReplayStream: of the
                              // first kLookaheadRows rows)
  std::size_t gap_count = 0;  // dt > 3 nominal periods
  double max_gap_s = 0.0;
  std::size_t truncated_rows_dropped = 0;  // only with ReadOptions::allow_truncated_last_line
  std::vector<ReplayWarning> warnings;

  // The metadata value for `key` or nullptr.
  [[nodiscard]] const std::string* meta(const std::string& key) const;
};

struct ReplayData : ReplayInfo {
  std::vector<ReplayRow> rows;
  // Number of rows with moving == 1 and a finite reference (the rows the metrics score).
  [[nodiscard]] std::size_t scored_rows() const;
};

struct ReadOptions {
  std::size_t max_rows = 0;               // 0 = all; otherwise stop after this many data rows (the
                                          // file is then read only as far as needed)
  bool allow_truncated_last_line = false; // false: a last line without '\n' is an error;
                                          // true: it is dropped and reported as a warning
  bool require_reference = false;         // error if the header has no ref_* columns
};

// Reads `path` into `out`. Returns false with `error` set ("file:line:column: ...") on any
// violation of the format. Warnings (gaps, dropped truncated line) land in out.warnings.
[[nodiscard]] bool read_replay_csv(const std::string& path, ReplayData& out, std::string& error,
                                   const ReadOptions& options = {});

// Parses text already in memory (what read_replay_csv does after reading the file); `path` is used
// in the messages only. Exposed for tests.
[[nodiscard]] bool parse_replay_csv(const std::string& path, const std::string& text, ReplayData& out,
                                    std::string& error, const ReadOptions& options = {});

// A recording read row by row. open() reads the metadata, the header and up to kLookaheadRows rows
// (the nominal rate when there is no rate_hz metadata; an error in them fails open()); next()
// then yields the rows. The line buffer is allocated by open(); next() allocates only to format an
// error or to keep a metadata line that follows the header. Gaps and the truncated-line warning
// are complete in info() once next() returned End.
class ReplayStream {
 public:
  static constexpr std::size_t kLookaheadRows = 1024;
  static constexpr std::size_t kMaxLineBytes = 1u << 16;  // a longer line is an error
  enum class Next { Row, End, Error };

  ReplayStream();
  ~ReplayStream();
  ReplayStream(const ReplayStream&) = delete;
  ReplayStream& operator=(const ReplayStream&) = delete;

  // Returns false with `error` set ("file:line:column: ..." or "file: ...").
  [[nodiscard]] bool open(const std::string& path, std::string& error, const ReadOptions& options = {});
  // The next row; End after the last one (or after ReadOptions::max_rows); Error with error() set.
  // After End or Error every call returns the same.
  [[nodiscard]] Next next(ReplayRow& row);
  [[nodiscard]] const ReplayInfo& info() const noexcept;
  [[nodiscard]] const std::string& error() const noexcept;
  [[nodiscard]] std::size_t rows() const noexcept;  // rows yielded so far
  // Compressed bytes consumed and the file's size (progress); 0 when unknown.
  [[nodiscard]] std::uint64_t bytes_read() const noexcept;
  [[nodiscard]] std::uint64_t file_bytes() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A row as the sample conditioner takes it (core::SampleConditioner builds the estimator input:
// dt, calibration, mount, magnetometer policy). The magnetometer as `ahrs run` takes it from the
// driver: Invalid when the status flags an overflow / invalid value or a value is not finite, Held
// when the status flags it stale, Fresh otherwise.
[[nodiscard]] core::SensorSample sensor_sample(const ReplayRow& row) noexcept;

// The recording's magnetometer policy: metadata `mag_hold` ("true" / "false", as `ahrs run
// --record` writes it). Returns false with `error` for another value; `hold` is false (a Held
// value is not used) when the key is absent.
inline constexpr const char* kMagHoldKey = "mag_hold";
[[nodiscard]] bool recording_mag_hold(const ReplayInfo& info, bool& hold, std::string& error);

}  // namespace ahrs::firmware::io
