// MagLearner: the magnetometer calibration learned in place. See the header.
#include "ahrs/core/mag_learner.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>

namespace ahrs::core {

namespace {

using V3 = Eigen::Vector3d;
using M3 = Eigen::Matrix3d;
constexpr double kRadToDeg = 57.29577951308232;

V3 ev(const Vec3f& v) {
  return {static_cast<double>(v[0]), static_cast<double>(v[1]), static_cast<double>(v[2])};
}
V3 ev(const Vec3d& v) { return {v[0], v[1], v[2]}; }
M3 em(const Mat3f& m) {
  M3 r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r(i, j) = static_cast<double>(m[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)]);
  return r;
}
M3 em(const Mat3d& m) {
  M3 r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = m[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)];
  return r;
}
Mat3d dm(const M3& m) {
  Mat3d r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)] = m(i, j);
  return r;
}
Mat3f fm(const Mat3d& m) {
  Mat3f r{};
  for (std::size_t i = 0; i < 3; ++i)
    for (std::size_t j = 0; j < 3; ++j) r[i][j] = static_cast<float>(m[i][j]);
  return r;
}

bool finite3(const Vec3f& v) noexcept {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

// Unused store slots and estimator flags that make a field sample unusable for learning.
constexpr std::uint32_t kUnusable = kFlagMagRejected | kFlagMagStale | kFlagSensorFrozen | kFlagStateReset;

}  // namespace

const char* mag_model_name(MagModel m) noexcept {
  switch (m) {
    case MagModel::Circle:
      return "circle";
    case MagModel::Sphere:
      return "sphere";
    case MagModel::Ellipsoid:
      return "ellipsoid";
    case MagModel::None:
      break;
  }
  return "none";
}

const char* mag_learn_state_name(MagLearnState s) noexcept {
  switch (s) {
    case MagLearnState::Consistent:
      return "consistent";
    case MagLearnState::Candidate:
      return "candidate";
    case MagLearnState::Accepted:
      return "accepted";
    case MagLearnState::Collecting:
      break;
  }
  return "collecting";
}

const char* validate_mag_learner_params(const MagLearnerParams& p) noexcept {
  auto pos = [](float v) { return std::isfinite(v) && v > 0.0f; };
  if (!pos(p.store_period_s) || !pos(p.bin_period_s) || !pos(p.fit_period_s) || !pos(p.max_age_s))
    return "learn_mag: store_period_s, bin_period_s, fit_period_s and max_age_s must be > 0";
  if (!(p.bootstrap_reject >= 0.0f && p.bootstrap_reject <= 1.0f))
    return "learn_mag: bootstrap_reject must be in [0, 1]";
  if (p.min_points < 10 || p.min_points > MagLearner::kStore)
    return "learn_mag: min_points must be in [10, 3072]";
  if (!(p.min_tilt_deg >= 0.0f && p.min_tilt_deg < 90.0f))
    return "learn_mag: min_tilt_deg must be in [0, 90)";
  if (!(p.ellipsoid_coverage > 0.0f && p.ellipsoid_coverage <= 1.0f))
    return "learn_mag: ellipsoid_coverage must be in (0, 1]";
  if (!pos(p.min_field_uT) || !(p.max_field_uT > p.min_field_uT))
    return "learn_mag: need 0 < min_field_uT < max_field_uT";
  if (!pos(p.field_tolerance) || !pos(p.max_residual_ratio) || !pos(p.max_dip_std_deg) ||
      !pos(p.max_offset_uT))
    return "learn_mag: field_tolerance, max_residual_ratio, max_dip_std_deg and max_offset_uT must be > 0";
  if (!(p.max_condition >= 1.0f)) return "learn_mag: max_condition must be >= 1";
  if (!(p.margin > 0.0f && p.margin <= 1.0f)) return "learn_mag: margin must be in (0, 1]";
  if (!(p.min_gain_uT >= 0.0f) || !pos(p.stable_tol_uT) || !(p.stable_s >= 0.0f) || !(p.min_turn_deg >= 0.0f))
    return "learn_mag: min_gain_uT, stable_s and min_turn_deg must be >= 0, stable_tol_uT > 0";
  return "";
}

