// Start-up settings and the live hooks of the MAVLink component (mavlink_component.hpp), carried
// by EncoderSettings.
#pragma once

#include "ahrs/core/estimator.hpp"

namespace ahrs::firmware::run {

// What a component may change in the running program (live parameters, the gyro bias). Implemented
// by the loop's owner; every call is between slots' samples, must not block or allocate, and returns
// false when the change is not possible now (the parameter then keeps its value).
class MavlinkHost {
 public:
  virtual bool set_declination(bool known, float deg) noexcept = 0;
  virtual bool seed_gyro_bias(const core::Vec3f& bias_rads) noexcept = 0;

 protected:
  ~MavlinkHost() = default;
};

// Start-up values of the parameters (from the run config) and their limits.
struct MavlinkParamInit {
  bool declination_known = false;
  float declination_deg = 0.0f;
  float output_rate_hz = 50.0f;
  float sample_rate_hz = 200.0f;
  float heartbeat_hz = 1.0f;
  bool highres_imu = true;
  bool calibration = false;  // a calibration file is applied
  bool bias_learning = true;
  float estimator_kind = 0.0f;  // core::EstimatorKind as a number
  float ekf_sigma_g_rads = 0.0f;
  float ekf_c_mag = 0.0f;
  float robust_tau_acc_s = 0.0f;
  float robust_tau_mag_s = 0.0f;
  float robust_output_lead_s = 0.0f;
};

}  // namespace ahrs::firmware::run
