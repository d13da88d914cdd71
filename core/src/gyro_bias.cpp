#include "ahrs/core/gyro_bias.hpp"

#include <cmath>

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

}  // namespace ahrs::core
