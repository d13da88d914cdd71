// Calibration fits: rest-period gyro bias, ellipsoid (magnetometer) and pose (accelerometer) fits.
// Off the hot path, in double. See calibration_fit.hpp.
#include "ahrs/core/calibration_fit.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace ahrs::core {

namespace {

using V3 = Eigen::Vector3d;
using M3 = Eigen::Matrix3d;
constexpr double kPi = 3.14159265358979323846;

V3 ev(const Vec3d& v) { return {v[0], v[1], v[2]}; }
Vec3f to_f(const V3& v) { return {static_cast<float>(v[0]), static_cast<float>(v[1]), static_cast<float>(v[2])}; }
Mat3f to_f(const M3& m) {
  Mat3f r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)] = static_cast<float>(m(i, j));
  return r;
}

std::string fmt(const char* f, double a, double b = 0.0) {
  char buf[200];
  std::snprintf(buf, sizeof buf, f, a, b);
  return buf;
}

// Offset and shape of the ellipsoid through `points`: m (p - offset) lies on the unit sphere.
// Empty string on success, else why not.
std::string ellipsoid(const std::vector<Vec3d>& points, bool diagonal, V3& offset, M3& m) {
  V3 c0 = V3::Zero();
  for (const Vec3d& p : points) c0 += ev(p);
  c0 /= static_cast<double>(points.size());
  double s2 = 0.0;
  for (const Vec3d& p : points) s2 += (ev(p) - c0).squaredNorm();
  const double s = std::sqrt(s2 / static_cast<double>(points.size()));
  if (!(s > 0.0) || !std::isfinite(s)) return "all points are the same (or not finite)";
  QuadricNormals nq;
  for (const Vec3d& p : points) {
    const V3 u = (ev(p) - c0) / s;
    nq.add({u.x(), u.y(), u.z()});
  }
  Vec3d uo{};
  Mat3d mu{};
  const char* why = solve_quadric(nq, diagonal ? QuadricModel::Diagonal : QuadricModel::Ellipsoid, uo, mu);
  if (why != nullptr) return why;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = mu[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)] / s;
  offset = c0 + s * ev(uo);
  return {};
}

void score(const std::vector<Vec3d>& points, const V3& offset, const M3& m, EllipsoidFit& f) {
  double e2 = 0.0;
  std::vector<Vec3d> corrected;
  corrected.reserve(points.size());
  for (const Vec3d& p : points) {
    const V3 c = m * (ev(p) - offset);
    e2 += (c.norm() - f.radius) * (c.norm() - f.radius);
    corrected.push_back({c.x(), c.y(), c.z()});
  }
  f.residual_rms = std::sqrt(e2 / static_cast<double>(points.size()));
  f.coverage = direction_coverage(corrected, {0.0, 0.0, 0.0});
  f.offset = to_f(offset);
  f.matrix = to_f(m);
  f.n = points.size();
}

}  // namespace

// ---- quadric normal equations ------------------------------------------------------------------

void QuadricNormals::add(const Vec3d& p) noexcept {
  const double x = p[0], y = p[1], z = p[2];
  const std::array<double, kTerms> r = {x * x,     y * y, z * z, 2 * x * y, 2 * x * z,
                                        2 * y * z, 2 * x, 2 * y, 2 * z};
  for (std::size_t i = 0; i < kTerms; ++i) {
    for (std::size_t j = i; j < kTerms; ++j) ata_[i * kTerms + j] += r[i] * r[j];
    atb_[i] += r[i];
  }
  ++n_;
}

namespace {

using M9 = Eigen::Matrix<double, 9, 9>;
using V9 = Eigen::Matrix<double, 9, 1>;

// The model's design as rows of weights on the Ellipsoid design terms (unused rows zero).
M9 projection(QuadricModel model) {
  M9 t = M9::Zero();
  switch (model) {
    case QuadricModel::Ellipsoid:
      t.setIdentity();
      break;
    case QuadricModel::Diagonal:
      for (int i : {0, 1, 2, 6, 7, 8}) t(i, i) = 1.0;
      break;
    case QuadricModel::Sphere:  // a, gx, gy, gz
      t(0, 0) = t(0, 1) = t(0, 2) = 1.0;
      t(6, 6) = t(7, 7) = t(8, 8) = 1.0;
      break;
    case QuadricModel::Circle:  // a, gx, gy
      t(0, 0) = t(0, 1) = 1.0;
      t(6, 6) = t(7, 7) = 1.0;
      break;
  }
  return t;
}

}  // namespace

