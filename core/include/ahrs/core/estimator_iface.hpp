// ahrs::core::Estimator: what firmware/ and the tools step, whatever the estimator. A new estimator
// is one class implementing this plus one line in estimator_registry.hpp.
//
// Fixed-size, allocation-free, OS-free, exception-free; every call is noexcept.
#pragma once

#include "ahrs/core/estimator.hpp"

namespace ahrs::core {

class Estimator {
 public:
  virtual ~Estimator() = default;
  // Sets the parameters, derives the coefficients and resets the state.
  virtual void configure(const EstimatorParams& params) noexcept = 0;
  // Back to the state after configure().
  virtual void reset() noexcept = 0;
  // Attitude only: the next sample(s) initialise it again; what the estimator learned about the
  // sensor (its gyro bias) is kept. After a chip reset mid-run (the loop calls this).
  virtual void reinitialise() noexcept = 0;
  // One sample. Never produces NaN from bad input: see OutputFlag.
  virtual Output step(const Sample& s) noexcept = 0;
  virtual const EstimatorParams& params() const noexcept = 0;
  // The gyro bias subtracted from the next sample [rad/s].
  virtual Vec3f gyro_bias() const noexcept = 0;
  // Start from this gyro bias (a saved value) instead of what configure() set.
  virtual void seed_gyro_bias(const Vec3f& bias_rads) noexcept = 0;

 protected:
  Estimator() = default;
  Estimator(const Estimator&) = default;
  Estimator& operator=(const Estimator&) = default;
};

}  // namespace ahrs::core
