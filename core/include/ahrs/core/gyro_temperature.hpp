// Gyro bias over die temperature (the MPU-9250's zero-rate output moves with temperature,
// MPU9250_REFERENCE.md §4): the model the conditioner applies, and its fit from rest periods.
//
//   bias(T) = c0 + c1 (Tc - ref) [+ c2 (Tc - ref)^2 + c3 (Tc - ref)^3]   per axis, sensor frame [rad/s]
//   Tc = T clamped to [lo, hi], the fitted range: outside it the edge's value is used (and counted).
//
// The model (GyroTempModel, gyro_temp_bias) is float, allocation-free and OS-free: evaluated on
// every sample (Horner, at most 3 multiply-adds per axis). The fit (GyroTempCollector,
// fit_gyro_temperature) runs off the hot path in double and may allocate.
//
// The fit's rule: rest windows (window_samples samples each, judged still as `ahrs calibrate gyro`
// judges a rest: RestFitOptions) give points (mean temperature, mean gyro). At least min_points
// points over at least min_range_degC are needed (refused otherwise, with the reason). Both a
// linear and a cubic least-squares fit are made (temperatures scaled to [-1, 1] for the normal
// equations; a pivot below 1e-12 of the diagonal is singular: refused); the cubic one is kept only
// when its largest per-axis residual RMS is below cubic_ratio times the linear one's AND lower by
// more than cubic_min_gain_rads (the cubic terms must explain something the noise does not), else
// the linear one.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include "ahrs/core/calibration_fit.hpp"
#include "ahrs/core/rotation.hpp"

namespace ahrs::core {

struct GyroTempModel {
  bool enabled = false;
  int order = 1;  // 1 (linear) or 3 (cubic)
  float ref_degC = 0.0f;
  float lo_degC = 0.0f, hi_degC = 0.0f;  // the fitted range
  // coeff[k][axis]: rad/s per degC^k, of (T - ref)^k; unused orders are 0
  std::array<Vec3f, 4> coeff{};
};

// The limits a usable model keeps (the reader of a calibration file and the fit check them).
inline constexpr float kGyroTempMinDegC = -60.0f;
inline constexpr float kGyroTempMaxDegC = 150.0f;
inline constexpr float kGyroTempMaxBiasRads = 1.0f;  // |bias| anywhere in the range (57 deg/s)

// "" when `m` is usable: order 1 or 3, finite coefficients, -60 <= lo < hi <= 150, lo <= ref <= hi,
// |bias| <= kGyroTempMaxBiasRads over the range (checked at 33 points). Otherwise what is wrong.
[[nodiscard]] const char* validate_gyro_temp(const GyroTempModel& m) noexcept;

// bias(T) at T clamped to the fitted range; `side` = -1 below it, +1 above it, 0 inside.
[[nodiscard]] Vec3f gyro_temp_bias(const GyroTempModel& m, float temp_degC, int& side) noexcept;

// ---- the fit ----------------------------------------------------------------------------------

struct GyroTempPoint {
  double temp_degC = 0.0;
  Vec3d bias_rads{};
};

struct GyroTempFitOptions {
  double min_range_degC = 10.0;       // narrower: refused (a bias(T) extrapolated from less is a guess)
  std::size_t min_points = 8;         // rest windows needed
  double cubic_ratio = 0.8;           // the cubic fit is kept when its residual is below this x linear's
  double cubic_min_gain_rads = 5e-5;  // ... and lower by more than this [rad/s] (0.003 deg/s)
};

struct GyroTempFit {
  bool ok = false;
  std::string reason;       // why refused (empty when ok)
  bool too_narrow = false;  // refused because the points span less than min_range_degC
  GyroTempModel model{};
  std::size_t points = 0;
  double lo_degC = 0.0, hi_degC = 0.0;  // the temperatures of the points
  Vec3d residual_rads{};                // per-axis RMS residual of the kept model over the points
  double linear_residual_rads = 0.0;    // the largest per-axis RMS residual of each order
  double cubic_residual_rads = 0.0;     // (0 when the cubic fit could not be made)
};

[[nodiscard]] GyroTempFit fit_gyro_temperature(const std::vector<GyroTempPoint>& points,
                                               const GyroTempFitOptions& opt = {});

// Rest windows from a stream of samples (sensor frame, with the die temperature): every
// window_samples samples become one point when they were still (RestAccumulator's rule), else
// they are counted as moving. Non-finite temperatures end the window without a point.
class GyroTempCollector {
 public:
  explicit GyroTempCollector(std::size_t window_samples = 200, const RestFitOptions& rest = {})
      : window_(window_samples), rest_opt_(rest) {
    rest_opt_.min_samples = window_samples;
  }
  void reserve(std::size_t windows) { points_.reserve(windows); }
  void add(const Vec3f& gyr_rads, const Vec3f& acc_ms2, float temp_degC);
  [[nodiscard]] const std::vector<GyroTempPoint>& points() const noexcept { return points_; }
  [[nodiscard]] std::size_t moving_windows() const noexcept { return moving_; }
  [[nodiscard]] std::size_t no_temperature_windows() const noexcept { return no_temp_; }

 private:
  void close_window();
  std::size_t window_;
  RestFitOptions rest_opt_;
  RestAccumulator rest_{};
  bool temp_bad_ = false;
  double temp_sum_ = 0.0;
  std::vector<GyroTempPoint> points_;
  std::size_t moving_ = 0, no_temp_ = 0;
};

}  // namespace ahrs::core
