// GyroConsistency: the gyro's rotation against the accelerometer's. See the header.
#include "ahrs/core/gyro_check.hpp"

#include <cmath>

namespace ahrs::core {

namespace {

constexpr float kDegToRadF = 0.017453292519943295f;

float norm3(const Vec3f& v) noexcept { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

// v rotated by the inverse of the unit quaternion q: R(q)^T v (a direction fixed in the start frame,
// seen from the frame q has turned to).
Vec3f rotate_inv(const Quatf& q, const Vec3f& v) noexcept {
  const float w = q[0], x = -q[1], y = -q[2], z = -q[3];
  // t = 2 u x v, v' = v + w t + u x t
  const float tx = 2.0f * (y * v[2] - z * v[1]);
  const float ty = 2.0f * (z * v[0] - x * v[2]);
  const float tz = 2.0f * (x * v[1] - y * v[0]);
  return {v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz),
          v[2] + w * tz + (x * ty - y * tx)};
}

}  // namespace

void GyroConsistency::configure(const GyroConsistencyParams& p) noexcept {
  p_ = p;
  cos_max_ = std::cos(p.max_angle_deg * kDegToRadF);
  reset();
}

void GyroConsistency::reset() noexcept {
  ref_norm_ = 0.0f;
  started_ = false;
  bad_ = good_ = judged_ = 0;
  inconsistent_ = false;
}

void GyroConsistency::start(const Vec3f& u, float n) noexcept {
  u0_ = u;
  n0_ = n;
  q_ = {1.0f, 0.0f, 0.0f, 0.0f};
  elapsed_s_ = 0.0f;
  started_ = true;
}

bool GyroConsistency::step(const Vec3f& g, const Vec3f& a, float dt) noexcept {
  const float n = norm3(a);
  if (!(n > 0.0f) || !std::isfinite(n) || !std::isfinite(g[0] + g[1] + g[2])) {
    started_ = false;  // nothing to compare with: the next usable sample starts a window
    return inconsistent_;
  }
  if (ref_norm_ == 0.0f) ref_norm_ = n;
  const Vec3f u{a[0] / n, a[1] / n, a[2] / n};
  if (!started_ || !(dt > 0.0f) || dt > p_.window_s) {
    start(u, n);
    return inconsistent_;
  }
  // q <- q (x) (1, w dt / 2), renormalised
  const float hx = 0.5f * dt * g[0], hy = 0.5f * dt * g[1], hz = 0.5f * dt * g[2];
  Quatf r{q_[0] - q_[1] * hx - q_[2] * hy - q_[3] * hz, q_[1] + q_[0] * hx + q_[2] * hz - q_[3] * hy,
          q_[2] + q_[0] * hy + q_[3] * hx - q_[1] * hz, q_[3] + q_[0] * hz + q_[1] * hy - q_[2] * hx};
  const float rn = 1.0f / std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
  q_ = {r[0] * rn, r[1] * rn, r[2] * rn, r[3] * rn};
  elapsed_s_ += dt;
  if (elapsed_s_ < p_.window_s) return inconsistent_;
  const bool steady =
      std::fabs(n - ref_norm_) < 0.1f * ref_norm_ && std::fabs(n0_ - ref_norm_) < 0.1f * ref_norm_;
  const Vec3f pred = rotate_inv(q_, u0_);
  start(u, n);
  if (!steady) return inconsistent_;
  ++judged_;
  const bool bad = pred[0] * u[0] + pred[1] * u[1] + pred[2] * u[2] < cos_max_;
  if (bad) {
    good_ = 0;
    if (++bad_ >= p_.bad_windows) inconsistent_ = true;
  } else {
    bad_ = 0;
    if (++good_ >= p_.bad_windows) inconsistent_ = false;
  }
  return inconsistent_;
}

}  // namespace ahrs::core
