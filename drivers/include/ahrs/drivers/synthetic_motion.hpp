// Deterministic synthetic motion with known truth, for the simulated chip.
//
// Motion: smooth rotation (angular rate = sum of sinusoids per axis, integrated into the truth
// quaternion sensor->ENU) and smooth translation (sinusoidal position in ENU). Sensor model
// (MPU9250_REFERENCE.md §7): white gyro noise with density 0.01 deg/s/sqrt(Hz), accel noise
// 300 ug/sqrt(Hz), a constant gyro bias, magnetometer white noise; the earth field has a
// configurable magnitude (~50 uT) and dip. Discrete noise sigma = density * sqrt(rate/2).
// Same seed -> same samples on every platform (own splitmix64 + Box-Muller, no <random>).
//
// Stress cases with known truth (all off by default; off, the output is bit-for-bit what it was
// without them). Times are source times t (from the first sample, the rest included):
//   - gyro bias step: from bias_step_at_s on, the gyro bias is gyro_bias_dps + bias_step_rads;
//   - a magnet on the board: magnet_offset_uT is added to the measured field in the sensor frame
//     for magnet_on_s <= t < magnet_off_s (it turns with the sensor: a hard-iron offset);
//   - an external field disturbance: ext_field_uT (ENU) is added to the earth field for
//     ext_field_on_s <= t < ext_field_off_s (it stays in the earth frame: a magnet next to the
//     sensor's path, a steel structure);
//   - sustained linear acceleration: an earth-frame, horizontal acceleration a_lin between
//     lin_acc_on_s and lin_acc_off_s at lin_acc_freq_hz, |a_lin| = lin_acc_ms2: circular (a
//     translation on a circle of radius lin_acc_ms2 / om^2 without rotation, the direction of a_lin
//     turning) or an oscillation along east. It is the second derivative of a position whose
//     envelope ramps up and down smoothly over lin_acc_ramp_s (C2), so the velocity is 0 before and
//     after and bounded in between (during the ramps |a_lin| differs from lin_acc_ms2). The specific
//     force is R^T (a_base + a_lin + g_up), consistent with the truth orientation.
// The truth orientation (TruthSample::ref_q) does not depend on any of them.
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
  // A pose sequence instead of the motion (6 or 12; 0 = off): the sensor holds each pose for
  // pose_hold_s (at rest), then turns to the next in pose_turn_s about one body axis (smooth rate,
  // zero at both ends), cycling. The six: z up, x up, z down, x down, y up, y down (each axis up and
  // down once, as an accelerometer calibration asks); twelve adds six edges, tilted 45 degrees between
  // two faces (x+y, -x+y, x+z, x-z, y+z, -y+z up): the cross-axis terms need them.
  int poses = 0;
  double pose_hold_s = 4.0;
  double pose_turn_s = 2.0;

  // Stress cases (see the top of this file); the defaults switch them off.
  double bias_step_at_s = 0.0;                  // the step happens here [s]
  std::array<double, 3> bias_step_rads{};       // added to the gyro bias from then on [rad/s]
  std::array<double, 3> magnet_offset_uT{};     // sensor-frame field offset of the magnet [uT]
  double magnet_on_s = 0.0;                     // present for magnet_on_s <= t < magnet_off_s
  double magnet_off_s = 0.0;
  std::array<double, 3> ext_field_uT{};         // earth-frame (ENU) field added [uT]
  double ext_field_on_s = 0.0;                  // present for ext_field_on_s <= t < ext_field_off_s
  double ext_field_off_s = 0.0;
  double lin_acc_ms2 = 0.0;                     // |a_lin| between the ramps [m/s^2]
  double lin_acc_on_s = 0.0;                    // present for lin_acc_on_s <= t < lin_acc_off_s
  double lin_acc_off_s = 0.0;
  double lin_acc_freq_hz = 0.5;                 // turn / oscillation frequency [Hz]
  double lin_acc_ramp_s = 2.0;                  // smooth ramp of the envelope at both ends [s]
  bool lin_acc_circular = true;                 // false: oscillation along east

  // Sensor errors a calibration removes (the defaults: none; the gyro bias is gyro_bias_dps above),
  // applied in the sensor frame to the true values:
  //   mag_measured = soft_iron * mag_true + hard_iron     acc_measured = acc_scale .* acc_true + acc_offset
  std::array<double, 3> hard_iron_uT{};
  std::array<double, 9> soft_iron{1, 0, 0, 0, 1, 0, 0, 0, 1};  // row-major
  std::array<double, 3> acc_offset_ms2{};
  std::array<double, 3> acc_scale{1, 1, 1};
};

class SyntheticMotion final : public SampleSource {
 public:
  explicit SyntheticMotion(const SyntheticMotionParams& p = {}) noexcept;
  [[nodiscard]] hal::Status next(TruthSample& out) noexcept override;
  [[nodiscard]] const hal::ErrorInfo& last_error() const noexcept override { return err_; }
  void restart() noexcept;
  [[nodiscard]] const SyntheticMotionParams& params() const noexcept { return p_; }

  // Truth of the stress cases at source time t [s] (the sample with t_ns = t * 1e9 has these).
  [[nodiscard]] std::array<double, 3> gyro_bias_rads_at(double t) const noexcept;  // the total bias
  [[nodiscard]] bool magnet_on_at(double t) const noexcept;
  [[nodiscard]] bool ext_field_on_at(double t) const noexcept;
  [[nodiscard]] bool lin_acc_on_at(double t) const noexcept;
  [[nodiscard]] std::array<double, 3> lin_acc_enu_at(double t) const noexcept;  // a_lin, ENU [m/s^2]
  // The pose sequence's target k (sensor -> ENU, w first), k modulo the number of poses.
  [[nodiscard]] std::array<double, 4> pose(int k) const noexcept;

 private:
  [[nodiscard]] double gauss() noexcept;
  [[nodiscard]] std::uint64_t next_u64() noexcept;
  SyntheticMotionParams p_;
  hal::ErrorInfo err_{};
  std::uint64_t rng_ = 0;
  std::uint64_t index_ = 0;
  std::array<double, 4> q_{1.0, 0.0, 0.0, 0.0};  // sensor -> ENU
  // The pose sequence's current turn: body axis and angle, computed when turn turn_seg_ starts.
  std::int64_t turn_seg_ = -1;
  std::array<double, 3> turn_axis_{};
  double turn_angle_ = 0.0;
  [[nodiscard]] bool pose_rate(double t, std::array<double, 3>& w) noexcept;  // true while held
};

}  // namespace ahrs::drivers