const char* MagLearner::configure(const MagLearnerParams& p, const Calibration& applied,
                                  float applied_field_uT) noexcept {
  const char* e = validate_mag_learner_params(p);
  if (*e != '\0') return e;
  const M3 m = em(applied.mag_matrix);
  if (!finite3(applied.mag_offset_uT) || !m.allFinite() || !(std::fabs(m.determinant()) > 1e-6))
    return "learn_mag: the applied magnetometer calibration is not finite or singular";
  store_.fill(Point{});
  next_slot_.fill(0);
  bin_t_.fill(-1e30);
  up_mean_ = {0.0f, 0.0f, 1.0f};
  last_store_t_ = -1e30;
  next_fit_t_ = fit_t_ = accepted_t_ = candidate_since_ = 0.0;
  last_disturbed_ = 0.0f;
  learned_ = have_candidate_ = update_ = false;
  phase_ = Phase::Idle;
  cursor_ = 0;
  st_ = MagLearnerStatus{};
  p_ = p;
  applied_off_ = applied.mag_offset_uT;
  applied_m_ = applied.mag_matrix;
  applied_inv_ = dm(m.inverse());
  applied_field_ = std::isfinite(applied_field_uT) && applied_field_uT > 0.0f ? applied_field_uT : 0.0f;
  return "";
}

void MagLearner::step(double t_s, float dt_s, const Vec3f& mag, bool fresh, const Vec3f& acc,
                      const Vec3f& gyr, std::uint32_t flags) noexcept {
  const float dt = std::isfinite(dt_s) && dt_s > 0.0f ? std::min(dt_s, 1.0f) : 0.0f;
  const bool valid = attitude_valid(flags) && (flags & kUnusable) == 0;
  if (fresh && valid) last_disturbed_ = (flags & kFlagMagDisturbed) != 0 ? 1.0f : 0.0f;
  st_.reject_fraction += (last_disturbed_ - st_.reject_fraction) * (dt / 60.0f);
  const float an = std::sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]);
  if (!(an > 1.0f) || !std::isfinite(an)) return;
  const Vec3f up{acc[0] / an, acc[1] / an, acc[2] / an};
  if (have_candidate_ && finite3(gyr))
    st_.candidate_turn_deg +=
        std::fabs(gyr[0] * up[0] + gyr[1] * up[1] + gyr[2] * up[2]) * dt * static_cast<float>(kRadToDeg);
  const bool accepted_field = (flags & kFlagMagDisturbed) == 0 || st_.reject_fraction > p_.bootstrap_reject;
  if (fresh && valid && accepted_field && finite3(mag) &&
      t_s - last_store_t_ >= static_cast<double>(p_.store_period_s)) {
    intake(t_s, mag, up);
  }
  if (learned_) st_.age_s = static_cast<float>(t_s - accepted_t_);
  if (have_candidate_) st_.candidate_s = static_cast<float>(t_s - candidate_since_);
  advance(t_s);
}

void MagLearner::intake(double t_s, const Vec3f& mag, const Vec3f& up) noexcept {
  const Vec3d d{static_cast<double>(mag[0] - applied_off_[0]), static_cast<double>(mag[1] - applied_off_[1]),
                static_cast<double>(mag[2] - applied_off_[2])};
  const std::size_t bin = direction_bin(d);
  if (bin >= kBins || t_s - bin_t_[bin] < static_cast<double>(p_.bin_period_s)) return;
  bin_t_[bin] = t_s;
  last_store_t_ = t_s;
  const std::size_t slot = next_slot_[bin] % kSlots;
  next_slot_[bin] = static_cast<std::uint8_t>((slot + 1) % kSlots);
  Point& pt = store_[bin * kSlots + slot];
  if (!pt.used) ++st_.points;
  pt = {mag, up, static_cast<float>(t_s), true};
}

void MagLearner::advance(double t_s) noexcept {
  switch (phase_) {
    case Phase::Idle:
      if (t_s >= next_fit_t_) {
        next_fit_t_ = t_s + static_cast<double>(p_.fit_period_s);
        fit_t_ = t_s;
        begin_fit();
      }
      break;
    case Phase::Accumulate:
      accumulate_chunk();
      break;
    case Phase::Solve:
      solve();
      break;
    case Phase::Score:
      score_chunk();
      break;
    case Phase::Decide:
      decide(t_s);
      break;
  }
}

