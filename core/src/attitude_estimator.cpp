// The paper's EKF + error compensator, per METHOD.md. See attitude_estimator.hpp.
#include "ahrs/core/attitude_estimator.hpp"

#include <cmath>
#include <cstring>

namespace ahrs::core {

namespace {

// |f| below this is "zero" specific force: no direction to use [m/s^2].
constexpr float kMinAccNorm = 1e-3f;
// |m_perp| / |m| below this: the magnetometer is parallel to the vertical [-] (0.06 deg).
constexpr float kMinMagPerpRatio = 1e-3f;

// x - x is 0 for finite x and NaN for inf/NaN: one test for three values.
bool finite3(const Vec3f& v) noexcept {
  const float z = (v[0] - v[0]) + (v[1] - v[1]) + (v[2] - v[2]);
  return z == 0.0f;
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
  const GyroBiasParams& b = p.gyro_bias;
  if (!std::isfinite(b.window_s) || b.window_s < 0.0f) return "gyro_bias.window_s must be a finite number >= 0 [s]";
  if (!std::isfinite(b.min_rest_s) || b.min_rest_s < 0.0f) return "gyro_bias.min_rest_s must be a finite number >= 0 [s]";
  if (!finite_positive(b.rest_gyr_rads)) return "gyro_bias.rest_gyr_rads must be a finite number > 0 [rad/s]";
  if (!finite_positive(b.rest_acc_ms2)) return "gyro_bias.rest_acc_ms2 must be a finite number > 0 [m/s^2]";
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
  c.w_acc = p.ekf.c_mag / (1.0f + p.ekf.c_mag);
  c.w_mag = 1.0f / (1.0f + p.ekf.c_mag);
  c.r_shared = p.ekf.c_mag / (1.0f + p.ekf.c_mag);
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

void AttitudeEstimator::reset() noexcept {
  state_ = State{};
  gyro_bias_.configure(params_.gyro_bias);
}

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
  if (st.window_s < coef_.init_window_s) return finish(flags, Vec3f{}, 0.0f, false, false);
  Quat4 q0;
  if (!triad(st.acc_sum, st.mag_sum, coef_.up_n, coef_.north_n, q0)) {
    // Nothing usable yet (no valid accel/mag, or parallel): start the window again.
    st.acc_sum.setZero();
    st.mag_sum.setZero();
    st.window_s = 0.0f;
    return finish(flags, Vec3f{}, 0.0f, false, false);
  }
  st.initialised = true;
  st.q = q0;
  // P0 = sigma0^2/4 Xi Xi^T = p0 (I - q0 q0^T): in the basis B(q0) that is p0 diag(0, 1, 1, 1).
  st.p = M4::Zero();
  st.p.diagonal() << 0.0f, coef_.p0_scale, coef_.p0_scale, coef_.p0_scale;
  st.psi = coef_.psi0;
  st.psi_int.setZero();
  st.have_wn_prev = false;
  st.p_mean.setZero();
  st.p_count = 0;
  return finish(flags & ~static_cast<std::uint32_t>(kFlagInitialising), Vec3f{}, 0.0f, false, false);
}

namespace {

// The hot path works on 4-float vectors (GCC/Clang vector extension: SSE on x86-64, NEON on
// aarch64, scalar code where the target has no vector unit). P is held as its four columns.
typedef float f4 __attribute__((vector_size(16)));
typedef int i4 __attribute__((vector_size(16)));

struct Cols {
  f4 c0, c1, c2, c3;
};

inline f4 to_f4(const Quat4& q) noexcept { return f4{q[0], q[1], q[2], q[3]}; }
inline Quat4 to_quat(f4 v) noexcept { return Quat4(v[0], v[1], v[2], v[3]); }
inline float dot4(f4 a, f4 b) noexcept {
  const f4 t = a * b;
  return (t[0] + t[1]) + (t[2] + t[3]);
}
inline Cols load(const M4& m) noexcept {
  Cols c;
  std::memcpy(&c, m.data(), sizeof c);
  return c;
}
inline void store(const Cols& c, M4& m) noexcept { std::memcpy(m.data(), &c, sizeof c); }
// M v for M given by columns.
inline f4 mul(const Cols& m, f4 v) noexcept { return m.c0 * v[0] + m.c1 * v[1] + m.c2 * v[2] + m.c3 * v[3]; }
inline Cols transpose(const Cols& m) noexcept {
#if defined(__clang__)
  const f4 t0 = __builtin_shufflevector(m.c0, m.c1, 0, 4, 1, 5), t1 = __builtin_shufflevector(m.c2, m.c3, 0, 4, 1, 5);
  const f4 t2 = __builtin_shufflevector(m.c0, m.c1, 2, 6, 3, 7), t3 = __builtin_shufflevector(m.c2, m.c3, 2, 6, 3, 7);
  return {__builtin_shufflevector(t0, t1, 0, 1, 4, 5), __builtin_shufflevector(t0, t1, 2, 3, 6, 7),
          __builtin_shufflevector(t2, t3, 0, 1, 4, 5), __builtin_shufflevector(t2, t3, 2, 3, 6, 7)};
#else
  const f4 t0 = __builtin_shuffle(m.c0, m.c1, i4{0, 4, 1, 5}), t1 = __builtin_shuffle(m.c2, m.c3, i4{0, 4, 1, 5});
  const f4 t2 = __builtin_shuffle(m.c0, m.c1, i4{2, 6, 3, 7}), t3 = __builtin_shuffle(m.c2, m.c3, i4{2, 6, 3, 7});
  return {__builtin_shuffle(t0, t1, i4{0, 1, 4, 5}), __builtin_shuffle(t0, t1, i4{2, 3, 6, 7}),
          __builtin_shuffle(t2, t3, i4{0, 1, 4, 5}), __builtin_shuffle(t2, t3, i4{2, 3, 6, 7})};
#endif
}

// e_i (x) q for the nav axis i (0, 1, 2): the direction of a small nav-frame rotation about e_i.
// A lane permutation and a sign pattern (multiplying by +-1 is exact).
template <int I>
f4 axis_times(f4 q) noexcept {
#if defined(__clang__)
  if constexpr (I == 0) return __builtin_shufflevector(q, q, 1, 0, 3, 2) * f4{-1.0f, 1.0f, -1.0f, 1.0f};
  if constexpr (I == 1) return __builtin_shufflevector(q, q, 2, 3, 0, 1) * f4{-1.0f, 1.0f, 1.0f, -1.0f};
  return __builtin_shufflevector(q, q, 3, 2, 1, 0) * f4{-1.0f, -1.0f, 1.0f, 1.0f};
#else
  if constexpr (I == 0) return __builtin_shuffle(q, i4{1, 0, 3, 2}) * f4{-1.0f, 1.0f, -1.0f, 1.0f};
  if constexpr (I == 1) return __builtin_shuffle(q, i4{2, 3, 0, 1}) * f4{-1.0f, 1.0f, 1.0f, -1.0f};
  return __builtin_shuffle(q, i4{3, 2, 1, 0}) * f4{-1.0f, -1.0f, 1.0f, 1.0f};
#endif
}

// C_b^n(q) as 9 floats, row-major.
struct Dcm {
  float m[3][3];
  explicit Dcm(f4 q) noexcept {
    const float w = q[0], x = q[1], y = q[2], z = q[3];
    const float ww = w * w, xx = x * x, yy = y * y, zz = z * z;
    const float xy = x * y, xz = x * z, yz = y * z, wx = w * x, wy = w * y, wz = w * z;
    m[0][0] = ww + xx - yy - zz;
    m[0][1] = 2.0f * (xy - wz);
    m[0][2] = 2.0f * (xz + wy);
    m[1][0] = 2.0f * (xy + wz);
    m[1][1] = ww - xx + yy - zz;
    m[1][2] = 2.0f * (yz - wx);
    m[2][0] = 2.0f * (xz - wy);
    m[2][1] = 2.0f * (yz + wx);
    m[2][2] = ww - xx - yy + zz;
  }
  void apply(const float v[3], float out[3]) const noexcept {
    const float v0 = v[0], v1 = v[1], v2 = v[2];
    out[0] = m[0][0] * v0 + m[0][1] * v1 + m[0][2] * v2;
    out[1] = m[1][0] * v0 + m[1][1] * v1 + m[1][2] * v2;
    out[2] = m[2][0] * v0 + m[2][1] * v1 + m[2][2] * v2;
  }
};

// One scalar measurement in the basis B(q^-) (see EstimatorKernel): the row is 2 e_I^T, y the
// innovation at q^-, r its variance; dq the correction so far (in the same basis).
template <int I>
inline void axis_update(Cols& p, f4& dq, float y, float r) noexcept {
  const f4 pb = I == 0 ? p.c0 : (I == 1 ? p.c1 : (I == 2 ? p.c2 : p.c3));  // P e_I
  const float inv_s = 1.0f / (4.0f * pb[I] + r);
  const f4 k = pb * (2.0f * inv_s);     // Kalman gain K = P H^T / S
  dq += k * (y - 2.0f * dq[I]);         // innovation re-linearised at q^-: same as the batch update
  const f4 k2 = k + k;                  // P -= K (H P) = K (2 pb)^T
  p.c0 -= k2 * pb[0];
  p.c1 -= k2 * pb[1];
  p.c2 -= k2 * pb[2];
  p.c3 -= k2 * pb[3];
}

// g (x) q for quaternions g, q.
inline f4 left_mul(f4 g, f4 q) noexcept {
  return q * g[0] + axis_times<0>(q) * g[1] + axis_times<1>(q) * g[2] + axis_times<2>(q) * g[3];
}

}  // namespace

// The EKF's hot path, on local copies (p, q) of the state that step() keeps in registers.
//
// The covariance is kept in the basis B(q) = [q, e1 (x) q, e2 (x) q, e3 (x) q] (the right-
// multiplication matrix of the current unit q, orthogonal): P~ = B(q)^T P B(q). Every step below is
// the 4-state EKF of METHOD.md sections 3-5 rewritten through exact identities (|q| = 1, |delta| = 1):
//  * prediction: q^- = F q^+ = q^+ (x) delta, delta = [cos(theta/2), dt/2 sinc(theta/2) w], so
//    B(q^-)^T F = B(q^+)^T and B(q^-)^T F P^+ F^T B(q^-) = P~^+: the transition is free. Q_k =
//    s (I - q^+ q^+^T) (s = sigma_g^2 dt^2 / 4) becomes s (I - v v^T) with v = B(q^-)^T q^+ =
//    [cos(theta/2), -(dt/2) sinc(theta/2) C_b^n(q^+) w].
//  * update: the rows of H in B(q^-) are 2 e_i^T (see update()), so a scalar update touches one
//    column of P~; the correction is q^- + B(q^-) dq~ = (e0 + dq~) (x) q^-.
//  * normalisation: with g = e0 + dq~, q^+ = g (x) q^- / |g| and B(q^+)^T J B(q^-) = D R(g*/|g|),
//    D = diag(0, 1, 1, 1): J P J^T in the new basis is D R P~ R^T D, of which only the lower 3x3 is
//    non-zero; it is computed as its 6 distinct entries, so the result is exactly symmetric (this is
//    the symmetrisation P <- (P + P^T)/2).
// host_tests/core checks the result against a plain double transcription of METHOD.md.
struct EstimatorKernel {
  using Coef = AttitudeEstimator::Coefficients;
  static void predict(const Coef& coef, Cols& p, f4& q, const Vec3f& w, float dt) noexcept;
  template <bool Ned>
  static void update(const Coef& coef, Cols& p, f4& g, f4 q0, const Vec3f& f, const Vec3f& m, bool use_mag,
                     std::uint32_t& flags) noexcept;
  static void normalise(Cols& p, f4& q, f4 g) noexcept;
};

Output AttitudeEstimator::step_ekf(const Sample& s) noexcept {
  const bool acc_ok = finite3(s.acc_ms2) && (s.acc_ms2[0] * s.acc_ms2[0] + s.acc_ms2[1] * s.acc_ms2[1] +
                                             s.acc_ms2[2] * s.acc_ms2[2]) > kMinAccNorm * kMinAccNorm;
  const bool mag_ok = s.mag_fresh && finite3(s.mag_uT) &&
                      (s.mag_uT[0] * s.mag_uT[0] + s.mag_uT[1] * s.mag_uT[1] + s.mag_uT[2] * s.mag_uT[2]) > 0.0f;
  if (!state_.initialised) return init_step(s, acc_ok, mag_ok);

  std::uint32_t flags = 0;
  const bool gyro_ok = finite3(s.gyr_rads) && std::isfinite(s.dt_s);
  const bool dt_ok = s.dt_s > 0.0f && s.dt_s <= coef_.dt_max_s;
  const bool propagate = gyro_ok && dt_ok;
  if (!gyro_ok) flags |= kFlagGyroInvalid;
  else if (!dt_ok) flags |= kFlagDtClamped;
  if (!s.mag_fresh) flags |= kFlagMagStale;
  else if (!mag_ok) flags |= kFlagMagRejected;
  if (!acc_ok) flags |= kFlagAccRejected;

  if (propagate || acc_ok) {
    Cols p = load(state_.p);
    f4 q = to_f4(state_.q);
    if (propagate) EstimatorKernel::predict(coef_, p, q, s.gyr_rads, s.dt_s);
    f4 g{1.0f, 0.0f, 0.0f, 0.0f};
    if (acc_ok) {
      if (coef_.ned) {
        EstimatorKernel::update<true>(coef_, p, g, q, s.acc_ms2, s.mag_uT, mag_ok, flags);
      } else {
        EstimatorKernel::update<false>(coef_, p, g, q, s.acc_ms2, s.mag_uT, mag_ok, flags);
      }
    }
    EstimatorKernel::normalise(p, q, g);
    store(p, state_.p);
    state_.q = to_quat(q);
  }
  return finish(flags, s.gyr_rads, s.dt_s, coef_.compensate && gyro_ok, propagate);
}

void EstimatorKernel::predict(const Coef& coef_, Cols& p, f4& q, const Vec3f& w, float dt) noexcept {
  float c = 1.0f, sc = 1.0f;
  cos_sinc(0.5f * dt * std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]), c, sc);
  const float k = 0.5f * dt * sc;
  // w^n = C_b^n(q^+) w = w + q0 t + u x t, t = 2 u x w (u = vector part of q^+)
  const float u0 = q[1], u1 = q[2], u2 = q[3];
  const float t0 = 2.0f * (u1 * w[2] - u2 * w[1]), t1 = 2.0f * (u2 * w[0] - u0 * w[2]),
              t2 = 2.0f * (u0 * w[1] - u1 * w[0]);
  const float wn0 = w[0] + q[0] * t0 + (u1 * t2 - u2 * t1);
  const float wn1 = w[1] + q[0] * t1 + (u2 * t0 - u0 * t2);
  const float wn2 = w[2] + q[0] * t2 + (u0 * t1 - u1 * t0);
  // q^- = q^+ (x) delta = F_k q^+
  const f4 delta{c, k * w[0], k * w[1], k * w[2]};
  q = left_mul(q, delta);
  // P~^- = P~^+ + s (I - v v^T)
  const float sq = coef_.q_scale * dt * dt;
  const f4 v{c, -k * wn0, -k * wn1, -k * wn2};
  const f4 sv = v * sq;
  p.c0 += f4{sq, 0.0f, 0.0f, 0.0f} - sv * v[0];
  p.c1 += f4{0.0f, sq, 0.0f, 0.0f} - sv * v[1];
  p.c2 += f4{0.0f, 0.0f, sq, 0.0f} - sv * v[2];
  p.c3 += f4{0.0f, 0.0f, 0.0f, sq} - sv * v[3];
}

