// ahrs::core::StartupGyroBias: the gyro bias estimated over the rest at start-up.
//
// Not part of the paper's method: its EKF has no bias state, and BROAD's recordings carry an
// uncorrected gyro bias of 0.1-0.5 deg/s per axis (ANCHORS.md) that the EKF turns into heading and
// inclination drift. The sensor sits still when it is switched on (a board on a bench, a drone
// before take-off, every BROAD trial): the mean gyro over that rest is the bias, and it is
// subtracted from every sample before the EKF.
//
// Causal and bounded: the window is open from the first sample until window_s of rest have been
// collected or motion is seen (a gyro sample deviating from the running mean by more than
// rest_gyr_rads, or |acc| deviating from the running mean of |acc| by more than rest_acc_ms2),
// whichever comes first. While open, the running mean is applied once min_rest_s of rest have been
// collected; at close, the mean is frozen (or stays zero when the rest was shorter than
// min_rest_s, e.g. a sensor switched on while moving). Float, no heap, no OS.
#pragma once

#include <cstdint>

#include "ahrs/core/estimator.hpp"

namespace ahrs::core {

class StartupGyroBias {
 public:
  explicit StartupGyroBias(const GyroBiasParams& p = {}) noexcept { configure(p); }

  void configure(const GyroBiasParams& p) noexcept;
  void reset() noexcept;

  // Feeds one sample (dt_s: time since the previous sample; finite inputs only: the caller skips
  // non-finite ones) and returns the bias to subtract from this sample's gyro [rad/s].
  const Vec3f& update(const Vec3f& gyr_rads, const Vec3f& acc_ms2, float dt_s) noexcept;

  // Outcome of the window, for diagnostics.
  [[nodiscard]] const Vec3f& bias() const noexcept { return bias_; }
  [[nodiscard]] bool window_open() const noexcept { return open_; }
  [[nodiscard]] float rest_s() const noexcept { return rest_s_; }  // rest collected [s]
  [[nodiscard]] bool applied() const noexcept { return applied_; }  // bias_ != 0 from the rest

 private:
  GyroBiasParams p_{};
  Vec3f mean_{};            // running mean of the gyro over the rest (mean += (x - mean) / n)
  float acc_norm_mean_ = 0.0f;  // running mean of |acc|
  std::uint32_t n_ = 0;
  float rest_s_ = 0.0f;
  Vec3f bias_{};
  bool open_ = true;
  bool applied_ = false;
};

}  // namespace ahrs::core
