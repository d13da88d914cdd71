// ahrs::core::GyroConsistency: is the gyro consistent with the accelerometer? A gyro offset far
// beyond any real bias (hundreds of deg/s: a wrong scale, a broken axis, --sim-gyro-bias=1000,0,0)
// that does not saturate the chip looks like fast rotation; the estimators would follow it.
//
// Over each window of window_s the gyro's rotation is integrated and applied to the measured
// direction of the specific force at the window's start; at its end that prediction is compared
// with the measured direction. Gravity does not move in the earth frame, so a gyro that measures
// the rotation leaves only what linear acceleration tilts the two directions by. Windows whose two
// ends are not within 10 % of the start-up |f| (fast translation, impacts) are not judged. After
// `bad_windows` judged windows in a row with more than max_angle_deg between the two, the gyro is
// inconsistent until as many agree again. Rotation about the vertical is not seen (it does not
// move the direction of gravity). With the defaults (0.1 s, 50 deg, 5 windows) an offset about a
// horizontal axis is found from about 700 deg/s (1000 deg/s: within 3 s on the synthetic motion,
// 70 % of its samples); none of the 13 BROAD files (fast translation, tapping, vibration
// included) has a window judged inconsistent. Smaller offsets are the gyro bias trackers' (and a
// calibration's) business.
//
// Fixed-size float, allocation-free, OS-free, exception-free.
#pragma once

#include <cstdint>

#include "ahrs/core/estimator.hpp"

namespace ahrs::core {

struct GyroConsistencyParams {
  float window_s = 0.1f;          // window [s]
  float max_angle_deg = 50.0f;    // predicted vs measured direction of f at the window's end [deg]
  std::uint32_t bad_windows = 5;  // windows in a row to change the verdict
};

class GyroConsistency {
 public:
  explicit GyroConsistency(const GyroConsistencyParams& p = {}) noexcept { configure(p); }
  void configure(const GyroConsistencyParams& p) noexcept;
  void reset() noexcept;
  // One sample (body or sensor frame, both vectors in the same one; dt since the previous sample).
  // Returns the verdict: true while the gyro is found inconsistent with the accelerometer.
  bool step(const Vec3f& gyr_rads, const Vec3f& acc_ms2, float dt_s) noexcept;
  [[nodiscard]] bool inconsistent() const noexcept { return inconsistent_; }
  [[nodiscard]] std::uint32_t windows_judged() const noexcept { return judged_; }

 private:
  void start(const Vec3f& u, float n) noexcept;

  GyroConsistencyParams p_{};
  float cos_max_ = 0.5f;
  float ref_norm_ = 0.0f;  // |f| of the first usable sample [m/s^2]
  bool started_ = false;
  Vec3f u0_{};                       // direction of f at the window's start (unit)
  float n0_ = 0.0f;                  // |f| there [m/s^2]
  Quatf q_{1.0f, 0.0f, 0.0f, 0.0f};  // the gyro's rotation since then
  float elapsed_s_ = 0.0f;
  std::uint32_t bad_ = 0, good_ = 0, judged_ = 0;
  bool inconsistent_ = false;
};

}  // namespace ahrs::core
