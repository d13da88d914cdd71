// Calibration files (TOML, read with toml++): what `ahrs calibrate` writes and what run, replay and
// eval apply through core::SampleConditioner. Every section is optional:
//
//   format_version = 1
//   [device]                      # where the fits came from (informative)
//   who_am_i = "0x71"  bus = "spi:/dev/spidev0.0"  date = "2026-12-16T22:41:00Z"  temperature_degC = 31.2
//   [gyro]    bias_rads = [x, y, z]   std_rads = 0.003   samples = 2000
//   [accel]   offset_ms2 = [x, y, z]  matrix = [[..], [..], [..]]  residual_ms2 = 0.004  poses = 6
//   [mag]     offset_uT = [x, y, z]   matrix = [[..], [..], [..]]  field_uT = 48.1  residual_uT = 0.3
//             coverage = 0.97  samples = 3000
//   [gyro_temperature]              # `ahrs calibrate gyro-temperature`: bias(T), core/gyro_temperature.hpp
//   order = 1 (linear) or 3 (cubic)  ref_degC = 35.0  range_degC = [20.1, 49.9]
//   coeff_x = [c0, c1 (, c2, c3)]  coeff_y = [...]  coeff_z = [...]   # rad/s per degC^k of (T - ref)^k
//   residual_rads = [x, y, z]  points = 150
//   With it the conditioner subtracts bias(T) of the die temperature instead of [gyro] bias_rads.
//
// Applied as  gyr = gyr_raw - bias;  acc = matrix (acc_raw - offset);  mag = matrix (mag_raw - offset).
// A file of another format_version, a non-finite value, a singular matrix or an unknown key is an
// error naming file:line:column and the key.
#pragma once

#include <array>
#include <string>

#include "ahrs/core/sample_conditioner.hpp"

namespace ahrs::firmware::io {

inline constexpr int kCalibrationFormatVersion = 1;

struct CalibrationFile {
  // [device]
  std::string who_am_i, bus, date;
  double temperature_degC = 0.0;
  bool has_temperature = false;
  // the corrections (identity where a section is absent)
  core::Calibration cal{};
  bool has_gyro = false, has_accel = false, has_mag = false;
  // fit quality, as written by `ahrs calibrate`
  double gyro_std_rads = 0.0;
  long gyro_samples = 0;
  double accel_residual_ms2 = 0.0;
  long accel_poses = 0;
  double mag_field_uT = 0.0, mag_residual_uT = 0.0, mag_coverage = 0.0;
  long mag_samples = 0;
  // [gyro_temperature] (the model itself is cal.gyro_temp)
  bool has_gyro_temp = false;
  core::Vec3f gyro_temp_residual_rads{};
  long gyro_temp_points = 0;
  std::array<int, 3> gyro_temp_terms{};  // coefficients read per axis (the reader checks order + 1)
};

// Reads `path` into `out` (a fresh CalibrationFile). False with `error` ("file:line:col: key: what").
[[nodiscard]] bool load_calibration_file(const std::string& path, CalibrationFile& out, std::string& error);
[[nodiscard]] bool parse_calibration_text(const std::string& name, const std::string& text, CalibrationFile& out,
                                          std::string& error);
// The TOML text of `c` (the sections it has).
[[nodiscard]] std::string format_calibration(const CalibrationFile& c);
// Writes `c` to `path` atomically: PATH.tmp in the same directory, flushed and fsync'ed, renamed
// over PATH (the directory synced). keep_backup: the file it replaces is kept as PATH.bak first.
// False with `error`; a failed write (a full disk) leaves PATH as it was.
[[nodiscard]] bool save_calibration_file(const std::string& path, const CalibrationFile& c,
                                         std::string& error, bool keep_backup = false);
// One line for the user saying what `c` (read from `path`) corrects, e.g.
//   calibration /etc/ahrs/calibration.toml: [gyro] [mag] applied (fitted on spi:/dev/spidev0.0, 2026-12-16T22:41:00Z)
// or, for a file with no [gyro], [accel] or [mag] section (the packaged /etc/ahrs/calibration.toml):
//   calibration /etc/ahrs/calibration.toml: no [gyro], [accel] or [mag] section yet: the identity (...)
[[nodiscard]] std::string describe_calibration(const std::string& path, const CalibrationFile& c);
// The line said when the estimator's gyro bias learning is off (core::disable_gyro_bias_learning):
// which bias is corrected then (the calibration's, in deg/s, or none).
[[nodiscard]] std::string bias_learning_off_note(const core::Calibration& cal);

}  // namespace ahrs::firmware::io