// The 6-row update of METHOD.md section 4 (H = dh/dq at q^-, y = z - h(q^-), R = diag(U I3, c U I3),
// sequential scalar updates) computed through an exactly equivalent 4-row form:
//  * For a unit q and a unit nav vector r, the rows of dh_r/dq = 2 W_r are orthonormal (W_r W_r^T = I3)
//    and span {q, a (x) q, b (x) q}, with a, b the nav axes orthogonal to r. Since R is isotropic
//    within each block (U I3 or c U I3), rotating the three rows of a block to this basis changes
//    neither K y nor K H P. The innovation along the row 2 (a (x) q) is then (r x a) . z_n, along 2 q
//    it is r . z_n - 1, where z_n = C_b^n(q^-) z is the measured unit vector in the nav frame.
//  * The accelerometer block (r = up) and the magnetometer block (r = north) share the rows q and
//    east (x) q. Two scalar measurements of the same row with variances U and cU are exactly one
//    measurement with variance cU/(1+c) and the innovation (c y_acc + y_mag)/(1+c).
// So four scalar updates replace six, and in the basis B(q^-) the rows q and e_i (x) q are 2 e_0^T and
// 2 e_i^T. A row -e_i (NED up = -e3) is the row e_i with the innovation negated.
template <bool Ned>
void EstimatorKernel::update(const Coef& coef_, Cols& p, f4& g, f4 q0, const Vec3f& f, const Vec3f& m,
                             bool use_mag, std::uint32_t& flags) noexcept {
  constexpr int kNorth = Ned ? 0 : 1;  // north = +e_kNorth, east = +e_kEast, up = kUp * e_2
  constexpr int kEast = Ned ? 1 : 0;
  constexpr float kUp = Ned ? -1.0f : 1.0f;
  const Dcm c(q0);  // C_b^n(q^-)
  const float inv_f = 1.0f / std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  const float s_b[3] = {f[0] * inv_f, f[1] * inv_f, f[2] * inv_f};
  float s_n[3];  // s_k in the nav frame
  c.apply(s_b, s_n);

  // alpha = arccos(s . C_n^b u_n) = 2 asin(|s_n - u_n| / 2): the same angle, better conditioned in
  // float near 0 and cheaper than acos. U = Kc + Kr alpha.
  const float dz = s_n[2] - kUp;
  float half_chord = 0.5f * std::sqrt(s_n[0] * s_n[0] + s_n[1] * s_n[1] + dz * dz);
  half_chord = half_chord > 1.0f ? 1.0f : half_chord;
  const float u = coef_.kc + coef_.kr * (2.0f * std::asin(half_chord));

  const float y_acc_q = kUp * s_n[2] - 1.0f;  // along q
  const float y_acc_e = s_n[kNorth];          // along east (x) q: (up x east) = north
  const float y_acc_n = -s_n[kEast];          // along north (x) q: (up x north) = -east

  f4 dq{0.0f, 0.0f, 0.0f, 0.0f};
  bool mag_used = false;
  if (use_mag) {
    float m_n[3];
    c.apply(m.data(), m_n);
    const float* v = s_n;
    const float up[3] = {0.0f, 0.0f, kUp};
    if (coef_.predicted_vertical) v = up;  // C_n^b(q^-) u_n, seen from the nav frame
    const float vm = v[0] * m_n[0] + v[1] * m_n[1] + v[2] * m_n[2];
    const float mp[3] = {m_n[0] - vm * v[0], m_n[1] - vm * v[1], m_n[2] - vm * v[2]};
    const float np2 = mp[0] * mp[0] + mp[1] * mp[1] + mp[2] * mp[2];
    const float mn2 = m_n[0] * m_n[0] + m_n[1] * m_n[1] + m_n[2] * m_n[2];
    if (np2 > kMinMagPerpRatio * kMinMagPerpRatio * mn2) {
      mag_used = true;
      const float inv_np = 1.0f / std::sqrt(np2);  // mb = mp / |mp|: measured horizontal north (nav)
      const float y_mag_q = mp[kNorth] * inv_np - 1.0f;
      const float y_mag_e = -kUp * mp[2] * inv_np;  // (north x east) = -up
      const float y_mag_u = mp[kEast] * inv_np;     // (north x up) = east, row up (x) q = kUp e3 (x) q
      const float wa = coef_.w_acc, wm = coef_.w_mag;
      const float r_shared = coef_.r_shared * u;
      axis_update<0>(p, dq, wa * y_acc_q + wm * y_mag_q, r_shared);
      axis_update<kEast + 1>(p, dq, wa * y_acc_e + wm * y_mag_e, r_shared);
      axis_update<kNorth + 1>(p, dq, y_acc_n, u);
      axis_update<3>(p, dq, kUp * y_mag_u, coef_.c_mag * u);
    } else {
      flags |= kFlagMagRejected;
    }
  }
  if (!mag_used) {
    axis_update<0>(p, dq, y_acc_q, u);
    axis_update<kEast + 1>(p, dq, y_acc_e, u);
    axis_update<kNorth + 1>(p, dq, y_acc_n, u);
  }
  g = dq + f4{1.0f, 0.0f, 0.0f, 0.0f};
}

