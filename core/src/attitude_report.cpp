// make_attitude_report: every frame an output needs, computed once. See the header.
#include "ahrs/core/attitude_report.hpp"

#include <cmath>

#include "ahrs/core/frames.hpp"

namespace ahrs::core {

ReportConfig report_config(const EstimatorParams& params, bool compensated) noexcept {
  ReportConfig c;
  c.frame = params.kind == EstimatorKind::Robust ? NavFrame::Enu : params.ekf.frame;
  c.carry_compensated = compensated && params.kind == EstimatorKind::EkfComp;
  return c;
}

AttitudeReport make_attitude_report(const Output& out, const ConditionedSample& s, std::uint32_t sample_flags,
                                    std::int64_t origin_ns, const ReportConfig& cfg) noexcept {
  constexpr float kRadToDeg = 57.29577951308232f;
  AttitudeReport r;
  r.t_ns = s.t_ns - origin_ns;
  r.initialising = (out.flags & kFlagInitialising) != 0;
  r.q_enu_raw = out.q;
  // The compensator corrects the Euler angles in the estimator's nav frame: the carried attitude
  // is the quaternion of those angles, expressed in ENU.
  r.q_enu = cfg.carry_compensated ? quat_positive(nav_to_enu(quat_from_euler_zyx_deg(out.euler_comp_deg), cfg.frame))
                                  : out.q;
  r.q_ned = quat_positive(ned_from_enu(r.q_enu));
  r.rpy_rad = euler_zyx_rad(r.q_ned);
  r.rpy_raw_rad = cfg.carry_compensated ? euler_zyx_rad(ned_from_enu(out.q)) : r.rpy_rad;
  r.heading_deg = heading_deg(r.rpy_rad[2]);
  r.euler_raw_deg = out.euler_deg;
  r.euler_comp_deg = out.euler_comp_deg;
  r.rate_rads = s.in.gyr_rads;
  r.acc_ms2 = s.in.acc_ms2;
  r.mag_uT = s.in.mag_uT;
  const Vec3f& m = s.in.mag_uT;
  r.mag_norm_uT = std::sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]);
  if (r.mag_norm_uT > 0.0f) {
    const Vec3f m_enu = rotate(r.q_enu, m);
    float sin_dip = -m_enu[2] / r.mag_norm_uT;  // |.| <= 1 up to rounding
    sin_dip = sin_dip > 1.0f ? 1.0f : (sin_dip < -1.0f ? -1.0f : sin_dip);
    r.mag_dip_deg = std::asin(sin_dip) * kRadToDeg;
  }
  r.temp_degC = s.temp_degC;
  r.est_flags = out.flags;
  r.sample_flags = sample_flags;
  r.gyro_bias_rads = out.gyro_bias_rads;
  r.mag_age_s = out.mag_age_s;
  return r;
}

}  // namespace ahrs::core
