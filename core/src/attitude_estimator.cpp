// The paper's EKF + error compensator, per METHOD.md. See attitude_estimator.hpp.
#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/robust_estimator.hpp"
#include "ahrs/core/rotation.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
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

}  // namespace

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
  c.gyr_max2 = p.robust.gyr_max_rads * p.robust.gyr_max_rads;
  c.acc_max2 = p.robust.acc_max_ms2 * p.robust.acc_max_ms2;
  c.mag_max2 = p.robust.mag_max_uT * p.robust.mag_max_uT;
  c.init_window_s = p.ekf.init_window_s;
  c.predicted_vertical = p.ekf.vertical == Vertical::Predicted;
  c.compensate = p.kind == EstimatorKind::EkfComp;
  c.regulator = p.comp.regulator;
  c.kp = to_v3(p.comp.kp);
  c.ki = to_v3(p.comp.ki);
  c.eps = to_v3(p.comp.eps_deg);
  c.psi0 = Quat4(0.0f, p.comp.psi0_deg[0], p.comp.psi0_deg[1], p.comp.psi0_deg[2]);
  c.kp4 = Quat4(0.0f, c.kp[0], c.kp[1], c.kp[2]);
  c.ki4 = Quat4(0.0f, c.ki[0], c.ki[1], c.ki[2]);
  c.eps4 = Quat4(0.0f, c.eps[0], c.eps[1], c.eps[2]);
  // Innovation weights of the 4-row update (EstimatorKernel::update), lanes = rows:
  //   ENU [q, east, north, up]: acc [s_z - 1, s_y, -s_x, -], mag [mb_y - 1, -mb_z, -, mb_x]
  //   NED [q, north, east, up]: acc [-s_z - 1, -s_y, s_x, -], mag [mb_x - 1, -, mb_z, -mb_y]
  // shared rows weighted w_acc / w_mag, with variance r_shared U; the others U (acc), c U (mag).
  // Stored as y/2 and R/(4U) (axis_update; exact power-of-2 scalings).
  const float wa = c.w_acc, wm = c.w_mag;
  if (c.ned) {
    c.y_acc = 0.5f * Quat4(-wa, -1.0f, wa, 0.0f);
    c.y_mag = 0.5f * Quat4(wm, 0.0f, wm, -1.0f);
    c.y_acc1 = 0.5f * Quat4(-1.0f, -1.0f, 1.0f, 0.0f);
    c.r_mag = 0.25f * Quat4(c.r_shared, 1.0f, c.r_shared, c.c_mag);
  } else {
    c.y_acc = 0.5f * Quat4(wa, wa, -1.0f, 0.0f);
    c.y_mag = 0.5f * Quat4(wm, -wm, 0.0f, 1.0f);
    c.y_acc1 = 0.5f * Quat4(1.0f, 1.0f, -1.0f, 0.0f);
    c.r_mag = 0.25f * Quat4(c.r_shared, c.r_shared, 1.0f, c.c_mag);
  }
  c.y_off = 0.5f * Quat4(-(wa + wm), 0.0f, 0.0f, 0.0f);
  coef_ = c;
  reset();
}

void AttitudeEstimator::reset() noexcept {
  state_ = State{};
  stalled_ = false;
  gyro_invalid_s_ = 0.0f;
  mag_dead_ = false;
  carry_ = {0.0f, 0.0f, 0.0f};
  gyro_bias_.configure(params_.gyro_bias);
  state_resets_ = 0;
}

// The start-up gyro bias stage (StartupGyroBias, gyro_bias.cpp) and the carried bias in front of
// the paper's filter (step_ekf). Gyro or accel samples outside the chip's range (or non-finite) do
// not feed the window (the filter flags them); the current bias is still subtracted.

