// The paper's EKF + error compensator, per METHOD.md. See attitude_estimator.hpp.
#include "ahrs/core/attitude_estimator.hpp"

#include <cmath>

namespace ahrs::core {

namespace {

// |f| below this is "zero" specific force: no direction to use [m/s^2].
constexpr float kMinAccNorm = 1e-3f;
// |m_perp| / |m| below this: the magnetometer is parallel to the vertical [-] (0.06 deg).
constexpr float kMinMagPerpRatio = 1e-3f;

bool finite3(const Vec3f& v) noexcept {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}
V3 to_v3(const Vec3f& v) noexcept { return V3(v[0], v[1], v[2]); }
Vec3f to_arr(const V3& v) noexcept { return {v[0], v[1], v[2]}; }
bool finite_positive(float x) noexcept { return std::isfinite(x) && x > 0.0f; }

}  // namespace

std::string_view to_string(EstimatorKind kind) noexcept {
  switch (kind) {
    case EstimatorKind::Ekf:
      return "ekf";
    case EstimatorKind::EkfComp:
      return "ekf+comp";
  }
  return "unknown";
}

bool parse_estimator_kind(std::string_view name, EstimatorKind& kind) noexcept {
  for (EstimatorKind k : {EstimatorKind::Ekf, EstimatorKind::EkfComp}) {
    if (name == to_string(k)) {
      kind = k;
      return true;
    }
  }
  return false;
}

std::string_view estimator_kind_names() noexcept { return "ekf|ekf+comp"; }

std::string_view validate_params(const EstimatorParams& p) noexcept {
  const EkfParams& e = p.ekf;
  if (!finite_positive(e.sigma_g_rads)) return "ekf.sigma_g_rads must be a finite number > 0 [rad/s]";
  if (!finite_positive(e.kc)) return "ekf.kc must be a finite number > 0 (U = kc + kr*alpha must stay > 0)";
  if (!std::isfinite(e.kr_per_rad) || e.kr_per_rad < 0.0f) return "ekf.kr_per_rad must be a finite number >= 0 [1/rad]";
  if (!finite_positive(e.c_mag)) return "ekf.c_mag must be a finite number > 0";
  if (!finite_positive(e.sigma0_rad)) return "ekf.sigma0_rad must be a finite number > 0 [rad]";
  if (!std::isfinite(e.init_window_s) || e.init_window_s < 0.0f) return "ekf.init_window_s must be a finite number >= 0 [s]";
  if (!finite_positive(e.dt_max_s)) return "ekf.dt_max_s must be a finite number > 0 [s]";
  const CompensatorParams& c = p.comp;
  if (!finite3(c.kp)) return "comp.kp must be finite [deg/deg]";
  if (!finite3(c.ki)) return "comp.ki must be finite [deg/(deg s)]";
  if (!finite3(c.eps_deg)) return "comp.eps_deg must be finite [deg]";
  if (!finite3(c.psi0_deg)) return "comp.psi0_deg must be finite [deg]";
  return "";
}

bool triad(const V3& f_b, const V3& m_b, const V3& up_n, const V3& north_n, Quat4& q) noexcept {
  const float fn = f_b.norm();
  if (!std::isfinite(fn) || !(fn > kMinAccNorm)) return false;
  const V3 t1b = f_b / fn;
  const V3 c2b = f_b.cross(m_b);
  const float c2n = c2b.norm();
  const float mn = m_b.norm();
  if (!std::isfinite(c2n) || !(c2n > kMinMagPerpRatio * fn * mn)) return false;
  const V3 t2b = c2b / c2n;
  const V3 t3b = t1b.cross(t2b);
  const V3 t1n = up_n.normalized();
  const V3 t2n = up_n.cross(north_n).normalized();
  const V3 t3n = t1n.cross(t2n);
  M3 mb, mnav;
  mb << t1b, t2b, t3b;
  mnav << t1n, t2n, t3n;
  q = quat_from_dcm(mnav * mb.transpose());
  return true;
}

Vec3f compensator_p(const CompensatorParams& comp, const Vec3f& psi, const Vec3f& psi_int) noexcept {
  return {comp.kp[0] * psi[0] + comp.ki[0] * psi_int[0], comp.kp[1] * psi[1] + comp.ki[1] * psi_int[1],
          comp.kp[2] * psi[2] + comp.ki[2] * psi_int[2]};
}

Vec3f compensate_euler(const Vec3f& e, const Vec3f& p, const Vec3f& eps) noexcept {
  return {wrap_deg(e[0] - (p[0] + eps[0])), e[1] - (p[1] + eps[1]), wrap_deg(e[2] - (p[2] + eps[2]))};
}

void AttitudeEstimator::configure(const EstimatorParams& p) noexcept {
  params_ = p;
  Coefficients c{};
  c.ned = p.ekf.frame == NavFrame::Ned;
  c.up_n = c.ned ? V3(0.0f, 0.0f, -1.0f) : V3(0.0f, 0.0f, 1.0f);
  c.north_n = c.ned ? V3(1.0f, 0.0f, 0.0f) : V3(0.0f, 1.0f, 0.0f);
  c.q_scale = 0.25f * p.ekf.sigma_g_rads * p.ekf.sigma_g_rads;
  c.p0_scale = 0.25f * p.ekf.sigma0_rad * p.ekf.sigma0_rad;
  c.kc = p.ekf.kc;
  c.kr = p.ekf.kr_per_rad;
  c.c_mag = p.ekf.c_mag;
  c.dt_max_s = p.ekf.dt_max_s;
  c.init_window_s = p.ekf.init_window_s;
  c.predicted_vertical = p.ekf.vertical == Vertical::Predicted;
  c.compensate = p.kind == EstimatorKind::EkfComp;
  c.regulator = p.comp.regulator;
  c.kp = to_v3(p.comp.kp);
  c.ki = to_v3(p.comp.ki);
  c.eps = to_v3(p.comp.eps_deg);
  c.psi0 = to_v3(p.comp.psi0_deg);
  coef_ = c;
  reset();
}

void AttitudeEstimator::reset() noexcept { state_ = State{}; }

Output AttitudeEstimator::init_step(const Sample& s, bool acc_ok, bool mag_ok) noexcept {
  State& st = state_;
  std::uint32_t flags = kFlagInitialising;
  if (!acc_ok) flags |= kFlagAccRejected;
  if (!s.mag_fresh) flags |= kFlagMagStale;
  else if (!mag_ok) flags |= kFlagMagRejected;
  if (st.window_started) {
    if (std::isfinite(s.dt_s) && s.dt_s > 0.0f && s.dt_s <= coef_.dt_max_s) st.window_s += s.dt_s;
  }
  st.window_started = true;
  if (acc_ok) st.acc_sum += to_v3(s.acc_ms2);
  if (mag_ok) st.mag_sum += to_v3(s.mag_uT);
  if (st.window_s < coef_.init_window_s) return make_output(flags);
  Quat4 q0;
  if (!triad(st.acc_sum, st.mag_sum, coef_.up_n, coef_.north_n, q0)) {
    // Nothing usable yet (no valid accel/mag, or parallel): start the window again.
    st.acc_sum.setZero();
    st.mag_sum.setZero();
    st.window_s = 0.0f;
    return make_output(flags);
  }
  st.initialised = true;
  st.q = q0;
  st.p = coef_.p0_scale * xi_xi_t(q0);
  st.psi = coef_.psi0;
  st.psi_int.setZero();
  st.have_wn_prev = false;
  st.p_mean.setZero();
  st.p_count = 0;
  return make_output(flags & ~static_cast<std::uint32_t>(kFlagInitialising));
}

Output AttitudeEstimator::step(const Sample& s) noexcept {
  const bool acc_ok = finite3(s.acc_ms2) && (s.acc_ms2[0] * s.acc_ms2[0] + s.acc_ms2[1] * s.acc_ms2[1] +
                                             s.acc_ms2[2] * s.acc_ms2[2]) > kMinAccNorm * kMinAccNorm;
  const bool mag_ok = s.mag_fresh && finite3(s.mag_uT) &&
                      (s.mag_uT[0] * s.mag_uT[0] + s.mag_uT[1] * s.mag_uT[1] + s.mag_uT[2] * s.mag_uT[2]) > 0.0f;
  if (!state_.initialised) return init_step(s, acc_ok, mag_ok);

  std::uint32_t flags = 0;
  const bool gyro_ok = finite3(s.gyr_rads) && std::isfinite(s.dt_s);
  const bool dt_ok = s.dt_s > 0.0f && s.dt_s <= coef_.dt_max_s;
  const V3 w = to_v3(s.gyr_rads);
  const bool propagate = gyro_ok && dt_ok;
  if (!gyro_ok) flags |= kFlagGyroInvalid;
  else if (!dt_ok) flags |= kFlagDtClamped;
  if (propagate) predict(w, s.dt_s);

  if (!s.mag_fresh) flags |= kFlagMagStale;
  else if (!mag_ok) flags |= kFlagMagRejected;
  if (acc_ok) {
    update(to_v3(s.acc_ms2), to_v3(s.mag_uT), mag_ok, flags);
  } else {
    flags |= kFlagAccRejected;
  }
  if (propagate || acc_ok) normalise();
  if (coef_.compensate && gyro_ok) compensator_step(w, s.dt_s, propagate);
  return make_output(flags);
}

void AttitudeEstimator::predict(const V3& w, float dt) noexcept {
  State& st = state_;
  const M4 f = transition_matrix(w, dt);
  const M4 q = (coef_.q_scale * dt * dt) * xi_xi_t(st.q);  // Xi(q_{k-1}^+)
  st.q = f * st.q;
  const M4 fp = f * st.p;
  st.p = fp * f.transpose() + q;
}

void AttitudeEstimator::update(const V3& f, const V3& m, bool use_mag, std::uint32_t& flags) noexcept {
  State& st = state_;
  const Quat4 q0 = st.q;  // q_k^-: H and y are taken here
  const V3 s = f / f.norm();
  const V3 h_up = predict_nav_vector(q0, coef_.up_n);
  const Eigen::Matrix<float, 3, 4> j_up = nav_vector_jacobian(q0, coef_.up_n);

  // alpha = arccos(clamp(s . C_n^b u_n)) [rad]; U = Kc + Kr alpha.
  float cos_alpha = s.dot(h_up);
  cos_alpha = cos_alpha > 1.0f ? 1.0f : (cos_alpha < -1.0f ? -1.0f : cos_alpha);
  const float u = coef_.kc + coef_.kr * std::acos(cos_alpha);

  Quat4 dq = Quat4::Zero();
  M4& p = st.p;
  auto scalar_update = [&](const Eigen::Matrix<float, 1, 4>& h, float y, float r) {
    const Quat4 ph = p * h.transpose();
    const float inv_s = 1.0f / (h.dot(ph) + r);
    const Quat4 k = ph * inv_s;
    dq += k * (y - h.dot(dq));  // innovation re-linearised: same as the batch update at q^-
    p.noalias() -= k * ph.transpose();
  };
  const V3 y_up = s - h_up;
  for (int i = 0; i < 3; ++i) scalar_update(j_up.row(i), y_up[i], u);

  if (use_mag) {
    const V3 vert = coef_.predicted_vertical ? V3(h_up / h_up.norm()) : s;
    const V3 m_perp = m - vert.dot(m) * vert;
    const float np = m_perp.norm();
    if (np > kMinMagPerpRatio * m.norm()) {
      const V3 y_n = m_perp / np - predict_nav_vector(q0, coef_.north_n);
      const Eigen::Matrix<float, 3, 4> j_n = nav_vector_jacobian(q0, coef_.north_n);
      const float r_mag = coef_.c_mag * u;
      for (int i = 0; i < 3; ++i) scalar_update(j_n.row(i), y_n[i], r_mag);
    } else {
      flags |= kFlagMagRejected;
    }
  }
  st.q = q0 + dq;
}

void AttitudeEstimator::normalise() noexcept {
  State& st = state_;
  st.q /= st.q.norm();
  // P <- J P J, J = I - q q^T, written as P - q a^T - a q^T with a = P q - (q.Pq / 2) q.
  const Quat4 pq = st.p * st.q;
  const Quat4 a = pq - (0.5f * st.q.dot(pq)) * st.q;
  st.p.noalias() -= st.q * a.transpose();
  st.p.noalias() -= a * st.q.transpose();
  const M4 pt = st.p.transpose();
  st.p = 0.5f * (st.p + pt);
}

void AttitudeEstimator::compensator_step(const V3& w_b, float dt, bool propagate) noexcept {
  State& st = state_;
  const V3 wn = rotate_body_to_nav(st.q, w_b);  // omega^n_k = C_b^n(q_k^+) omega_k (Eq. 19)
  if (propagate) {
    // (I + [a x]) Psi_k = (I - [c x]) Psi_{k-1}, a = dt/2 w^n_k, c = dt/2 w^n_{k-1} (c = 0 first step)
    const float h = 0.5f * dt;
    const V3 a = h * wn;
    V3 b = st.psi;
    if (st.have_wn_prev) b -= (h * st.wn_prev).cross(st.psi);
    // (I + [a x])^-1 b = (b - a x b + (a.b) a) / (1 + |a|^2)
    const V3 psi = (b - a.cross(b) + a.dot(b) * a) / (1.0f + a.squaredNorm());
    st.psi_int += h * (psi + st.psi);
    st.psi = psi;
  }
  st.wn_prev = wn;
  st.have_wn_prev = true;
}

Output AttitudeEstimator::make_output(std::uint32_t flags) noexcept {
  const State& st = state_;
  Output o;
  o.flags = flags;
  if (!st.initialised) return o;
  const Quat4& q = st.q;
  Quat4 qe = q;
  if (coef_.ned) {
    // q_ENU = q_EN (x) q_NED, q_EN = [0, 1/sqrt2, 1/sqrt2, 0]
    constexpr float s = 0.70710678118654752f;
    qe = Quat4(-s * (q[1] + q[2]), s * (q[0] + q[3]), s * (q[0] - q[3]), s * (q[2] - q[1]));
  }
  if (qe[0] < 0.0f) qe = -qe;
  o.q = {qe[0], qe[1], qe[2], qe[3]};
  const V3 e = kRadToDeg * euler_zyx(q);
  o.euler_deg = to_arr(e);
  if (!coef_.compensate) {
    o.euler_comp_deg = o.euler_deg;
    return o;
  }
  o.psi_deg = to_arr(st.psi);
  o.psi_int_degs = to_arr(st.psi_int);
  const V3 pk = coef_.kp.cwiseProduct(st.psi) + coef_.ki.cwiseProduct(st.psi_int);
  V3 eps = coef_.eps;
  if (coef_.regulator == Regulator::Running) {
    State& mst = state_;
    ++mst.p_count;
    mst.p_mean += (pk - mst.p_mean) / static_cast<float>(mst.p_count);
    eps = -mst.p_mean;
  }
  o.euler_comp_deg = compensate_euler(o.euler_deg, to_arr(pk), to_arr(eps));
  return o;
}

}  // namespace ahrs::core