void EstimatorKernel::normalise(Cols& p, f4& q, f4 g) noexcept {
  // q^+ = (g (x) q^-) / |.|
  const f4 qu = left_mul(g, q);
  q = qu * (1.0f / std::sqrt(dot4(qu, qu)));
  // P~^+ = D R(g*) P~ R(g*)^T D / |g|^2: rows 1..3 of R(g*) are (e_i (x) g)^T.
  const f4 m1 = axis_times<0>(g), m2 = axis_times<1>(g), m3 = axis_times<2>(g);
  const f4 n1 = mul(p, m1), n2 = mul(p, m2), n3 = mul(p, m3);
  const float s = 1.0f / dot4(g, g);
  const float a11 = s * dot4(m1, n1), a12 = s * dot4(m1, n2), a13 = s * dot4(m1, n3);
  const float a22 = s * dot4(m2, n2), a23 = s * dot4(m2, n3), a33 = s * dot4(m3, n3);
  p.c0 = f4{0.0f, 0.0f, 0.0f, 0.0f};
  p.c1 = f4{0.0f, a11, a12, a13};
  p.c2 = f4{0.0f, a12, a22, a23};
  p.c3 = f4{0.0f, a13, a23, a33};
}

M4 AttitudeEstimator::covariance() const noexcept {
  const Quat4& q = state_.q;
  M4 b;  // B(q) = [q, e1 (x) q, e2 (x) q, e3 (x) q]
  b.col(0) = q;
  b.col(1) = Quat4(-q[1], q[0], -q[3], q[2]);
  b.col(2) = Quat4(-q[2], q[3], q[0], -q[1]);
  b.col(3) = Quat4(-q[3], -q[2], q[1], q[0]);
  const M4 p = b * state_.p * b.transpose();
  const M4 pt = p.transpose();
  return 0.5f * (p + pt);
}

