#include "ahrs/core/metrics.hpp"

#include <cmath>
#include <limits>

namespace ahrs::core {
namespace {

constexpr double kRad2Deg = frames_detail::kRad2DegT<double>;

double clamp(double v, double lo, double hi) noexcept { return frames_detail::clamp(v, lo, hi); }

}  // namespace

bool all_finite(const Quatf& q) noexcept {
  return std::isfinite(q[0]) && std::isfinite(q[1]) && std::isfinite(q[2]) && std::isfinite(q[3]);
}

Quatd to_quatd(const Quatf& q) noexcept { return {q[0], q[1], q[2], q[3]}; }

bool broad_error(const Quatf& est_enu, const Quatf& ref_enu, BroadError& e) noexcept {
  if (!all_finite(est_enu) || !all_finite(ref_enu)) return false;
  Quatd a = to_quatd(est_enu);
  Quatd b = to_quatd(ref_enu);
  if (!quat_normalise(a) || !quat_normalise(b)) return false;
  Quatd d = quat_mul(a, quat_conj(b));
  if (!quat_normalise(d)) return false;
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

Vec3d euler_zyx_deg(const Quatd& q) noexcept { return euler_zyx_deg<double>(q); }

Quatd quat_from_euler_zyx_deg(const Vec3d& rpy_deg) noexcept { return quat_from_euler_zyx_deg<double>(rpy_deg); }

Quatd nav_to_enu(const Quatd& q_nav, NavFrame frame) noexcept { return nav_to_enu<double>(q_nav, frame); }

Quatd enu_to_nav(const Quatd& q_enu, NavFrame frame) noexcept { return enu_to_nav<double>(q_enu, frame); }

double Rms::value() const noexcept {
  if (n_ == 0) return std::numeric_limits<double>::quiet_NaN();
  return std::sqrt(sum_sq_ / static_cast<double>(n_));
}

bool euler_error_deg(const Vec3f& euler_est_deg, const Quatf& ref_enu, NavFrame frame, Vec3d& err) noexcept {
  if (!all_finite(ref_enu)) return false;
  if (!std::isfinite(euler_est_deg[0]) || !std::isfinite(euler_est_deg[1]) || !std::isfinite(euler_est_deg[2]))
    return false;
  Quatd r = to_quatd(ref_enu);
  if (!quat_normalise(r)) return false;
  const Vec3d ref = euler_zyx_deg(enu_to_nav(r, frame));
  for (std::size_t i = 0; i < 3; ++i) err[i] = wrap_deg(static_cast<double>(euler_est_deg[i]) - ref[i]);
  return true;
}

Quatf enu_quat_from_euler_deg(const Vec3f& e, NavFrame frame) noexcept {
  const Quatd q = quat_positive(nav_to_enu(quat_from_euler_zyx_deg(Vec3d{e[0], e[1], e[2]}), frame));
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