void MagLearner::begin_fit() noexcept {
  acc_ = Accum{};
  acc_.c0 = {static_cast<double>(applied_off_[0]), static_cast<double>(applied_off_[1]),
             static_cast<double>(applied_off_[2])};
  acc_.scale = applied_field_ > 0.0f ? static_cast<double>(applied_field_) : 50.0;
  // The level frame: z along the store's mean accelerometer direction (up), x and y horizontal.
  const V3 z = ev(up_mean_).normalized();
  const V3 ref = std::fabs(z.x()) < 0.9 ? V3::UnitX() : V3::UnitY();
  const V3 y = z.cross(ref).normalized();
  const V3 x = y.cross(z);
  M3 l;
  l.row(0) = x;
  l.row(1) = y;
  l.row(2) = z;
  acc_.level = dm(l);
  cursor_ = 0;
  phase_ = Phase::Accumulate;
}

void MagLearner::accumulate_chunk() noexcept {
  const M3 lm = em(acc_.level) * em(applied_m_) / acc_.scale;
  const V3 c0 = ev(acc_.c0);
  for (std::size_t k = 0; k < kChunk && cursor_ < kStore; ++k, ++cursor_) {
    const Point& pt = store_[cursor_];
    if (!current(pt)) continue;
    const V3 u = lm * (ev(pt.mag) - c0);
    acc_.nq.add({u.x(), u.y(), u.z()});
    for (std::size_t i = 0; i < 3; ++i) acc_.up_sum[i] += static_cast<double>(pt.up[i]);
    ++acc_.n;
  }
  if (cursor_ >= kStore) phase_ = Phase::Solve;
}

void MagLearner::solve() noexcept {
  phase_ = Phase::Score;
  cursor_ = 0;
  const double n = static_cast<double>(acc_.n);
  if (acc_.n < p_.min_points) {
    acc_.model = MagModel::None;
    acc_.why = "too few field samples in the store yet";
    return;
  }
  const V3 um = V3(acc_.up_sum[0], acc_.up_sum[1], acc_.up_sum[2]) / n;
  st_.tilt_deg = static_cast<float>(std::sqrt(std::max(0.0, 1.0 - um.squaredNorm())) * kRadToDeg);
  if (um.norm() > 0.1)
    up_mean_ = {static_cast<float>(um.x()), static_cast<float>(um.y()), static_cast<float>(um.z())};
  QuadricModel qm = QuadricModel::Sphere;
  acc_.model = MagModel::Sphere;
  if (st_.tilt_deg < p_.min_tilt_deg) {
    qm = QuadricModel::Circle;
    acc_.model = MagModel::Circle;
  } else if (st_.fit.coverage >= p_.ellipsoid_coverage) {
    qm = QuadricModel::Ellipsoid;
    acc_.model = MagModel::Ellipsoid;
  }
  Vec3d uo{};
  Mat3d mu{};
  acc_.why = solve_quadric(acc_.nq, qm, uo, mu);
  if (acc_.why != nullptr) return;
  const M3 l = em(acc_.level);
  const M3 inv = em(applied_inv_);
  const V3 off = ev(acc_.c0) + inv * (acc_.scale * (l.transpose() * ev(uo)));
  M3 m = em(applied_m_);
  if (acc_.model == MagModel::Ellipsoid) {
    M3 total = l.transpose() * em(mu) * l * em(applied_m_);
    const double det = total.determinant();
    if (!(det > 0.0) || !std::isfinite(det)) {
      acc_.why = "the fitted matrix is singular";
      return;
    }
    m = total / std::cbrt(det);
    const Eigen::JacobiSVD<M3> svd(m);
    const double cond = svd.singularValues()(0) / svd.singularValues()(2);
    if (!(cond <= static_cast<double>(p_.max_condition))) {
      acc_.why = "the fitted soft iron is implausible (matrix condition above max_condition)";
      return;
    }
  }
  if (!off.allFinite() || !m.allFinite()) {
    acc_.why = "the fit is not finite";
    return;
  }
  acc_.offset = {off.x(), off.y(), off.z()};
  acc_.matrix = dm(m);
}

