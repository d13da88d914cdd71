#include "ahrs/core/metrics.hpp"

#include <cmath>
#include <limits>

namespace ahrs::core {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kRad2Deg = 180.0 / kPi;
constexpr double kDeg2Rad = kPi / 180.0;
constexpr double kInvSqrt2 = 0.70710678118654752440;

Quatd mul(const Quatd& a, const Quatd& b) noexcept {
  return {a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
          a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
          a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
          a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]};
}

bool normalise(Quatd& q) noexcept {
  const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (!(n > 0.0) || !std::isfinite(n)) return false;
  for (double& v : q) v /= n;
  return true;
}

double clamp(double v, double lo, double hi) noexcept { return v < lo ? lo : (v > hi ? hi : v); }

constexpr Quatd kQen{0.0, kInvSqrt2, kInvSqrt2, 0.0};  // NED -> ENU

}  // namespace

bool all_finite(const Quatf& q) noexcept {
  return std::isfinite(q[0]) && std::isfinite(q[1]) && std::isfinite(q[2]) && std::isfinite(q[3]);
}

Quatd to_quatd(const Quatf& q) noexcept { return {q[0], q[1], q[2], q[3]}; }

bool broad_error(const Quatf& est_enu, const Quatf& ref_enu, BroadError& e) noexcept {
  if (!all_finite(est_enu) || !all_finite(ref_enu)) return false;
  Quatd a = to_quatd(est_enu);
  Quatd b = to_quatd(ref_enu);
  if (!normalise(a) || !normalise(b)) return false;
  b = {b[0], -b[1], -b[2], -b[3]};
  Quatd d = mul(a, b);
  if (!normalise(d)) return false;
  e.total_rad = 2.0 * std::acos(clamp(std::fabs(d[0]), 0.0, 1.0));
  // 2 atan|z/w|, written with atan2 so that w = 0 gives pi (numpy gives the same via inf).
  e.heading_rad = 2.0 * std::atan2(std::fabs(d[3]), std::fabs(d[0]));
  e.inclination_rad = 2.0 * std::acos(clamp(std::sqrt(d[0] * d[0] + d[3] * d[3]), 0.0, 1.0));
  return true;
}

double wrap_deg(double a) noexcept {
  if (!std::isfinite(a)) return a;
  double r = std::fmod(a, 360.0);  // (-360, 360)
  if (r > 180.0) r -= 360.0;
  if (r <= -180.0) r += 360.0;
  return r;
}

Vec3d euler_zyx_deg(const Quatd& q) noexcept {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  const double roll = std::atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
  const double pitch = std::asin(clamp(2.0 * (w * y - x * z), -1.0, 1.0));
  const double yaw = std::atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
  return {roll * kRad2Deg, pitch * kRad2Deg, yaw * kRad2Deg};
}

Quatd quat_from_euler_zyx_deg(const Vec3d& rpy) noexcept {
  const double hr = 0.5 * rpy[0] * kDeg2Rad, hp = 0.5 * rpy[1] * kDeg2Rad, hy = 0.5 * rpy[2] * kDeg2Rad;
  const double cr = std::cos(hr), sr = std::sin(hr), cp = std::cos(hp), sp = std::sin(hp), cy = std::cos(hy),
               sy = std::sin(hy);
  Quatd q{cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr, cy * sp * cr + sy * cp * sr,
          sy * cp * cr - cy * sp * sr};
  if (q[0] < 0.0)
    for (double& v : q) v = -v;
  return q;
}

Quatd nav_to_enu(const Quatd& q_nav, NavFrame frame) noexcept {
  return frame == NavFrame::Enu ? q_nav : mul(kQen, q_nav);
}

Quatd enu_to_nav(const Quatd& q_enu, NavFrame frame) noexcept {
  if (frame == NavFrame::Enu) return q_enu;
  const Quatd c{kQen[0], -kQen[1], -kQen[2], -kQen[3]};
  return mul(c, q_enu);
}

double Rms::value() const noexcept {
  if (n_ == 0) return std::numeric_limits<double>::quiet_NaN();
  return std::sqrt(sum_sq_ / static_cast<double>(n_));
}

bool euler_error_deg(const Vec3f& euler_est_deg, const Quatf& ref_enu, NavFrame frame, Vec3d& err) noexcept {
  if (!all_finite(ref_enu)) return false;
  if (!std::isfinite(euler_est_deg[0]) || !std::isfinite(euler_est_deg[1]) || !std::isfinite(euler_est_deg[2]))
    return false;
  Quatd r = to_quatd(ref_enu);
  if (!normalise(r)) return false;
  const Vec3d ref = euler_zyx_deg(enu_to_nav(r, frame));
  for (std::size_t i = 0; i < 3; ++i) err[i] = wrap_deg(static_cast<double>(euler_est_deg[i]) - ref[i]);
  return true;
}

Quatf enu_quat_from_euler_deg(const Vec3f& e, NavFrame frame) noexcept {
  Quatd q = nav_to_enu(quat_from_euler_zyx_deg({e[0], e[1], e[2]}), frame);
  if (q[0] < 0.0)
    for (double& v : q) v = -v;
  return {static_cast<float>(q[0]), static_cast<float>(q[1]), static_cast<float>(q[2]), static_cast<float>(q[3])};
}

void AccuracyMetric::add(const Quatf& est_enu, const Vec3f& euler_est_deg, const Quatf& ref_enu, bool moving,
                         NavFrame frame) noexcept {
  if (!moving || !all_finite(ref_enu)) return;
  BroadError e;
  Vec3d de{};
  if (!broad_error(est_enu, ref_enu, e) || !euler_error_deg(euler_est_deg, ref_enu, frame, de)) {
    ++est_nan_;
    return;
  }
  total_.add(e.total_rad * kRad2Deg);
  heading_.add(e.heading_rad * kRad2Deg);
  incl_.add(e.inclination_rad * kRad2Deg);
  for (std::size_t i = 0; i < 3; ++i) euler_[i].add(de[i]);
}

void AccuracyMetric::merge(const AccuracyMetric& o) noexcept {
  total_.merge(o.total_);
  heading_.merge(o.heading_);
  incl_.merge(o.incl_);
  for (std::size_t i = 0; i < 3; ++i) euler_[i].merge(o.euler_[i]);
  est_nan_ += o.est_nan_;
}

BroadRmse AccuracyMetric::broad() const noexcept {
  return {total_.value(), heading_.value(), incl_.value(), total_.count()};
}

EulerRmse AccuracyMetric::euler() const noexcept {
  return {{euler_[0].value(), euler_[1].value(), euler_[2].value()}, euler_[0].count()};
}

}  // namespace ahrs::core
