// SampleConditioner: calibration, mount rotation, dt, magnetometer hold. See the header.
#include "ahrs/core/sample_conditioner.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace ahrs::core {

namespace {

bool finite(const Mat3f& m) noexcept {
  for (const auto& row : m)
    for (const float x : row)
      if (!std::isfinite(x)) return false;
  return true;
}

float det3(const Mat3f& m) noexcept {
  return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
         m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
         m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
}

bool is_identity(const Mat3f& m) noexcept {
  for (std::size_t i = 0; i < 3; ++i)
    for (std::size_t j = 0; j < 3; ++j)
      if (m[i][j] != (i == j ? 1.0f : 0.0f)) return false;
  return true;
}

bool is_zero(const Vec3f& v) noexcept { return v[0] == 0.0f && v[1] == 0.0f && v[2] == 0.0f; }

bool finite(const Vec3f& v) noexcept {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

}  // namespace

const char* SampleConditioner::configure(const ConditionerConfig& cfg) noexcept {
  if (!finite(cfg.mount) || !is_rotation(cfg.mount, 1e-3f))
    return "mount: not a proper rotation matrix (orthonormal, determinant +1)";
  const Calibration& c = cfg.calibration;
  if (!finite(c.gyro_bias_rads) || !finite(c.acc_offset_ms2) || !finite(c.mag_offset_uT))
    return "calibration: an offset is not finite";
  if (!finite(c.acc_matrix) || !(std::fabs(det3(c.acc_matrix)) > 1e-6f))
    return "calibration: the accelerometer matrix is not finite or singular";
  if (!finite(c.mag_matrix) || !(std::fabs(det3(c.mag_matrix)) > 1e-6f))
    return "calibration: the magnetometer matrix is not finite or singular";
  if (c.gyro_temp.enabled && validate_gyro_temp(c.gyro_temp)[0] != '\0')
    return "calibration: the gyro temperature model is not usable (order, range or coefficients)";
  cfg_ = cfg;
  temp_stats_ = GyroTempStats{};
  calibrated_ = c.gyro_temp.enabled || !is_zero(c.gyro_bias_rads) || !is_zero(c.acc_offset_ms2) ||
                !is_zero(c.mag_offset_uT) || !is_identity(c.acc_matrix) || !is_identity(c.mag_matrix);
  // A signed permutation has exactly one +-1 per row (a rotation's other entries are then 0).
  permutation_ = true;
  for (std::size_t i = 0; i < 3 && permutation_; ++i) {
    int found = -1;
    for (std::size_t j = 0; j < 3; ++j) {
      const float x = cfg.mount[i][j];
      if (x == 1.0f || x == -1.0f) {
        found = static_cast<int>(j);
        sign_[i] = x;
      } else if (x != 0.0f) {
        permutation_ = false;
      }
    }
    if (found < 0)
      permutation_ = false;
    else
      axis_[i] = static_cast<std::uint8_t>(found);
  }
  reset();
  return "";
}

bool SampleConditioner::set_mag_calibration(const Vec3f& offset_uT, const Mat3f& matrix) noexcept {
  if (!finite(offset_uT) || !finite(matrix) || !(std::fabs(det3(matrix)) > 1e-6f)) return false;
  cfg_.calibration.mag_offset_uT = offset_uT;
  cfg_.calibration.mag_matrix = matrix;
  calibrated_ = true;
  return true;
}

Vec3f SampleConditioner::to_body(const Vec3f& v) const noexcept {
  if (permutation_) return {sign_[0] * v[axis_[0]], sign_[1] * v[axis_[1]], sign_[2] * v[axis_[2]]};
  return mat_vec(cfg_.mount, v);
}

// The gyro bias to subtract: bias(T) with a temperature model and a die temperature, else the
// calibration's fixed one.
Vec3f SampleConditioner::gyro_bias(const SensorSample& s) noexcept {
  const Calibration& c = cfg_.calibration;
  if (!c.gyro_temp.enabled) return c.gyro_bias_rads;
  if (!s.temp_valid || !std::isfinite(s.temp_degC)) {
    ++temp_stats_.no_temperature;
    return c.gyro_bias_rads;
  }
  int side = 0;
  const Vec3f b = gyro_temp_bias(c.gyro_temp, s.temp_degC, side);
  GyroTempStats& st = temp_stats_;
  st.min_seen_degC = st.applied == 0 ? s.temp_degC : std::min(st.min_seen_degC, s.temp_degC);
  st.max_seen_degC = st.applied == 0 ? s.temp_degC : std::max(st.max_seen_degC, s.temp_degC);
  ++st.applied;
  st.below += side < 0 ? 1u : 0u;
  st.above += side > 0 ? 1u : 0u;
  return b;
}

Conditioned SampleConditioner::condition(const SensorSample& s, ConditionedSample& out) noexcept {
  if (have_prev_ && s.t_ns == prev_t_ns_) return Conditioned::Duplicate;
  if (have_prev_ && s.t_ns < prev_t_ns_) return Conditioned::Backwards;
  out.first = !have_prev_;
  out.dt_ns = have_prev_ ? s.t_ns - prev_t_ns_ : 0;
  out.t_ns = s.t_ns;
  out.temp_degC = s.temp_degC;
  out.in.dt_s = static_cast<float>(static_cast<double>(out.dt_ns) * 1e-9);
  if (calibrated_) {
    const Calibration& c = cfg_.calibration;
    const Vec3f bg = gyro_bias(s);
    out.gyro_cal_bias_rads = bg;
    const Vec3f g{s.gyr_rads[0] - bg[0], s.gyr_rads[1] - bg[1], s.gyr_rads[2] - bg[2]};
    const Vec3f a =
        mat_vec(c.acc_matrix, Vec3f{s.acc_ms2[0] - c.acc_offset_ms2[0], s.acc_ms2[1] - c.acc_offset_ms2[1],
                                    s.acc_ms2[2] - c.acc_offset_ms2[2]});
    const Vec3f m =
        mat_vec(c.mag_matrix, Vec3f{s.mag_uT[0] - c.mag_offset_uT[0], s.mag_uT[1] - c.mag_offset_uT[1],
                                    s.mag_uT[2] - c.mag_offset_uT[2]});
    out.in.gyr_rads = to_body(g);
    out.in.acc_ms2 = to_body(a);
    out.in.mag_uT = to_body(m);
  } else {
    out.gyro_cal_bias_rads = Vec3f{};
    out.in.gyr_rads = to_body(s.gyr_rads);
    out.in.acc_ms2 = to_body(s.acc_ms2);
    out.in.mag_uT = to_body(s.mag_uT);
  }
  out.in.mag_fresh = s.mag == MagState::Fresh || (cfg_.mag_hold && s.mag == MagState::Held);
  out.in.gyr_valid = s.gyr_valid;
  out.in.acc_valid = s.acc_valid;
  // Frozen-sensor detection on the values as the sensor gave them (bits: a NaN repeats too).
  std::array<std::uint32_t, 6> bits{};
  std::memcpy(bits.data(), s.gyr_rads.data(), sizeof(float) * 3);
  std::memcpy(bits.data() + 3, s.acc_ms2.data(), sizeof(float) * 3);
  run_ = run_ > 0 && bits == prev_bits_ ? (run_ < UINT32_MAX ? run_ + 1 : run_) : 1;
  prev_bits_ = bits;
  out.identical_run = run_;
  out.frozen = cfg_.frozen_samples > 0 && run_ >= cfg_.frozen_samples;
  prev_t_ns_ = s.t_ns;
  have_prev_ = true;
  return Conditioned::Step;
}

}  // namespace ahrs::core
