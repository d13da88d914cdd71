// FrozenGuard: what the estimator sees of a frozen sensor. See the header.
#include "ahrs/core/frozen_sensor.hpp"

#include <cmath>

namespace ahrs::core {

std::uint32_t frozen_samples_for_rate(double rate_hz) noexcept {
  if (!(rate_hz > 0.0) || !std::isfinite(rate_hz)) return kFrozenSamplesMax;
  const double n = std::floor(0.25 * rate_hz);
  if (n >= static_cast<double>(kFrozenSamplesMax)) return kFrozenSamplesMax;
  if (n <= static_cast<double>(kFrozenSamplesMin)) return kFrozenSamplesMin;
  return static_cast<std::uint32_t>(n);
}

void FrozenGuard::reset() noexcept {
  last_ = Output{};
  last_.flags = kFlagInitialising | kFlagNoHeading;
  frozen_ = started_ = resumed_ = false;
  confirm_ = 0;
  episodes_ = held_ = 0;
}

Output FrozenGuard::step(Estimator& est, const ConditionedSample& c) noexcept {
  started_ = resumed_ = false;
  if (n_ > 0 && c.frozen) {
    if (!frozen_) {
      frozen_ = true;
      started_ = true;
      ++episodes_;
    }
    ++held_;
    Output o = last_;
    // The held attitude; what was not known before stays unknown (initialising, no heading); no
    // magnetometer sample was used (mag_stale).
    o.flags = kFlagSensorFrozen | kFlagMagStale | (last_.flags & (kFlagInitialising | kFlagNoHeading));
    o.gyro_bias_rads = est.gyro_bias();
    return o;
  }
  if (frozen_) {
    frozen_ = false;
    resumed_ = true;
    est.reinitialise();
    confirm_ = n_ - 1;
  }
  Output o = est.step(c.in);
  last_ = o;
  if (confirm_ > 0) {
    --confirm_;
    o.flags |= kFlagSensorFrozen;
  }
  return o;
}

}  // namespace ahrs::core