void MagLearner::score_chunk() noexcept {
  const M3 mf = em(acc_.matrix), ma = em(applied_m_);
  const V3 bf = ev(acc_.offset), ba = ev(applied_off_);
  const bool have_fit = acc_.why == nullptr;
  for (std::size_t k = 0; k < kChunk && cursor_ < kStore; ++k, ++cursor_) {
    const Point& pt = store_[cursor_];
    if (!current(pt)) continue;
    for (std::size_t w = 0; w < 2; ++w) {
      if (w == 0 && !have_fit) continue;
      const V3 c = w == 0 ? V3(mf * (ev(pt.mag) - bf)) : V3(ma * (ev(pt.mag) - ba));
      const double nrm = c.norm();
      if (!(nrm > 0.0) || !std::isfinite(nrm)) continue;
      const double dip = std::asin(std::clamp(-c.dot(ev(pt.up)) / nrm, -1.0, 1.0)) * kRadToDeg;
      acc_.ns[w] += 1.0;
      acc_.s1[w] += nrm;
      acc_.s2[w] += nrm * nrm;
      acc_.d1[w] += dip;
      acc_.d2[w] += dip * dip;
      const std::size_t bin = direction_bin({c.x(), c.y(), c.z()});
      if (bin < kBins) acc_.seen[w][bin] = true;
    }
  }
  if (cursor_ >= kStore) phase_ = Phase::Decide;
}

void MagLearner::finish_quality(std::size_t w, MagFitQuality& q) const noexcept {
  // Points scored (the store may have taken new points since the accumulation).
  const double n = acc_.ns[w];
  q.points = static_cast<std::uint32_t>(n);
  if (!(n > 0.0)) return;
  const double mean = acc_.s1[w] / n, dmean = acc_.d1[w] / n;
  q.field_uT = static_cast<float>(mean);
  q.residual_uT = static_cast<float>(std::sqrt(std::max(0.0, acc_.s2[w] / n - mean * mean)));
  q.dip_deg = static_cast<float>(dmean);
  q.dip_std_deg = static_cast<float>(std::sqrt(std::max(0.0, acc_.d2[w] / n - dmean * dmean)));
  std::size_t seen = 0;
  for (std::size_t b = 0; b < kBins; ++b) seen += acc_.seen[w][b] ? 1 : 0;
  q.coverage = static_cast<float>(static_cast<double>(seen) / static_cast<double>(kBins));
}

namespace {

// The validity tests of the header on a scored fit: "" when valid, else why not.
const char* refuse(const MagFitQuality& q, const MagLearnerParams& p, float applied_field) noexcept {
  const Vec3f& o = q.offset_uT;
  const float on = std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
  if (!std::isfinite(q.field_uT) || !std::isfinite(q.residual_uT) || !std::isfinite(on))
    return "the fit is not finite";
  if (q.field_uT < p.min_field_uT || q.field_uT > p.max_field_uT) return "the field norm is not the earth's";
  if (applied_field > 0.0f && std::fabs(q.field_uT - applied_field) > p.field_tolerance * applied_field)
    return "the field norm differs from the applied calibration's";
  if (q.residual_uT > p.max_residual_ratio * q.field_uT)
    return "the residual is too large (a changing field?)";
  if (q.dip_std_deg > p.max_dip_std_deg) return "the dip is not steady (the fit does not explain the field)";
  if (on > p.max_offset_uT) return "the offset is implausible (above max_offset_uT)";
  return "";
}

float distance(const Vec3f& a, const Vec3f& b) noexcept {
  const float x = a[0] - b[0], y = a[1] - b[1], z = a[2] - b[2];
  return std::sqrt(x * x + y * y + z * z);
}

}  // namespace

