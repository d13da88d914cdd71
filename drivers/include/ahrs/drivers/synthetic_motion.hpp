// Deterministic synthetic motion with known truth, for the simulated chip.
//
// Motion: smooth rotation (angular rate = sum of sinusoids per axis, integrated into the truth
// quaternion sensor->ENU) and smooth translation (sinusoidal position in ENU). Sensor model
// (MPU9250_REFERENCE.md §7): white gyro noise with density 0.01 deg/s/sqrt(Hz), accel noise
// 300 ug/sqrt(Hz), a constant gyro bias, magnetometer white noise; the earth field has a
// configurable magnitude (~50 uT) and dip. Discrete noise sigma = density * sqrt(rate/2).
// Same seed -> same samples on every platform (own splitmix64 + Box-Muller, no <random>).
#pragma once

#include <array>
#include <cstdint>

#include "ahrs/drivers/sample_source.hpp"

namespace ahrs::drivers {

struct SyntheticMotionParams {
  std::uint64_t seed = 1;
  double rate_hz = 200.0;                 // sample rate of the source
  double duration_s = 10.0;               // NoData after this
  double rot_amplitude_rads = 1.5;        // peak angular rate per axis
  double rot_base_freq_hz = 0.13;         // axes use multiples/offsets of this
  double trans_amplitude_m = 0.05;        // peak position per axis
  double trans_freq_hz = 0.7;
  float gyro_noise_dps_rtHz = 0.01f;      // PS Table 1
  float accel_noise_ug_rtHz = 300.0f;     // PS Table 2
  std::array<float, 3> gyro_bias_dps{0.1f, -0.15f, 0.2f};
  float mag_noise_uT = 0.3f;              // not in the datasheet (§7): chosen
  float field_uT = 50.0f;
  float dip_deg = 60.0f;                  // field points down-north
  bool moving = true;                     // false: the sensor rests (flat, face up)
  double rest_s = 0.0;                    // with moving: the sensor rests this long first (as
                                          // when switched on), then the motion starts from there
  bool noise = true;
};

class SyntheticMotion final : public SampleSource {
 public:
  explicit SyntheticMotion(const SyntheticMotionParams& p = {}) noexcept;
  [[nodiscard]] hal::Status next(TruthSample& out) noexcept override;
  [[nodiscard]] const hal::ErrorInfo& last_error() const noexcept override { return err_; }
  void restart() noexcept;
  [[nodiscard]] const SyntheticMotionParams& params() const noexcept { return p_; }

 private:
  [[nodiscard]] double gauss() noexcept;
  [[nodiscard]] std::uint64_t next_u64() noexcept;
  SyntheticMotionParams p_;
  hal::ErrorInfo err_{};
  std::uint64_t rng_ = 0;
  std::uint64_t index_ = 0;
  std::array<double, 4> q_{1.0, 0.0, 0.0, 0.0};  // sensor -> ENU
};

}  // namespace ahrs::drivers