const char* solve_quadric(const QuadricNormals& nq, QuadricModel model, Vec3d& uo_out,
                          Mat3d& m_out) noexcept {
  constexpr int kN = 9;
  M9 ata;
  V9 atb;
  for (int i = 0; i < kN; ++i) {
    atb[i] = nq.atb()[static_cast<std::size_t>(i)];
    for (int j = i; j < kN; ++j) ata(i, j) = ata(j, i) = nq.ata()[static_cast<std::size_t>(i * kN + j)];
  }
  if (!ata.allFinite() || !atb.allFinite()) return "the points are not finite";
  const M9 t = projection(model);
  M9 red = t * ata * t.transpose();
  const V9 rb = t * atb;
  for (int i = 0; i < kN; ++i)
    if (t.row(i).isZero()) red(i, i) = 1.0;  // a term the model does not have: fixed at 0
  const Eigen::FullPivLU<M9> lu(red);
  if (lu.rank() < kN) return "the points do not determine an ellipsoid (they lie on a plane or a curve)";
  const V9 x = lu.solve(rb);
  if (!x.allFinite()) return "the fit is not finite";
  // The model's unknowns back on the Ellipsoid terms (Q, g).
  const V9 e = t.transpose() * x;
  M3 q;
  q << e[0], e[3], e[4], e[3], e[1], e[5], e[4], e[5], e[2];
  V3 g(e[6], e[7], e[8]);
  if (model == QuadricModel::Sphere) q = x[0] * M3::Identity();
  if (model == QuadricModel::Circle) {
    q = x[0] * M3::Identity();
    q(2, 2) = 0.0;
  }
  if (model == QuadricModel::Circle) {
    if (!(std::fabs(q(0, 0)) > 0.0)) return "the fitted quadric is degenerate";
    const V3 uo(-g.x() / q(0, 0), -g.y() / q(0, 0), 0.0);
    const double k = 1.0 + q(0, 0) * (uo.x() * uo.x() + uo.y() * uo.y());
    if (!(k > 0.0) || !(q(0, 0) / k > 0.0)) return "the fitted quadric is not a circle";
    const double sc = std::sqrt(q(0, 0) / k);
    if (!std::isfinite(sc) || !uo.allFinite()) return "the fit is not finite";
    uo_out = {uo.x(), uo.y(), 0.0};
    m_out = {{{sc, 0.0, 0.0}, {0.0, sc, 0.0}, {0.0, 0.0, sc}}};
    return nullptr;
  }
  const Eigen::FullPivLU<M3> qlu(q);
  if (qlu.rank() < 3) return "the fitted quadric is degenerate";
  const V3 uo = -qlu.solve(g);
  const double k = 1.0 + uo.dot(q * uo);
  if (!(k > 0.0)) return "the fitted quadric is not an ellipsoid";
  const Eigen::SelfAdjointEigenSolver<M3> es(q / k);
  if (es.info() != Eigen::Success || !(es.eigenvalues().minCoeff() > 0.0))
    return "the fitted quadric is not an ellipsoid (an axis is not positive)";
  const M3 m = es.eigenvectors() * es.eigenvalues().cwiseSqrt().asDiagonal() * es.eigenvectors().transpose();
  if (!m.allFinite() || !uo.allFinite()) return "the fit is not finite";
  uo_out = {uo.x(), uo.y(), uo.z()};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m_out[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)] = m(i, j);
  return nullptr;
}

// ---- rest --------------------------------------------------------------------------------------

void RestAccumulator::add(const Vec3f& gyr, const Vec3f& acc) noexcept {
  ++n_;
  const double x[6] = {gyr[0], gyr[1], gyr[2], acc[0], acc[1], acc[2]};
  for (std::size_t i = 0; i < 6; ++i) {
    const double d = x[i] - mean_[i];
    mean_[i] += d / static_cast<double>(n_);
    m2_[i] += d * (x[i] - mean_[i]);
  }
}