Output AttitudeEstimator::step(const Sample& s) noexcept {
  // A stall: a gap longer than dt_max_s (the loop stopped while the chip kept sampling). The
  // rotation over it is unknown: the attitude starts again from TRIAD on this sample; the gyro bias
  // found before the gap is carried (reinitialise()). kFlagStall until the attitude is back.
  if (state_.initialised && s.dt_s > coef_.dt_max_s) [[unlikely]] {
    reinitialise();
    stalled_ = true;
    Output o = step_corrected(s);
    o.flags |= kFlagStall | kFlagDtClamped;
    stalled_ = !state_.initialised;
    return o;
  }
  if (!stalled_) [[likely]] {
    Output o = step_corrected(s);
    if ((o.flags & kFlagGyroInvalid) != 0u || gyro_invalid_s_ > 0.0f) [[unlikely]]
      after_invalid_gyro(s, o);
    return o;
  }
  Output o = step_corrected(s);
  o.flags |= kFlagStall;
  stalled_ = !state_.initialised;
  return o;
}

// A stretch of invalid (saturated, absurd) gyro samples: the rotation over it is unknown, as over a
// gap. When the gyro is valid again after more than dt_max_s of it, the attitude starts again from
// the next sample (TRIAD; the bias carried) and this one is flagged kFlagStall, like a stall.
void AttitudeEstimator::after_invalid_gyro(const Sample& s, Output& o) noexcept {
  if ((o.flags & kFlagGyroInvalid) != 0u) {
    if (s.dt_s > 0.0f && s.dt_s <= coef_.dt_max_s) gyro_invalid_s_ += s.dt_s;
    return;
  }
  const bool lost = gyro_invalid_s_ > coef_.dt_max_s;
  gyro_invalid_s_ = 0.0f;
  if (lost && state_.initialised) {
    reinitialise();
    stalled_ = true;
    o.flags |= kFlagStall;
  }
}

Output AttitudeEstimator::step_corrected(const Sample& s) noexcept {
  const bool carried = (carry_[0] != 0.0f) | (carry_[1] != 0.0f) | (carry_[2] != 0.0f);
  if (params_.gyro_bias.window_s <= 0.0f && !carried) return step_ekf(s);
  Sample c = s;
  c.gyr_rads = {s.gyr_rads[0] - carry_[0], s.gyr_rads[1] - carry_[1], s.gyr_rads[2] - carry_[2]};
  Vec3f b = gyro_bias_.bias();
  if (gyro_bias_.window_open()) {
    // Only samples the filter accepts feed the window (range checks as in step_ekf; false for NaN).
    const Vec3f& w = c.gyr_rads;
    const Vec3f& a = s.acc_ms2;
    const bool usable = s.gyr_valid && s.acc_valid &&
                        w[0] * w[0] + w[1] * w[1] + w[2] * w[2] <= coef_.gyr_max2 &&
                        a[0] * a[0] + a[1] * a[1] + a[2] * a[2] <= coef_.acc_max2 && std::isfinite(s.dt_s);
    if (usable) b = gyro_bias_.update(c.gyr_rads, s.acc_ms2, s.dt_s);
  }
  c.gyr_rads = {c.gyr_rads[0] - b[0], c.gyr_rads[1] - b[1], c.gyr_rads[2] - b[2]};
  Output o = step_ekf(c);
  o.gyro_bias_rads = {carry_[0] + b[0], carry_[1] + b[1], carry_[2] + b[2]};
  return o;
}

Vec3f AttitudeEstimator::gyro_bias() const noexcept {
  const Vec3f& b = gyro_bias_.bias();
  return {carry_[0] + b[0], carry_[1] + b[1], carry_[2] + b[2]};
}

