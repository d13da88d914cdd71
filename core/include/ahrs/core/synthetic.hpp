// Deterministic synthetic IMU samples for benchmarks and property tests (not for accuracy claims):
// a smooth multi-axis rotation at a fixed rate, the matching specific force (gravity only, pointing
// up) and magnetic field, plus small pseudo-random noise and a constant gyro bias.
//
// Header-only, allocation-free, OS-free. Same sequence on every platform for a given seed
// (integer generator; float math compiled with -ffp-contract=off).
#pragma once

#include <cmath>
#include <cstdint>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/rotation_eigen.hpp"

namespace ahrs::core {

struct SyntheticParams {
  float rate_hz = 400.0f;          // sample rate [Hz]
  float rate_scale = 1.0f;         // scales the angular-rate profile (peak ~1 rad/s at 1) [-]
  float gyro_noise_rads = 0.002f;  // white noise std-like amplitude [rad/s]
  float acc_noise_ms2 = 0.02f;     // [m/s^2]
  float mag_noise_uT = 0.2f;       // [uT]
  float gyro_bias_rads = 0.002f;   // constant bias on every axis [rad/s]
  std::uint32_t seed = 1u;
};

class SyntheticImu {
 public:
  explicit SyntheticImu(const SyntheticParams& p = {}) noexcept : p_(p), rng_(p.seed ? p.seed : 1u) {}

  // The next sample; truth() is the sensor->ENU orientation at that sample.
  Sample next() noexcept {
    const float dt = 1.0f / p_.rate_hz;
    const float t = static_cast<float>(k_) * dt;
    const float s = p_.rate_scale;
    const V3 w(s * 0.9f * std::sin(1.3f * t), s * 0.7f * std::cos(0.7f * t + 0.4f), s * 1.1f * std::sin(0.5f * t + 1.0f));
    if (k_ > 0) {
      truth_ = quat_mul(truth_, quat_from_rotation_vector(w * dt));
      truth_.normalize();
    }
    Sample out;
    out.dt_s = k_ == 0 ? 0.0f : dt;
    const M3 cnb = dcm_from_quat(truth_).transpose();
    const V3 f = cnb * V3(0.0f, 0.0f, 9.81f);
    const V3 m = cnb * V3(0.0f, 20.0f, -40.0f);  // ENU: north and down components
    for (int i = 0; i < 3; ++i) {
      out.gyr_rads[static_cast<std::size_t>(i)] = w[i] + p_.gyro_bias_rads + p_.gyro_noise_rads * noise();
      out.acc_ms2[static_cast<std::size_t>(i)] = f[i] + p_.acc_noise_ms2 * noise();
      out.mag_uT[static_cast<std::size_t>(i)] = m[i] + p_.mag_noise_uT * noise();
    }
    ++k_;
    return out;
  }
  const Quat4& truth() const noexcept { return truth_; }

  static Quat4 quat_from_rotation_vector(const V3& r) noexcept {
    const float a = r.norm();
    float c = 1.0f, sinc = 1.0f;
    cos_sinc(0.5f * a, c, sinc);
    const V3 v = (0.5f * sinc) * r;
    return Quat4(c, v[0], v[1], v[2]);
  }

 private:
  // Uniform in [-1.73, 1.73] (unit variance), xorshift32.
  float noise() noexcept {
    rng_ ^= rng_ << 13;
    rng_ ^= rng_ >> 17;
    rng_ ^= rng_ << 5;
    return (static_cast<float>(rng_ >> 8) * (1.0f / 16777216.0f) - 0.5f) * 3.4641016f;
  }

  SyntheticParams p_;
  std::uint32_t rng_;
  std::uint32_t k_ = 0;
  Quat4 truth_ = Quat4(1.0f, 0.0f, 0.0f, 0.0f);
};

}  // namespace ahrs::core