GyroBiasFit RestAccumulator::fit(const RestFitOptions& opt) const {
  GyroBiasFit f;
  f.n = n_;
  if (n_ < opt.min_samples || n_ < 2) {
    f.reason = fmt("only %.0f samples at rest (at least %.0f needed): keep the device still longer",
                   static_cast<double>(n_), static_cast<double>(opt.min_samples));
    return f;
  }
  for (std::size_t i = 0; i < 3; ++i) {
    f.gyr_std_rads = std::max(f.gyr_std_rads, std::sqrt(m2_[i] / static_cast<double>(n_ - 1)));
    f.acc_std_ms2 = std::max(f.acc_std_ms2, std::sqrt(m2_[i + 3] / static_cast<double>(n_ - 1)));
  }
  f.acc_norm_ms2 = std::sqrt(mean_[3] * mean_[3] + mean_[4] * mean_[4] + mean_[5] * mean_[5]);
  f.bias_rads = {static_cast<float>(mean_[0]), static_cast<float>(mean_[1]), static_cast<float>(mean_[2])};
  if (!std::isfinite(f.gyr_std_rads) || !std::isfinite(f.acc_std_ms2)) {
    f.reason = "the samples are not finite";
  } else if (f.gyr_std_rads > opt.max_gyr_std_rads) {
    f.reason = fmt("the device was not at rest: gyro standard deviation %.4f rad/s (at most %.4f)", f.gyr_std_rads,
                   opt.max_gyr_std_rads);
  } else if (f.acc_std_ms2 > opt.max_acc_std_ms2) {
    f.reason = fmt("the device was not at rest: accelerometer standard deviation %.3f m/s^2 (at most %.3f)",
                   f.acc_std_ms2, opt.max_acc_std_ms2);
  } else {
    f.ok = true;
  }
  return f;
}

// ---- coverage -------------------------------------------------------------------------------------

std::size_t direction_bin(const Vec3d& dv) noexcept {
  constexpr std::size_t kLon = 12, kLat = kCoverageBins / kLon;
  const V3 d = ev(dv);
  const double n = d.norm();
  if (!(n > 0.0) || !std::isfinite(n)) return kCoverageBins;
  // equal-area bands: z / |d| in [-1, 1] in kLat bands of equal height (Archimedes)
  auto lat = static_cast<std::size_t>((d.z() / n + 1.0) * 0.5 * static_cast<double>(kLat));
  lat = std::min(lat, kLat - 1);
  const double a = std::atan2(d.y(), d.x()) + kPi;  // [0, 2 pi]
  auto lon = static_cast<std::size_t>(a / (2.0 * kPi) * static_cast<double>(kLon));
  lon = std::min(lon, kLon - 1);
  return lat * kLon + lon;
}

double direction_coverage(const std::vector<Vec3d>& points, const Vec3d& offset) {
  std::array<bool, kCoverageBins> seen{};
  for (const Vec3d& p : points) {
    const std::size_t b = direction_bin({p[0] - offset[0], p[1] - offset[1], p[2] - offset[2]});
    if (b < kCoverageBins) seen[b] = true;
  }
  return static_cast<double>(std::count(seen.begin(), seen.end(), true)) / static_cast<double>(kCoverageBins);
}

// ---- magnetometer -------------------------------------------------------------------------------

EllipsoidFit fit_magnetometer(const std::vector<Vec3d>& points, const MagFitOptions& opt) {
  EllipsoidFit f;
  f.n = points.size();
  if (points.size() < opt.min_points) {
    f.reason = fmt("only %.0f magnetometer samples (at least %.0f needed)", static_cast<double>(points.size()),
                   static_cast<double>(opt.min_points));
    return f;
  }
  V3 offset;
  M3 m;
  const std::string why = ellipsoid(points, false, offset, m);
  if (!why.empty()) {
    f.reason = why + ": turn the board through all orientations";
    return f;
  }
  const double scale = std::cbrt(m.determinant());  // m / scale has determinant 1
  f.radius = 1.0 / scale;
  score(points, offset, m / scale, f);
  if (f.coverage < opt.min_coverage) {
    f.reason = fmt("the rotation covered %.0f %% of the sphere of directions (at least %.0f %% needed): turn the "
                   "board through all orientations, upside down included",
                   100.0 * f.coverage, 100.0 * opt.min_coverage);
  } else if (f.residual_rms > opt.max_residual_ratio * f.radius) {
    f.reason = fmt("the points are not an ellipsoid: residual %.2f uT of a %.1f uT field (a changing field? "
                   "move away from steel and magnets)",
                   f.residual_rms, f.radius);
  } else {
    f.ok = true;
  }
  return f;
}