void AttitudeEstimator::reinitialise() noexcept {
  const Vec3f b = gyro_bias();
  const std::uint32_t n = state_resets_;
  reset();
  carry_ = b;
  state_resets_ = n;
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
  if (st.window_s < coef_.init_window_s) return finish(flags, nullptr, false, false);
  Quat4 q0;
  bool ok = triad(st.acc_sum, st.mag_sum, coef_.up_n, coef_.north_n, q0);
  if (!ok && mag_dead_) {
    // 6-axis: the inclination from the accelerometer, the heading arbitrary (kFlagNoHeading): a
    // body axis not parallel to f stands in for the field.
    const V3 f = st.acc_sum;
    const V3 ref = std::fabs(f[0]) < 0.9f * f.norm() ? V3(1.0f, 0.0f, 0.0f) : V3(0.0f, 1.0f, 0.0f);
    ok = triad(f, ref, coef_.up_n, coef_.north_n, q0);
  }
  if (!ok) {
    // Nothing usable yet (no valid accel/mag, or parallel): start the window again.
    st.acc_sum.setZero();
    st.mag_sum.setZero();
    st.window_s = 0.0f;
    return finish(flags, nullptr, false, false);
  }
  st.initialised = true;
  st.q = q0;
  // P0 = sigma0^2/4 Xi Xi^T = p0 (I - q0 q0^T): in the basis B(q0) that is p0 diag(0, 1, 1, 1).
  st.p = M4::Zero();
  st.p.diagonal() << 0.0f, coef_.p0_scale, coef_.p0_scale, coef_.p0_scale;
  st.psi = coef_.psi0;
  st.psi_int.setZero();
  st.wn_prev.setZero();  // Psi_dot_0 = 0
  st.p_mean.setZero();
  st.p_count = 0;
  return finish(flags & ~static_cast<std::uint32_t>(kFlagInitialising), nullptr, false, false);
}

