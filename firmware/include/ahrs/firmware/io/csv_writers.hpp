// Writers of the replay CSV (ReplayCsvWriter: recordings) and of the estimate CSV
// (EstimateCsvWriter): usable from the firmware loop, i.e. no heap per row: each row is formatted
// into a fixed member buffer with snprintf and written with fwrite.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

#include "ahrs/core/estimator.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"

namespace ahrs::firmware::io {

// Writes the replay CSV: metadata, header
//   t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z[,ref_qw,ref_qx,ref_qy,ref_qz,moving],status
// then one row per write_row(). Floats with 9 significant digits (exact float32 round trip).
// open()/metadata() may allocate; write_row() does not.
// What the two CSV writers share: the file (owned, or attached and not closed), the metadata
// lines before the header, the row count, flush and close.
class CsvOutput {
 public:
  CsvOutput() = default;
  CsvOutput(const CsvOutput&) = delete;
  CsvOutput& operator=(const CsvOutput&) = delete;
  ~CsvOutput() { (void)close(); }

  // `# key: value` lines; only before the first row. Newlines in key/value are replaced by spaces.
  [[nodiscard]] bool metadata(const char* key, const char* value) noexcept;
  [[nodiscard]] bool flush() noexcept;
  [[nodiscard]] bool close() noexcept;
  [[nodiscard]] std::size_t rows_written() const noexcept { return rows_; }

 protected:
  [[nodiscard]] bool open_path(const std::string& path, std::string& error);  // "-" = stdout
  void attach_file(std::FILE* f) noexcept;

  std::FILE* f_ = nullptr;
  bool owned_ = false;
  bool header_done_ = false;
  std::size_t rows_ = 0;
  std::array<char, 512> buf_{};
};

class ReplayCsvWriter : public CsvOutput {
 public:

  // Opens `path` for writing ("-" = stdout). Returns false with `error` set.
  [[nodiscard]] bool open(const std::string& path, bool with_reference, std::string& error);
  // Uses an already open FILE* (not closed by close()).
  void attach(std::FILE* f, bool with_reference) noexcept;
  // Header (written automatically by the first write_row if not called).
  [[nodiscard]] bool header() noexcept;
  // One sample. t_s in seconds; status = SampleFlag bits (+ kStatusSensorDropout).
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
  void attach(std::FILE* f) noexcept;
  // Standard metadata block: program, version, estimator kind and every parameter, source, frame.
  [[nodiscard]] bool standard_metadata(const core::EstimatorParams& params, const char* source) noexcept;
  [[nodiscard]] bool header() noexcept;
  [[nodiscard]] bool write_row(double t_s, const core::Output& out) noexcept;
};

}  // namespace ahrs::firmware::io
