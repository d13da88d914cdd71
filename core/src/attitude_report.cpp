// make_attitude_report: every frame an output needs, computed once. See the header.
#include "ahrs/core/attitude_report.hpp"

#include <cmath>

#include "ahrs/core/rotation.hpp"

namespace ahrs::core {

namespace {
constexpr float kPi = 3.14159265358979f;

// y + d for y in (-pi, pi], |d| <= pi: back into (-pi, pi].
float wrap_pi(float y) noexcept {
  if (y > kPi) return y - 2.0f * kPi;
  if (y <= -kPi) return y + 2.0f * kPi;
  return y;
}

// h in [-180, 540): into [0, 360).
float wrap_360(float h) noexcept {
  if (h < 0.0f) h += 360.0f;
  if (h >= 360.0f) h -= 360.0f;  // also -tiny + 360 rounded to 360
  return h;
}
}  // namespace

ReportConfig report_config(const EstimatorParams& params, bool compensated, const Declination& declination) noexcept {
  ReportConfig c;
  c.frame = params.kind == EstimatorKind::Robust ? NavFrame::Enu : params.ekf.frame;
  c.carry_compensated = compensated && params.kind == EstimatorKind::EkfComp;
  if (declination.known && std::isfinite(declination.deg) && std::fabs(declination.deg) <= 180.0) {
    // Magnetic north lies `declination` east of true north: a body's true yaw (NED, clockwise
    // from north) is its magnetic yaw + declination, i.e. the true NED frame is the magnetic one
    // turned about down by -declination, and q_true = Rz_down(+declination) (x) q_magnetic. In ENU
    // (z up) the same turn is about up by -declination.
    const double half = 0.5 * declination.deg * 3.14159265358979323846 / 180.0;
    const auto c2 = static_cast<float>(std::cos(half));
    const auto s2 = static_cast<float>(std::sin(half));
    c.has_declination = true;
    c.declination_deg = static_cast<float>(declination.deg);
    c.declination_rad = static_cast<float>(2.0 * half);
    c.true_from_magnetic_ned = {c2, 0.0f, 0.0f, s2};
    c.true_from_magnetic_enu = {c2, 0.0f, 0.0f, -s2};
  }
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
  r.heading_mag_deg = heading_deg(r.rpy_rad[2]);
  r.heading_deg = r.heading_mag_deg;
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
  if (cfg.has_declination) {
    // To true north: the earth frames turn about the vertical, roll and pitch do not change
    // (Rz(d) Rz(yaw) Ry Rx), the yaws and the heading move by the declination. The dip above is
    // the same in either frame.
    r.north = North::True;
    r.declination_deg = cfg.declination_deg;
    r.q_enu_raw = quat_positive(quat_mul(cfg.true_from_magnetic_enu, r.q_enu_raw));
    r.q_enu = quat_positive(quat_mul(cfg.true_from_magnetic_enu, r.q_enu));
    r.q_ned = quat_positive(quat_mul(cfg.true_from_magnetic_ned, r.q_ned));
    r.rpy_rad[2] = wrap_pi(r.rpy_rad[2] + cfg.declination_rad);
    r.rpy_raw_rad[2] = wrap_pi(r.rpy_raw_rad[2] + cfg.declination_rad);
    r.heading_deg = wrap_360(r.heading_mag_deg + cfg.declination_deg);
  }
  return r;
}

}  // namespace ahrs::core
