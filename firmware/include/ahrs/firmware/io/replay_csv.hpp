// The replay CSV format (../shared/design/REPLAY_FORMAT.md): reader and writers.
//
// Reader: plain or gzip files (zlib reads both), loads everything into memory at start-up (heap is
// fine there). Every rule of REPLAY_FORMAT.md is enforced; errors read
// "file:line:column: expected ..., found ...".
//
// Writers (ReplayCsvWriter, EstimateCsvWriter): usable from the firmware loop, i.e. no heap per
// row: each row is formatted into a fixed member buffer with snprintf and written with fwrite.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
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

struct ReplayRow {
  double t_s = 0.0;
  core::Vec3f gyr_rads{};
  core::Vec3f acc_ms2{};
  core::Vec3f mag_uT{};
  core::Quatf ref_q{};    // nan where unknown or when the file has no ref_* columns
  std::int8_t moving = -1;  // 0/1; -1 when the file has no `moving` column
  std::uint32_t status = 0; // 0 when the file has no `status` column
  bool mag_fresh = true;    // from `status` (not stale/overflow/invalid) and finite mag
};

struct ReplayWarning {
  std::string text;  // "file:line:column: ..." or "file: ..."
};

struct ReplayData {
  std::string path;
  std::vector<std::pair<std::string, std::string>> metadata;  // `# key: value`, in file order
  std::vector<std::string> columns;                           // header, as written
  bool has_ref = false;
  bool has_moving = false;
  bool has_status = false;
  double rate_hz = 0.0;       // metadata rate_hz, else 1 / median(dt)
  std::size_t gap_count = 0;  // dt > 3 nominal periods
  double max_gap_s = 0.0;
  std::size_t truncated_rows_dropped = 0;  // only with ReadOptions::allow_truncated_last_line
  std::vector<ReplayWarning> warnings;
  std::vector<ReplayRow> rows;

  // The metadata value for `key` or nullptr.
  [[nodiscard]] const std::string* meta(const std::string& key) const;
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

// A row as the sample conditioner takes it (core::SampleConditioner builds the estimator input:
// dt, calibration, mount, magnetometer policy). The magnetometer is Fresh when the row says so,
// otherwise Held.
[[nodiscard]] core::SensorSample sensor_sample(const ReplayRow& row) noexcept;

}  // namespace ahrs::firmware::io