Output AttitudeEstimator::finish(std::uint32_t flags, const Vec3f& w_b, float dt, bool compensate,
                                 bool propagate) noexcept {
  State& st = state_;
  Output o;
  o.flags = flags;
  if (!st.initialised) return o;
  const f4 q = to_f4(st.q);
  const Dcm c(q);  // C_b^n(q_k^+)

  if (compensate) {
    float wn[3];  // omega^n_k = C_b^n(q_k^+) omega_k (Eq. 19)
    c.apply(w_b.data(), wn);
    if (propagate) {
      // (I + [a x]) Psi_k = (I - [c x]) Psi_{k-1}, a = dt/2 w^n_k, c = dt/2 w^n_{k-1}; c = 0 on the
      // first step (Psi_dot_0 = 0). Closed form: (I + [a x])^-1 b = (b - a x b + (a.b) a) / (1 + |a|^2).
      const float h = 0.5f * dt;
      const float a0 = h * wn[0], a1 = h * wn[1], a2 = h * wn[2];
      const float p0 = st.psi[0], p1 = st.psi[1], p2 = st.psi[2];
      float b0 = p0, b1 = p1, b2 = p2;
      if (st.have_wn_prev) {
        const float c0 = h * st.wn_prev[0], c1 = h * st.wn_prev[1], c2 = h * st.wn_prev[2];
        b0 -= c1 * p2 - c2 * p1;
        b1 -= c2 * p0 - c0 * p2;
        b2 -= c0 * p1 - c1 * p0;
      }
      // x / (1 + s) is evaluated as x - x s/(1 + s): rounding 1 + s (s ~ 1e-6) to float would bias
      // |Psi| by up to 6e-8 per step, i.e. 1e-3 over 1e5 steps; this way the invariant |Psi| holds
      // to float noise.
      const float ab = a0 * b0 + a1 * b1 + a2 * b2;
      const float s2 = a0 * a0 + a1 * a1 + a2 * a2;
      const float shrink = s2 / (1.0f + s2);
      const float x0 = b0 - (a1 * b2 - a2 * b1) + ab * a0;
      const float x1 = b1 - (a2 * b0 - a0 * b2) + ab * a1;
      const float x2 = b2 - (a0 * b1 - a1 * b0) + ab * a2;
      const float n0 = x0 - x0 * shrink, n1 = x1 - x1 * shrink, n2 = x2 - x2 * shrink;
      st.psi_int[0] += h * (n0 + p0);  // trapezoid
      st.psi_int[1] += h * (n1 + p1);
      st.psi_int[2] += h * (n2 + p2);
      st.psi = V3(n0, n1, n2);
    }
    st.wn_prev = V3(wn[0], wn[1], wn[2]);
    st.have_wn_prev = true;
  }

  f4 qe = q;
  if (coef_.ned) {
    // q_ENU = q_EN (x) q_NED, q_EN = [0, 1/sqrt2, 1/sqrt2, 0]
    constexpr float r2 = 0.70710678118654752f;
    qe = f4{-r2 * (q[1] + q[2]), r2 * (q[0] + q[3]), r2 * (q[0] - q[3]), r2 * (q[2] - q[1])};
  }
  if (qe[0] < 0.0f) qe = -qe;
  o.q = {qe[0], qe[1], qe[2], qe[3]};

  // ZYX Euler angles from C = Rz(yaw) Ry(pitch) Rx(roll) (METHOD.md section 6).
  const float sp = -c.m[2][0];
  o.euler_deg = {kRadToDeg * atan2_via_atan(c.m[2][1], c.m[2][2]),
                 kRadToDeg * std::asin(sp > 1.0f ? 1.0f : (sp < -1.0f ? -1.0f : sp)),
                 kRadToDeg * atan2_via_atan(c.m[1][0], c.m[0][0])};
  if (!coef_.compensate) {
    o.euler_comp_deg = o.euler_deg;
    return o;
  }
  o.psi_deg = to_arr(st.psi);
  o.psi_int_degs = to_arr(st.psi_int);
  const float pk[3] = {coef_.kp[0] * st.psi[0] + coef_.ki[0] * st.psi_int[0],
                       coef_.kp[1] * st.psi[1] + coef_.ki[1] * st.psi_int[1],
                       coef_.kp[2] * st.psi[2] + coef_.ki[2] * st.psi_int[2]};
  float eps[3] = {coef_.eps[0], coef_.eps[1], coef_.eps[2]};
  if (coef_.regulator == Regulator::Running) {
    ++st.p_count;
    const float inv_n = 1.0f / static_cast<float>(st.p_count);
    st.p_mean[0] += (pk[0] - st.p_mean[0]) * inv_n;
    st.p_mean[1] += (pk[1] - st.p_mean[1]) * inv_n;
    st.p_mean[2] += (pk[2] - st.p_mean[2]) * inv_n;
    eps[0] = -st.p_mean[0];
    eps[1] = -st.p_mean[1];
    eps[2] = -st.p_mean[2];
  }
  o.euler_comp_deg = {wrap_deg(o.euler_deg[0] - (pk[0] + eps[0])), o.euler_deg[1] - (pk[1] + eps[1]),
                      wrap_deg(o.euler_deg[2] - (pk[2] + eps[2]))};
  return o;
}

}  // namespace ahrs::core
