#include "ahrs/core/gyro_bias.hpp"

#include <cmath>

#include "ahrs/core/attitude_estimator.hpp"

namespace ahrs::core {

void StartupGyroBias::configure(const GyroBiasParams& p) noexcept {
  p_ = p;
  reset();
}

void StartupGyroBias::reset() noexcept {
  mean_ = {0.0f, 0.0f, 0.0f};
  acc_norm_mean_ = 0.0f;
  n_ = 0;
  rest_s_ = 0.0f;
  bias_ = {0.0f, 0.0f, 0.0f};
  open_ = p_.window_s > 0.0f;
  applied_ = false;
}

const Vec3f& StartupGyroBias::update(const Vec3f& gyr_rads, const Vec3f& acc_ms2, float dt_s) noexcept {
  if (!open_) return bias_;
  const float acc_norm = std::sqrt(acc_ms2[0] * acc_ms2[0] + acc_ms2[1] * acc_ms2[1] + acc_ms2[2] * acc_ms2[2]);
  if (n_ > 0) {
    const float dx = gyr_rads[0] - mean_[0], dy = gyr_rads[1] - mean_[1], dz = gyr_rads[2] - mean_[2];
    const bool gyr_moving = dx * dx + dy * dy + dz * dz > p_.rest_gyr_rads * p_.rest_gyr_rads;
    const bool acc_moving = std::fabs(acc_norm - acc_norm_mean_) > p_.rest_acc_ms2;
    if (gyr_moving || acc_moving) {  // motion: the window ends with what it has
      open_ = false;
      if (rest_s_ >= p_.min_rest_s) {
        bias_ = mean_;
        applied_ = true;
      } else {
        bias_ = {0.0f, 0.0f, 0.0f};
        applied_ = false;
      }
      return bias_;
    }
    if (dt_s > 0.0f && dt_s < 1.0f) rest_s_ += dt_s;  // a gap in the data is not rest
  }
  ++n_;
  const float inv_n = 1.0f / static_cast<float>(n_);
  for (int i = 0; i < 3; ++i) mean_[i] += (gyr_rads[i] - mean_[i]) * inv_n;
  acc_norm_mean_ += (acc_norm - acc_norm_mean_) * inv_n;
  if (rest_s_ >= p_.min_rest_s) {
    bias_ = mean_;
    applied_ = true;
  }
  if (rest_s_ >= p_.window_s) open_ = false;  // enough rest: frozen
  return bias_;
}

// AttitudeEstimator::step lives here: the bias stage in front of the paper's filter (step_ekf,
// attitude_estimator.cpp). Non-finite gyro or accel samples do not feed the window (the filter
// flags them); the current bias is still subtracted.

Output AttitudeEstimator::step(const Sample& s) noexcept {
  const bool carried = (carry_[0] != 0.0f) | (carry_[1] != 0.0f) | (carry_[2] != 0.0f);
  if (params_.gyro_bias.window_s <= 0.0f && !carried) return step_ekf(s);
  Sample c = s;
  c.gyr_rads = {s.gyr_rads[0] - carry_[0], s.gyr_rads[1] - carry_[1], s.gyr_rads[2] - carry_[2]};
  Vec3f b{};
  if (params_.gyro_bias.window_s > 0.0f) {
    const bool finite = std::isfinite(c.gyr_rads[0] + c.gyr_rads[1] + c.gyr_rads[2] + s.acc_ms2[0] + s.acc_ms2[1] +
                                      s.acc_ms2[2]) &&
                        std::isfinite(s.dt_s);
    b = finite ? gyro_bias_.update(c.gyr_rads, s.acc_ms2, s.dt_s) : gyro_bias_.bias();
    c.gyr_rads = {c.gyr_rads[0] - b[0], c.gyr_rads[1] - b[1], c.gyr_rads[2] - b[2]};
  }
  Output o = step_ekf(c);
  o.gyro_bias_rads = {carry_[0] + b[0], carry_[1] + b[1], carry_[2] + b[2]};
  return o;
}

Vec3f AttitudeEstimator::gyro_bias() const noexcept {
  const Vec3f& b = gyro_bias_.bias();
  return {carry_[0] + b[0], carry_[1] + b[1], carry_[2] + b[2]};
}

void AttitudeEstimator::reinitialise() noexcept {
  const Vec3f b = gyro_bias();
  reset();
  carry_ = b;
}

}  // namespace ahrs::core