// ---- accelerometer --------------------------------------------------------------------------------

EllipsoidFit fit_accelerometer(const std::vector<Vec3d>& poses, const AccelFitOptions& opt) {
  EllipsoidFit f;
  f.n = poses.size();
  const double cos_min = std::cos(opt.min_pose_angle_deg * kPi / 180.0);
  std::size_t distinct = 0;
  for (std::size_t i = 0; i < poses.size(); ++i) {
    bool unique = true;
    for (std::size_t j = 0; j < i && unique; ++j)
      unique = ev(poses[i]).normalized().dot(ev(poses[j]).normalized()) < cos_min;
    distinct += unique ? 1 : 0;
  }
  if (distinct < opt.min_poses) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "%zu distinct poses (at least %zu needed, each %.0f deg from the others)", distinct,
                  opt.min_poses, opt.min_pose_angle_deg);
    f.reason = buf;
    return f;
  }
  const char* names = "xyz";
  for (int a = 0; a < 3; ++a) {
    bool up = false, down = false;
    for (const Vec3d& p : poses) {
      up = up || p[static_cast<std::size_t>(a)] > 0.5 * opt.gravity_ms2;
      down = down || p[static_cast<std::size_t>(a)] < -0.5 * opt.gravity_ms2;
    }
    if (!up || !down) {
      f.reason = std::string("the poses are not distinct enough: the ") + names[a] + " axis never pointed " +
                 (up ? "down" : "up") + " (hold each axis up and down once)";
      return f;
    }
  }
  V3 offset;
  M3 m;
  const std::string why = ellipsoid(poses, distinct < opt.full_matrix_poses, offset, m);
  if (!why.empty()) {
    f.reason = why;
    return f;
  }
  f.radius = opt.gravity_ms2;
  score(poses, offset, m * opt.gravity_ms2, f);
  if (f.residual_rms > opt.max_residual_ms2) {
    f.reason = fmt("the poses do not fit one offset and scale: residual %.3f m/s^2 (at most %.3f; was the device "
                   "still in each pose?)",
                   f.residual_rms, opt.max_residual_ms2);
  } else {
    f.ok = true;
  }
  return f;
}

// ---- static poses in a stream ------------------------------------------------------------------------

bool PoseCollector::add(const Vec3f& gyr, const Vec3f& acc) {
  const V3 a{acc[0], acc[1], acc[2]};
  const double w = V3{gyr[0], gyr[1], gyr[2]}.norm();
  if (run_ == 0) {
    first_ = {a.x(), a.y(), a.z()};
    sum_ = {0.0, 0.0, 0.0};
  }
  const bool still = w < opt_.max_gyr_rads && (a - ev(first_)).norm() < opt_.max_acc_dev_ms2;
  if (!still) {
    const bool made = close_run();
    committed_ = false;
    run_ = 0;
    if (w < opt_.max_gyr_rads) {  // the specific force moved on: a new run starts here
      first_ = {a.x(), a.y(), a.z()};
      sum_ = {a.x(), a.y(), a.z()};
      run_ = 1;
    }
    return made;
  }
  ++run_;
  sum_ = {sum_[0] + a.x(), sum_[1] + a.y(), sum_[2] + a.z()};
  return run_ == opt_.min_samples && close_run();
}

bool PoseCollector::finish() {
  const bool made = close_run();
  run_ = 0;
  committed_ = false;
  return made;
}

bool PoseCollector::close_run() {
  if (run_ < opt_.min_samples || committed_) return false;
  const V3 mean = ev(sum_) / static_cast<double>(run_);
  const double cos_min = std::cos(opt_.min_pose_angle_deg * kPi / 180.0);
  for (const Vec3d& p : poses_)
    if (ev(p).normalized().dot(mean.normalized()) >= cos_min) {
      committed_ = true;
      return false;
    }
  poses_.push_back({mean.x(), mean.y(), mean.z()});
  committed_ = true;
  return true;
}

}  // namespace ahrs::core