namespace {

// The hot path works on 4-float vectors (GCC/Clang vector extension: SSE on x86-64, NEON on
// aarch64, scalar code where the target has no vector unit). P is held as its four columns;
// nav-frame 3-vectors are held as [0, x, y, z] (a quaternion's vector part).
using v4::bc;
using v4::f4;
using v4::i4;
using v4::load4;
using v4::load_sample;
using v4::shuf;
using v4::shuf2;

struct Cols {
  f4 c0, c1, c2, c3;
};

// Lane 0 := +0 by a bit mask (exact, also for NaN/inf in lane 0).
inline f4 zero_lane0(f4 v) noexcept { return reinterpret_cast<f4>(reinterpret_cast<i4>(v) & i4{0, -1, -1, -1}); }
inline f4 to_f4(const Quat4& q) noexcept { return load4(q.data()); }
inline void store4(f4 v, Quat4& q) noexcept { std::memcpy(q.data(), &v, sizeof v); }
inline float hsum(f4 v) noexcept {
  const f4 t = v + shuf<2, 3, 0, 1>(v);
  return t[0] + t[1];
}
inline float dot4(f4 a, f4 b) noexcept { return hsum(a * b); }
// [sum a, sum b, sum a, sum b]
inline f4 hsum2(f4 a, f4 b) noexcept {
  const f4 t = shuf2<0, 4, 1, 5>(a, b) + shuf2<2, 6, 3, 7>(a, b);
  return t + shuf<2, 3, 0, 1>(t);
}
// [sum a, sum b, sum c, sum d]
inline f4 hsum4(f4 a, f4 b, f4 c, f4 d) noexcept {
  const f4 ab = shuf2<0, 4, 1, 5>(a, b) + shuf2<2, 6, 3, 7>(a, b);
  const f4 cd = shuf2<0, 4, 1, 5>(c, d) + shuf2<2, 6, 3, 7>(c, d);
  return shuf2<0, 1, 4, 5>(ab, cd) + shuf2<2, 3, 6, 7>(ab, cd);
}
inline Cols load(const M4& m) noexcept {
  Cols c;
  std::memcpy(&c, m.data(), sizeof c);
  return c;
}
inline void store(const Cols& c, M4& m) noexcept { std::memcpy(m.data(), &c, sizeof c); }

// e_i (x) q for the nav axis i (0, 1, 2): the direction of a small nav-frame rotation about e_i.
// A lane permutation and a sign pattern (multiplying by +-1 is exact).
template <int I>
f4 axis_times(f4 q) noexcept {
  if constexpr (I == 0) return shuf<1, 0, 3, 2>(q) * f4{-1.0f, 1.0f, -1.0f, 1.0f};
  if constexpr (I == 1) return shuf<2, 3, 0, 1>(q) * f4{-1.0f, 1.0f, 1.0f, -1.0f};
  return shuf<3, 2, 1, 0>(q) * f4{-1.0f, -1.0f, 1.0f, 1.0f};
}

// g (x) q for quaternions g, q.
inline f4 quat_mul4(f4 g, f4 q) noexcept {
  return q * bc<0>(g) + axis_times<0>(q) * bc<1>(g) + axis_times<1>(q) * bc<2>(g) + axis_times<2>(q) * bc<3>(g);
}

// a x b of [0, a] and [0, b] (lane 0 stays 0 for finite input).
inline f4 cross3(f4 a, f4 b) noexcept {
  return shuf<0, 2, 3, 1>(a) * shuf<0, 3, 1, 2>(b) - shuf<0, 3, 1, 2>(a) * shuf<0, 2, 3, 1>(b);
}

// v^n = C_b^n(q) v^b for a unit q and v = [0, v^b]: v + w t + u x t with t = 2 u x v.
struct Rotation {
  f4 w, u_yzx, u_zxy;  // the shuffles of q used by u x (.)
  explicit Rotation(f4 q) noexcept : w(bc<0>(q)), u_yzx(shuf<0, 2, 3, 1>(q)), u_zxy(shuf<0, 3, 1, 2>(q)) {}
  f4 cross_u(f4 v) const noexcept { return u_yzx * shuf<0, 3, 1, 2>(v) - u_zxy * shuf<0, 2, 3, 1>(v); }
  f4 apply(f4 v) const noexcept {
    const f4 t = cross_u(v + v);
    return v + w * t + cross_u(t);
  }
};

// One scalar measurement in the basis B(q^-) (see EstimatorKernel): the row is 2 e_I^T, lane I of
// yh half the innovation at q^-, lane I of rq a quarter of its variance; dq the correction so far
// (in the same basis). With S = 4 P_II + r = 4 (P_II + r/4), k2 = 2K = pb / (P_II + r/4) and
// K (y - 2 dq_I) = k2 (y/2 - dq_I): the textbook numbers bit for bit (the factors are powers of 2).
template <int I>
inline void axis_update(Cols& p, f4& dq, f4 yh, f4 rq) noexcept {
  const f4 pb = I == 0 ? p.c0 : (I == 1 ? p.c1 : (I == 2 ? p.c2 : p.c3));  // P e_I
  const f4 k2 = pb * (f4{1.0f, 1.0f, 1.0f, 1.0f} / bc<I>(pb + rq));         // 2K = 2 P H^T / S
  dq += k2 * bc<I>(yh - dq);  // innovation re-linearised at q^-: same as the batch update
  p.c0 -= k2 * bc<0>(pb);     // P -= K (H P) = 2K pb^T
  p.c1 -= k2 * bc<1>(pb);
  p.c2 -= k2 * bc<2>(pb);
  p.c3 -= k2 * bc<3>(pb);
}

constexpr i4 kSignBit = {static_cast<int>(0x80000000u), static_cast<int>(0x80000000u), static_cast<int>(0x80000000u),
                         static_cast<int>(0x80000000u)};
constexpr i4 kLane[4] = {{-1, 0, 0, 0}, {0, -1, 0, 0}, {0, 0, -1, 0}, {0, 0, 0, -1}};
inline f4 only_lane(f4 v, int i) noexcept { return reinterpret_cast<f4>(reinterpret_cast<i4>(v) & kLane[i]); }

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
//    the symmetrisation P <- (P + P^T)/2). So between steps P~ has a zero row and column 0.
// host_tests/core checks the result against a plain double transcription of METHOD.md.
struct EstimatorKernel {
  using Coef = AttitudeEstimator::Coefficients;
  static void predict(const Coef& coef, Cols& p, f4& q, f4 w, float dt) noexcept;
  template <bool Ned>
  static void update(const Coef& coef, Cols& p, f4& dq, f4 q, f4 f, float f2, f4 m, float m2, bool use_mag,
                     std::uint32_t& flags) noexcept;
  // Returns false when the result is broken (see the .cpp).
  static bool normalise(Cols& p, f4& q, f4 dq) noexcept;
};

Output AttitudeEstimator::step_ekf(const Sample& s) noexcept {
  // Range checks against what the chip can report (RobustParams' limits: its largest full scales
  // + 15 %). A NaN or infinite square sum compares false, so they reject non-finite values too;
  // a finite but absurd value would otherwise overflow the prediction or the update. One
  // finiteness test for dt and gyro (x - x is 0 for finite x, NaN otherwise), per vector only
  // when it fails.
  const v4::SampleVectors sv = load_sample(s);
  const f4 dw = sv.dw, f = sv.f, m = sv.m;  // [dt, w], [0, acc], [0, mag]
  const f4 w = zero_lane0(dw);
  const f4 sums = hsum4(sv.zero_if_finite, f * f, m * m, w * w);
  const float f2 = sums[1], m2 = sums[2];
  bool gyr_fin = true;
  if (!(sums[0] == 0.0f)) gyr_fin = finite3(s.gyr_rads) && std::isfinite(s.dt_s);
  // The sensor's own verdict (a saturated axis: Sample::gyr_valid / acc_valid) rejects them too.
  const bool gyr_ok = s.gyr_valid && gyr_fin && sums[3] <= coef_.gyr_max2;
  const bool acc_ok = s.acc_valid && f2 > kMinAccNorm * kMinAccNorm && f2 <= coef_.acc_max2;
  const bool mag_ok = s.mag_fresh && m2 > 0.0f && m2 <= coef_.mag_max2;
  // A magnetometer that reads exactly 0, 0, 0 (a real AK8963 always has noise: dead, not
  // connected, a recording without one): 6-axis, no heading, until it reads a field again.
  if (s.mag_fresh) mag_dead_ = s.mag_uT[0] == 0.0f && s.mag_uT[1] == 0.0f && s.mag_uT[2] == 0.0f;
  if (!state_.initialised) {
    Output o = init_step(s, acc_ok, mag_ok);
    if (mag_dead_) o.flags |= kFlagNoHeading;
    return o;
  }

  std::uint32_t flags = mag_dead_ ? static_cast<std::uint32_t>(kFlagNoHeading) : 0u;
  const bool dt_ok = s.dt_s > 0.0f && s.dt_s <= coef_.dt_max_s;
  const bool propagate = gyr_ok && dt_ok;
  if (!gyr_ok) flags |= kFlagGyroInvalid;
  else if (!dt_ok) flags |= kFlagDtClamped;
  if (!s.mag_fresh) flags |= kFlagMagStale;
  else if (!mag_ok) flags |= kFlagMagRejected;
  if (!acc_ok) flags |= kFlagAccRejected;

  if (propagate || acc_ok) {
    Cols p = load(state_.p);
    f4 q = to_f4(state_.q);
    if (propagate) EstimatorKernel::predict(coef_, p, q, w, s.dt_s);
    f4 dq{0.0f, 0.0f, 0.0f, 0.0f};
    if (acc_ok) {
      if (coef_.ned) {
        EstimatorKernel::update<true>(coef_, p, dq, q, f, f2, m, m2, mag_ok, flags);
      } else {
        EstimatorKernel::update<false>(coef_, p, dq, q, f, f2, m, m2, mag_ok, flags);
      }
    }
    if (!EstimatorKernel::normalise(p, q, dq)) [[unlikely]]
      return state_reset(flags);
    store(p, state_.p);
    store4(q, state_.q);
  }
  return finish(flags, &s, coef_.compensate && gyr_ok, propagate);
}

Output AttitudeEstimator::state_reset(std::uint32_t flags) noexcept {
  // Back to TRIAD from the next sample; the gyro bias (start-up stage, carried) is kept.
  state_ = State{};
  ++state_resets_;
  Output o;  // identity, as while initialising
  o.flags = flags | kFlagStateReset | kFlagInitialising;
  o.gyro_bias_rads = gyro_bias();
  return o;
}

// w = [0, omega] [rad/s].
void EstimatorKernel::predict(const Coef& coef_, Cols& p, f4& q, f4 w, float dt) noexcept {
  const float h = 0.5f * dt;
  float c = 1.0f, sc = 1.0f;
  const float a2 = h * h * dot4(w, w);  // (theta/2)^2, theta = |w| dt
  if (a2 < 0.0625f) {
    // cos_sinc_sq's series (rotation_eigen.hpp), cos in lane 0 and sinc in lane 1 at once
    const f4 a2v{a2, a2, a2, a2};
    const f4 cs = f4{1.0f, 1.0f, 1.0f, 1.0f} -
                  a2v * (f4{0.5f, 1.0f / 6.0f, 0.0f, 0.0f} -
                         a2v * (f4{1.0f / 24.0f, 1.0f / 120.0f, 0.0f, 0.0f} - a2v * f4{1.0f / 720.0f, 1.0f / 5040.0f, 0.0f, 0.0f}));
    c = cs[0];
    sc = cs[1];
  } else {
    cos_sinc_sq(a2, c, sc);
  }
  const float k = h * sc;
  const f4 wn = Rotation(q).apply(w);  // C_b^n(q^+) w
  // q^- = q^+ (x) delta = F_k q^+
  f4 delta = w * k;
  delta[0] = c;
  q = quat_mul4(q, delta);
  // P~^- = P~^+ + s (I - v v^T); P~^+ has a zero row and column 0.
  const float sq = coef_.q_scale * dt * dt;
  f4 v = wn * -k;
  v[0] = c;
  const f4 sv = v * sq;
  const f4 sqv{sq, sq, sq, sq};
  p.c0 = only_lane(sqv, 0) - sv * bc<0>(v);
  p.c1 += only_lane(sqv, 1) - sv * bc<1>(v);
  p.c2 += only_lane(sqv, 2) - sv * bc<2>(v);
  p.c3 += only_lane(sqv, 3) - sv * bc<3>(v);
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
// 2 e_i^T. A row -e_i (NED up = -e3) is the row e_i with the innovation negated. The innovations and
// variances of the four rows are formed lane-wise (row I in lane I) with the weights of configure();
// the sequential order of scalar updates with H frozen at q^- does not change the result.
template <bool Ned>
void EstimatorKernel::update(const Coef& coef_, Cols& p, f4& dq, f4 q, f4 f, float f2, f4 m, float m2,
                             bool use_mag, std::uint32_t& flags) noexcept {
  constexpr float kUp = Ned ? -1.0f : 1.0f;  // up = kUp e3
  const Rotation rot(q);                     // C_b^n(q^-)
  const f4 s_n = rot.apply(f) * (1.0f / std::sqrt(f2));  // s_k in the nav frame
  const float sx = s_n[1], sy = s_n[2], sz = s_n[3];
  // alpha = arccos(s . C_n^b u_n) = atan2(|s_n x u_n|, s_n . u_n): the same angle in [0, pi] (no
  // clamp needed), well conditioned near 0 and pi, and no libm call (atan2_fast). U = Kc + Kr alpha.
  const float u = coef_.kc + coef_.kr * atan2_fast(std::sqrt(sx * sx + sy * sy), kUp * sz);
  const f4 s_rev = shuf<3, 2, 1, 0>(s_n);  // [s_z, s_y, s_x, 0]
  if (use_mag) {
    const f4 m_n = rot.apply(m);
    // m_perp = m - (v.m) v with v = s_k (measured vertical) or C_n^b u_n (predicted: up in nav)
    const f4 mp = coef_.predicted_vertical ? reinterpret_cast<f4>(reinterpret_cast<i4>(m_n) & i4{-1, -1, -1, 0})
                                           : m_n - s_n * dot4(s_n, m_n);
    const float np2 = dot4(mp, mp);
    if (np2 > kMinMagPerpRatio * kMinMagPerpRatio * m2) {  // |C m| = |m|
      const f4 mb = mp * (1.0f / std::sqrt(np2));  // measured horizontal north (nav)
      // ENU rows [q, east, north, up] = lanes [0, 1, 2, 3]: mag [mb_y - 1, -mb_z, -, mb_x];
      // NED rows [q, north, east, up]: mag [mb_x - 1, -, mb_z, -mb_y].
      const f4 mb_sh = Ned ? shuf<1, 0, 3, 2>(mb) : shuf<2, 3, 0, 1>(mb);
      const f4 y = s_rev * to_f4(coef_.y_acc) + mb_sh * to_f4(coef_.y_mag) + to_f4(coef_.y_off);  // y/2
      const f4 r = to_f4(coef_.r_mag) * u;                                                          // R/4
      axis_update<0>(p, dq, y, r);
      axis_update<1>(p, dq, y, r);
      axis_update<2>(p, dq, y, r);
      axis_update<3>(p, dq, y, r);
      return;
    }
    flags |= kFlagMagRejected;
  }
  // accelerometer rows only: [q, 1, 2] (the rotation about up is not observed)
  const f4 y = s_rev * to_f4(coef_.y_acc1) + f4{-0.5f, 0.0f, 0.0f, 0.0f};  // y/2
  const float uq = 0.25f * u;                                                // R/4
  const f4 r{uq, uq, uq, uq};
  axis_update<0>(p, dq, y, r);
  axis_update<1>(p, dq, y, r);
  axis_update<2>(p, dq, y, r);
}

// The state check of every step, from the numbers normalise() has at hand: |qu|^2 a positive
// normal number (then q = qu / |qu| is finite and unit to rounding), the 6 distinct entries of P~
// finite (P~ is symmetric by construction: it is written from them) and its diagonal positive.
bool EstimatorKernel::normalise(Cols& p, f4& q, f4 dq) noexcept {
  const f4 g = dq + f4{1.0f, 0.0f, 0.0f, 0.0f};
  // q^+ = (g (x) q^-) / |.|
  const f4 qu = quat_mul4(g, q);
  const f4 n2s = hsum2(qu * qu, g * g);  // [|qu|^2, |g|^2, ...]
  q = qu * (1.0f / std::sqrt(n2s[0]));
  // P~^+ = D R(g*) P~ R(g*)^T D / |g|^2: rows 1..3 of R(g*) are m_i = (e_i (x) g)^T,
  // m1 = [-x, w, -z, y], m2 = [-y, z, w, -x], m3 = [-z, -y, x, w]; n_j = P m_j, a_ij = m_i . n_j.
  const f4 gw = bc<0>(g), gx = bc<1>(g), gy = bc<2>(g), gz = bc<3>(g);
  const f4 n1 = (p.c1 * gw - p.c0 * gx) + (p.c3 * gy - p.c2 * gz);
  const f4 n2 = (p.c2 * gw - p.c0 * gy) + (p.c1 * gz - p.c3 * gx);
  const f4 n3 = (p.c3 * gw - p.c0 * gz) + (p.c2 * gx - p.c1 * gy);
  const f4 m1 = axis_times<0>(g), m2 = axis_times<1>(g), m3 = axis_times<2>(g);
  const float s = 1.0f / n2s[1];
  const f4 a4 = hsum4(m1 * n1, m1 * n2, m1 * n3, m2 * n2) * s;  // [a11, a12, a13, a22]
  const f4 e = m2 * n3, f = m3 * n3;
  const f4 ef = shuf2<0, 4, 1, 5>(e, f) + shuf2<2, 6, 3, 7>(e, f);
  const f4 a2 = (ef + shuf<2, 3, 0, 1>(ef)) * s;  // [a23, a33, a23, a33]
  p.c0 = f4{0.0f, 0.0f, 0.0f, 0.0f};
  p.c1 = zero_lane0(shuf<0, 0, 1, 2>(a4));                        // [0, a11, a12, a13]
  p.c2 = zero_lane0(shuf2<1, 1, 3, 4>(a4, a2));                   // [0, a12, a22, a23]
  p.c3 = zero_lane0(shuf2<2, 2, 4, 5>(a4, a2));                   // [0, a13, a23, a33]
  const f4 all = a4 + a2;
  const float qn2 = n2s[0];
  const float diag_min = std::min(std::min(a4[0], a4[3]), a2[1]);  // a11, a22, a33
  return hsum(all - all) == 0.0f && diag_min > 0.0f && qn2 > 1e-30f && qn2 < 1e30f;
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

Output AttitudeEstimator::finish(std::uint32_t flags, const Sample* smp, bool compensate, bool propagate) noexcept {
  State& st = state_;
  Output o;
  o.flags = flags;
  if (!st.initialised) return o;
  const f4 q = to_f4(st.q);
  f4 psi = to_f4(st.psi), psi_int = to_f4(st.psi_int);

  if (compensate) {
    const f4 wn = Rotation(q).apply(zero_lane0(load_sample(*smp).dw));  // omega^n_k = C_b^n(q_k^+) omega_k (Eq. 19)
    if (propagate) {
      // (I + [a x]) Psi_k = (I - [c x]) Psi_{k-1}, a = dt/2 w^n_k, c = dt/2 w^n_{k-1}; c = 0 on the
      // first step (Psi_dot_0 = 0: wn_prev is 0 after init). Closed form:
      // (I + [a x])^-1 b = (b - a x b + (a.b) a) / (1 + |a|^2).
      const float h = 0.5f * smp->dt_s;
      const f4 a = wn * h;
      const f4 b = psi - cross3(to_f4(st.wn_prev) * h, psi);
      // x / (1 + s) is evaluated as x - x s/(1 + s): rounding 1 + s (s ~ 1e-6) to float would bias
      // |Psi| by up to 6e-8 per step, i.e. 1e-3 over 1e5 steps; this way the invariant |Psi| holds
      // to float noise.
      const f4 dots = hsum2(a * a, a * b);  // [|a|^2, a.b, ...]
      const float s2 = dots[0];
      const float shrink = s2 / (1.0f + s2);
      const f4 x = (b - cross3(a, b)) + a * dots[1];
      const f4 n = x - x * shrink;
      psi_int += (n + psi) * h;  // trapezoid
      psi = n;
      store4(psi, st.psi);
      store4(psi_int, st.psi_int);
    }
    store4(wn, st.wn_prev);
  }

  // body -> ENU (rotation.hpp's enu_from_ned), w >= 0: quat_positive done on the lanes (the sign
  // bit of w moved out of all four, so w = -0 becomes +0 as in quat_positive).
  f4 qe = q;
  if (coef_.ned) {
    Quatf qn;
    std::memcpy(qn.data(), &q, sizeof qn);
    qe = load4(enu_from_ned(qn).data());
  }
  const f4 sign_w = bc<0>(v4::from_bits(v4::bits(qe) & kSignBit));
  qe = v4::from_bits(v4::bits(qe) ^ v4::bits(sign_w));
  std::memcpy(o.q.data(), &qe, sizeof qe);

  // ZYX Euler angles (rotation.hpp's v4::euler_zyx_rad), of the nav-frame q.
  const f4 rpy = v4::euler_zyx_rad(q) * kRadToDeg;
  const float roll = rpy[0], pitch = rpy[1], yaw = rpy[2];
  o.euler_deg = {roll, pitch, yaw};
  if (!coef_.compensate) {
    o.euler_comp_deg = o.euler_deg;
    return o;
  }
  std::memcpy(o.psi_deg.data(), st.psi.data() + 1, sizeof o.psi_deg);
  std::memcpy(o.psi_int_degs.data(), st.psi_int.data() + 1, sizeof o.psi_int_degs);
  const f4 pk = to_f4(coef_.kp4) * psi + to_f4(coef_.ki4) * psi_int;  // [0, p_k]
  f4 eps = to_f4(coef_.eps4);
  if (coef_.regulator == Regulator::Running) {
    ++st.p_count;
    const float inv_n = 1.0f / static_cast<float>(st.p_count);
    const f4 mean = to_f4(st.p_mean) + (pk - to_f4(st.p_mean)) * inv_n;
    store4(mean, st.p_mean);
    eps = -mean;
  }
  const f4 corr = pk + eps;
  f4 comp = rpy - shuf<1, 2, 3, 0>(corr);  // [roll, pitch, yaw, -] - (p + eps)
  const f4 abs_comp = v4::from_bits(v4::bits(comp) & ~kSignBit);
  if (!(std::max(abs_comp[0], abs_comp[2]) < 180.0f)) {  // roll or yaw outside (-180, 180)
    comp[0] = wrap_deg(comp[0]);
    comp[2] = wrap_deg(comp[2]);
  }
  std::memcpy(o.euler_comp_deg.data(), &comp, sizeof o.euler_comp_deg);
  return o;
}

}  // namespace ahrs::core