void MagLearner::decide(double t_s) noexcept {
  phase_ = Phase::Idle;
  ++st_.fits;
  MagFitQuality fit, app;
  fit.model = acc_.model;
  finish_quality(1, app);
  app.model = MagModel::None;
  app.offset_uT = applied_off_;
  app.matrix = applied_m_;
  if (acc_.why == nullptr) {
    finish_quality(0, fit);
    fit.offset_uT = {static_cast<float>(acc_.offset[0]), static_cast<float>(acc_.offset[1]),
                     static_cast<float>(acc_.offset[2])};
    fit.matrix = fm(acc_.matrix);
    fit.refused = refuse(fit, p_, applied_field_);
  } else {
    fit.points = static_cast<std::uint32_t>(acc_.n);
    fit.refused = acc_.why;
  }
  fit.valid = *fit.refused == '\0';
  app.refused = refuse(app, p_, 0.0f);
  app.valid = *app.refused == '\0';
  st_.fit = fit;
  st_.applied = app;
  const float rel_fit = fit.field_uT > 0.0f ? fit.residual_uT / fit.field_uT : 1.0f;
  const float rel_app = app.field_uT > 0.0f ? app.residual_uT / app.field_uT : 1.0f;
  const bool better = fit.valid && (rel_fit < p_.margin * rel_app || !app.valid) &&
                      (rel_app - rel_fit) * fit.field_uT >= p_.min_gain_uT;
  if (!better && learned_ && fit.valid && distance(fit.offset_uT, applied_off_) <= p_.stable_tol_uT) {
    refine(fit);
    return;
  }
  if (!better) {
    // The field is as consistent with the applied calibration as with any new fit (a disturbance
    // that went away), or no valid fit: no candidate.
    if (have_candidate_) ++st_.discarded;
    have_candidate_ = false;
    st_.state = app.valid && fit.valid ? MagLearnState::Consistent : MagLearnState::Collecting;
    if (learned_ && app.valid) st_.state = MagLearnState::Accepted;
    return;
  }
  if (!have_candidate_ || distance(fit.offset_uT, candidate_.offset_uT) > p_.stable_tol_uT) {
    if (have_candidate_) ++st_.discarded;
    have_candidate_ = true;
    candidate_since_ = t_s;
    st_.candidate_turn_deg = 0.0f;
    ++st_.candidates;
    cand_n_ = 0;
    cand_off_ = {};
    cand_m_ = {};
  }
  // The candidate is the mean of the fits that confirmed it (the last ten or so: each of a later store).
  ++cand_n_;
  const double w =
      std::max(1.0 / static_cast<double>(cand_n_), 0.1);  // the later fits (fuller store) count more
  for (std::size_t i = 0; i < 3; ++i) {
    cand_off_[i] += (static_cast<double>(fit.offset_uT[i]) - cand_off_[i]) * w;
    for (std::size_t j = 0; j < 3; ++j)
      cand_m_[i][j] += (static_cast<double>(fit.matrix[i][j]) - cand_m_[i][j]) * w;
  }
  candidate_ = fit;
  candidate_.offset_uT = {static_cast<float>(cand_off_[0]), static_cast<float>(cand_off_[1]),
                          static_cast<float>(cand_off_[2])};
  candidate_.matrix = fm(cand_m_);
  st_.candidate_s = static_cast<float>(t_s - candidate_since_);
  st_.state = MagLearnState::Candidate;
  if (st_.candidate_s < p_.stable_s || st_.candidate_turn_deg < p_.min_turn_deg) return;
  applied_off_ = candidate_.offset_uT;
  applied_m_ = candidate_.matrix;
  applied_inv_ = dm(em(applied_m_).inverse());
  applied_field_ = candidate_.field_uT;
  learned_ = true;
  accepted_t_ = t_s;
  st_.age_s = 0.0f;
  update_ = true;
  have_candidate_ = false;
  ++st_.accepted;
  st_.state = MagLearnState::Accepted;
}

// A valid fit close to the fit learned this run: the applied calibration moves towards it (a mean
// over the last ten or so: the store fills in the corrected directions once a fit is applied).
void MagLearner::refine(const MagFitQuality& fit) noexcept {
  for (std::size_t i = 0; i < 3; ++i) {
    cand_off_[i] += (static_cast<double>(fit.offset_uT[i]) - cand_off_[i]) * 0.1;
    for (std::size_t j = 0; j < 3; ++j)
      cand_m_[i][j] += (static_cast<double>(fit.matrix[i][j]) - cand_m_[i][j]) * 0.1;
  }
  applied_off_ = {static_cast<float>(cand_off_[0]), static_cast<float>(cand_off_[1]),
                  static_cast<float>(cand_off_[2])};
  applied_m_ = fm(cand_m_);
  applied_inv_ = dm(em(applied_m_).inverse());
  applied_field_ = fit.field_uT;
  ++st_.refined;
  update_ = true;
  st_.state = MagLearnState::Accepted;
}

bool MagLearner::take_update(Vec3f& offset_uT, Mat3f& matrix) noexcept {
  if (!update_) return false;
  update_ = false;
  offset_uT = applied_off_;
  matrix = applied_m_;
  return true;
}

}  // namespace ahrs::core
