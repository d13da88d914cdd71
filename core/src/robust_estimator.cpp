// RobustEstimator: see robust_estimator.hpp for the design.
#include "ahrs/core/robust_estimator.hpp"

#include <cmath>
#include <cstring>

#include "ahrs/core/quaternion.hpp"
#include "ahrs/core/vec4.hpp"

namespace ahrs::core {

namespace {

constexpr float kMinAccNorm2 = 1e-6f;  // |f|^2 below this: no direction [m^2/s^4]
constexpr float kMinMagNorm2 = 1e-6f;  // |m|^2 below this: no field [uT^2]

bool finite3(const Vec3f& v) noexcept {
  const float z = (v[0] - v[0]) + (v[1] - v[1]) + (v[2] - v[2]);
  return z == 0.0f;
}

// v' = q v q* for unit q = [w, x, y, z]: v + w t + u x t with t = 2 u x v.
inline void rotate(const float q[4], const float v[3], float out[3]) noexcept {
  const float tx = 2.0f * (q[2] * v[2] - q[3] * v[1]);
  const float ty = 2.0f * (q[3] * v[0] - q[1] * v[2]);
  const float tz = 2.0f * (q[1] * v[1] - q[2] * v[0]);
  out[0] = v[0] + q[0] * tx + (q[2] * tz - q[3] * ty);
  out[1] = v[1] + q[0] * ty + (q[3] * tx - q[1] * tz);
  out[2] = v[2] + q[0] * tz + (q[1] * ty - q[2] * tx);
}

// a (x) b, Hamilton.
inline void qmul(const float a[4], const float b[4], float out[4]) noexcept {
  const float w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
  const float x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
  const float y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
  const float z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
  out[0] = w;
  out[1] = x;
  out[2] = y;
  out[3] = z;
}

inline void normalise4(float q[4]) noexcept {
  const float inv = 1.0f / std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  q[0] *= inv;
  q[1] *= inv;
  q[2] *= inv;
  q[3] *= inv;
}

// The quaternion about the vertical (w, z) turned by angle a (rad): (w, z) <- R_z(a) (w, z).
inline void turn_heading(float qh[2], float a) noexcept {
  float c = 1.0f, sinc = 1.0f;
  cos_sinc_sq(0.25f * a * a, c, sinc);
  const float s = 0.5f * a * sinc;
  const float w = c * qh[0] - s * qh[1];
  const float z = c * qh[1] + s * qh[0];
  const float inv = 1.0f / std::sqrt(w * w + z * z);
  qh[0] = w * inv;
  qh[1] = z * inv;
}

inline float gain_of(float dt, float tau) noexcept { return 1.0f - std::exp(-dt / tau); }

inline float clampf(float x, float lim) noexcept { return x > lim ? lim : (x < -lim ? -lim : x); }

bool pos(float x) noexcept { return std::isfinite(x) && x > 0.0f; }
bool nonneg(float x) noexcept { return std::isfinite(x) && x >= 0.0f; }

}  // namespace

std::string_view validate_robust_params(const RobustParams& p) noexcept {
  if (!pos(p.tau_acc_s)) return "robust.tau_acc_s must be a finite number > 0 [s]";
  if (!pos(p.acc_lp_zeta) || p.acc_lp_zeta > 10.0f) return "robust.acc_lp_zeta must be in (0, 10] [-]";
  if (!pos(p.tau_mag_s)) return "robust.tau_mag_s must be a finite number > 0 [s]";
  if (!pos(p.dt_max_s)) return "robust.dt_max_s must be a finite number > 0 [s]";
  if (!pos(p.rest_tau_s)) return "robust.rest_tau_s must be a finite number > 0 [s]";
  if (!pos(p.rest_gyr_rads)) return "robust.rest_gyr_rads must be a finite number > 0 [rad/s]";
  if (!pos(p.rest_acc_ms2)) return "robust.rest_acc_ms2 must be a finite number > 0 [m/s^2]";
  if (!nonneg(p.rest_min_s)) return "robust.rest_min_s must be a finite number >= 0 [s]";
  if (!pos(p.bias_sigma0_rads) || p.bias_sigma0_rads > 1.0f) return "robust.bias_sigma0_rads must be in (0, 1] [rad/s]";
  if (!pos(p.bias_sigma_rest_rads) || p.bias_sigma_rest_rads > 1.0f) return "robust.bias_sigma_rest_rads must be in (0, 1] [rad/s]";
  if (!pos(p.bias_sigma_motion_rads) || p.bias_sigma_motion_rads > 1.0f) return "robust.bias_sigma_motion_rads must be in (0, 1] [rad/s]";
  if (!pos(p.bias_forget_s)) return "robust.bias_forget_s must be a finite number > 0 [s]";
  if (!pos(p.bias_limit_rads) || p.bias_limit_rads > 1.0f) return "robust.bias_limit_rads must be in (0, 1] [rad/s]";
  if (!finite3(p.bias_seed_rads)) return "robust.bias_seed_rads must be finite [rad/s]";
  for (float b : p.bias_seed_rads)
    if (std::fabs(b) > p.bias_limit_rads) return "robust.bias_seed_rads must lie within +-bias_limit_rads [rad/s]";
  if (!pos(p.mag_norm_th) || p.mag_norm_th >= 1.0f) return "robust.mag_norm_th must be in (0, 1) [-]";
  if (!pos(p.mag_dip_th_deg) || p.mag_dip_th_deg > 90.0f) return "robust.mag_dip_th_deg must be in (0, 90] [deg]";
  if (!pos(p.mag_ref_tau_s)) return "robust.mag_ref_tau_s must be a finite number > 0 [s]";
  if (!nonneg(p.mag_undisturbed_s)) return "robust.mag_undisturbed_s must be a finite number >= 0 [s]";
  if (!nonneg(p.mag_reject_max_s)) return "robust.mag_reject_max_s must be a finite number >= 0 [s]";
  if (!nonneg(p.mag_reject_gain) || p.mag_reject_gain > 1.0f) return "robust.mag_reject_gain must be in [0, 1] [-]";
  if (!nonneg(p.mag_new_field_s)) return "robust.mag_new_field_s must be a finite number >= 0 [s]";
  if (!nonneg(p.mag_new_field_first_s)) return "robust.mag_new_field_first_s must be a finite number >= 0 [s]";
  if (!nonneg(p.mag_new_field_rate_rads)) return "robust.mag_new_field_rate_rads must be a finite number >= 0 [rad/s]";
  if (!pos(p.mag_offset_tau_s)) return "robust.mag_offset_tau_s must be a finite number > 0 [s]";
  if (!nonneg(p.mag_offset_min_uT)) return "robust.mag_offset_min_uT must be a finite number >= 0 [uT]";
  return "";
}

void RobustEstimator::configure(const EstimatorParams& params) noexcept {
  params_ = params;
  c_ = Coefficients{};
  reset();
}

void RobustEstimator::set_rate(float dt) noexcept {
  const RobustParams& p = params_.robust;
  c_.dt = dt;
  c_.k_acc = gain_of(dt, p.tau_acc_s);
  const float wdt = dt / p.tau_acc_s;  // natural frequency 1 / tau_acc_s
  c_.lp_a = wdt * wdt;
  c_.lp_b = 2.0f * p.acc_lp_zeta * wdt;
  c_.k_rest = gain_of(dt, p.rest_tau_s);
  c_.p_walk = p.bias_sigma0_rads * p.bias_sigma0_rads * dt / p.bias_forget_s;
  c_.r_rest = p.bias_sigma_rest_rads * p.bias_sigma_rest_rads * (p.rest_tau_s / dt);
  c_.r_motion = p.bias_sigma_motion_rads * p.bias_sigma_motion_rads * (p.tau_acc_s / dt);
}

void RobustEstimator::reset() noexcept {
  st_ = State{};
  const RobustParams& p = params_.robust;
  st_.p_bias = p.bias_sigma0_rads * p.bias_sigma0_rads;
  seed_gyro_bias(p.bias_seed_rads);
}

void RobustEstimator::reinitialise() noexcept {
  State keep = st_;
  st_ = State{};
  std::memcpy(st_.bias, keep.bias, sizeof st_.bias);
  st_.p_bias = keep.p_bias;
  st_.ref_norm = keep.ref_norm;
  st_.ref_dip = keep.ref_dip;
  st_.ref_valid = keep.ref_valid;
  st_.ref_confirmed = keep.ref_confirmed;
}

void RobustEstimator::seed_gyro_bias(const Vec3f& b) noexcept {
  const float lim = params_.robust.bias_limit_rads;
  for (int i = 0; i < 3; ++i) st_.bias[i] = finite3(b) ? clampf(b[static_cast<std::size_t>(i)], lim) : 0.0f;
}

float RobustEstimator::bias_sigma_rads() const noexcept { return std::sqrt(st_.p_bias); }
float RobustEstimator::mag_ref_dip_deg() const noexcept { return st_.ref_dip * kRadToDeg; }

void RobustEstimator::init_from(const float a[3], const float m[3], bool mag_ok) noexcept {
  State& st = st_;
  // q_gyr = identity, so I = the sensor frame now; q_tilt makes a vertical.
  const float inv = 1.0f / std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
  const float ax = a[0] * inv, ay = a[1] * inv, az = a[2] * inv;
  if (az > -0.9999f) {
    const float w = std::sqrt(0.5f * (1.0f + az));
    const float k = 0.5f / w;
    st.qt[0] = w;
    st.qt[1] = ay * k;
    st.qt[2] = -ax * k;
    st.qt[3] = 0.0f;
  } else {  // upside down: half a turn about x
    st.qt[0] = 0.0f;
    st.qt[1] = 1.0f;
    st.qt[2] = 0.0f;
    st.qt[3] = 0.0f;
  }
  for (int i = 0; i < 3; ++i) {
    st.s1[i] = a[i];
    st.s2[i] = 0.0f;
  }
  float r[9];
  const float* q = st.qt;
  // rows x, y of R(q_tilt) for the bias regressor's low-pass
  r[0] = 1.0f - 2.0f * (q[2] * q[2] + q[3] * q[3]);
  r[1] = 2.0f * (q[1] * q[2] - q[0] * q[3]);
  r[2] = 2.0f * (q[1] * q[3] + q[0] * q[2]);
  r[3] = 2.0f * (q[1] * q[2] + q[0] * q[3]);
  r[4] = 1.0f - 2.0f * (q[1] * q[1] + q[3] * q[3]);
  r[5] = 2.0f * (q[2] * q[3] - q[0] * q[1]);
  for (int i = 0; i < 6; ++i) {
    st.r1[i] = r[i];
    st.r2[i] = 0.0f;
  }
  st.qh[0] = 1.0f;
  st.qh[1] = 0.0f;
  st.mag_n = 0;
  if (mag_ok) {
    float me[3];
    rotate(st.qt, m, me);
    const float h = std::sqrt(me[0] * me[0] + me[1] * me[1]);
    if (h > 0.0f) {
      turn_heading(st.qh, atan2_fast(me[0], me[1]));
      st.mag_n = 1;
      const float n = std::sqrt(h * h + me[2] * me[2]);
      if (!st.ref_valid) {
        st.ref_norm = n;
        st.ref_dip = atan2_fast(-me[2], h);
        st.ref_valid = true;
      }
    }
  }
  st.initialised = true;
}

Output RobustEstimator::step(const Sample& s) noexcept {
  const RobustParams& p = params_.robust;
  State& st = st_;
  std::uint32_t flags = 0;
  const float* g = s.gyr_rads.data();
  const float* a = s.acc_ms2.data();
  const float* m = s.mag_uT.data();
  const bool gyr_ok = finite3(s.gyr_rads);
  const float a2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
  const bool acc_ok = finite3(s.acc_ms2) && a2 > kMinAccNorm2;
  const float m2 = m[0] * m[0] + m[1] * m[1] + m[2] * m[2];
  const bool mag_ok = s.mag_fresh && finite3(s.mag_uT) && m2 > kMinMagNorm2;
  if (!s.mag_fresh) flags |= kFlagMagStale;
  else if (!mag_ok) flags |= kFlagMagRejected;
  if (!acc_ok) flags |= kFlagAccRejected;
  if (!gyr_ok) flags |= kFlagGyroInvalid;
  const float bias_used[3] = {st.bias[0], st.bias[1], st.bias[2]};

  float dt = 0.0f;
  if (!st.initialised) {
    if (acc_ok) init_from(a, m, mag_ok);
    if (!st.initialised) flags |= kFlagInitialising;
  } else {
    const bool dt_ok = std::isfinite(s.dt_s) && s.dt_s > 0.0f && s.dt_s <= p.dt_max_s;
    if (!dt_ok) flags |= kFlagDtClamped;
    if (dt_ok && gyr_ok) dt = s.dt_s;
  }

  if (dt > 0.0f) {
    if (std::fabs(dt - c_.dt) > 0.01f * c_.dt) set_rate(dt);

    // ---- rest detector and the bias at rest
    if (!st.rest_lp_started) {
      std::memcpy(st.gyr_lp, g, sizeof st.gyr_lp);
      if (acc_ok) std::memcpy(st.acc_lp, a, sizeof st.acc_lp);
      st.rest_lp_started = true;
    }
    float dg = 0.0f, da = 0.0f, lg = 0.0f;
    for (int i = 0; i < 3; ++i) {
      st.gyr_lp[i] += c_.k_rest * (g[i] - st.gyr_lp[i]);
      const float e = g[i] - st.gyr_lp[i];
      dg += e * e;
      lg += st.gyr_lp[i] * st.gyr_lp[i];
    }
    if (acc_ok) {
      for (int i = 0; i < 3; ++i) {
        st.acc_lp[i] += c_.k_rest * (a[i] - st.acc_lp[i]);
        const float e = a[i] - st.acc_lp[i];
        da += e * e;
      }
    }
    const float tg2 = p.rest_gyr_rads * p.rest_gyr_rads;
    const bool still = acc_ok && dg < tg2 && lg < tg2 && da < p.rest_acc_ms2 * p.rest_acc_ms2;
    st.rest_s = still ? st.rest_s + dt : 0.0f;
    const bool rest = st.rest_s >= p.rest_min_s;
    if (rest) flags |= kFlagRest;
    st.p_bias += c_.p_walk;
    if (st.p_bias > p.bias_sigma0_rads * p.bias_sigma0_rads) st.p_bias = p.bias_sigma0_rads * p.bias_sigma0_rads;
    if (rest && p.bias_rest) {
      const float k = st.p_bias / (st.p_bias + c_.r_rest);
      for (int i = 0; i < 3; ++i) st.bias[i] += k * (st.gyr_lp[i] - st.bias[i]);
      st.p_bias -= k * st.p_bias;
    }

    // ---- strapdown of the bias-corrected gyro: q_gyr <- q_gyr (x) exp(w dt / 2)
    const float hx = 0.5f * dt * (g[0] - bias_used[0]);
    const float hy = 0.5f * dt * (g[1] - bias_used[1]);
    const float hz = 0.5f * dt * (g[2] - bias_used[2]);
    float cw = 1.0f, sinc = 1.0f;
    cos_sinc_sq(hx * hx + hy * hy + hz * hz, cw, sinc);
    const float dq[4] = {cw, hx * sinc, hy * sinc, hz * sinc};
    float qg[4];
    qmul(st.qg, dq, qg);
    normalise4(qg);
    std::memcpy(st.qg, qg, sizeof qg);

    // ---- inclination: the specific force low-passed in I, made vertical by q_tilt
    const float lp_a = c_.lp_a, lp_b = c_.lp_b;
    float cx = 0.0f, cy = 0.0f;  // the tilt correction of this step (rotation vector, earth x, y)
    if (acc_ok) {
      float ai[3];
      rotate(st.qg, a, ai);
      // Second order (u = dt y'): u += (w dt)^2 (x - y) - 2 zeta w dt u, y += u; or first order.
      if (p.acc_lowpass) {
        for (int i = 0; i < 3; ++i) {
          st.s2[i] += lp_a * (ai[i] - st.s1[i]) - lp_b * st.s2[i];
          st.s1[i] += st.s2[i];
        }
      } else {
        for (int i = 0; i < 3; ++i) st.s1[i] += c_.k_acc * (ai[i] - st.s1[i]);
      }
      const float* f = st.s1;
      float ae[3];
      rotate(st.qt, f, ae);
      const float n2 = ae[0] * ae[0] + ae[1] * ae[1] + ae[2] * ae[2];
      if (n2 > kMinAccNorm2) {
        const float inv = 1.0f / std::sqrt(n2);
        const float ux = ae[0] * inv, uy = ae[1] * inv, uz = ae[2] * inv;
        if (uz > -0.9999f) {
          // the shortest rotation taking u to +z: [1 + uz, uy, -ux, 0] / sqrt(2 (1 + uz))
          const float w = std::sqrt(0.5f * (1.0f + uz));
          const float kk = 0.5f / w;
          const float corr[4] = {w, uy * kk, -ux * kk, 0.0f};
          float qt[4];
          qmul(corr, st.qt, qt);
          normalise4(qt);
          std::memcpy(st.qt, qt, sizeof qt);
          cx = 2.0f * corr[1];
          cy = 2.0f * corr[2];
        }
      }
    }

    // ---- R(q_tilt q_gyr): the attitude before the heading correction
    float qa[4];
    qmul(st.qt, st.qg, qa);
    const float ww = qa[0] * qa[0], xx = qa[1] * qa[1], yy = qa[2] * qa[2], zz = qa[3] * qa[3];
    const float xy = qa[1] * qa[2], xz = qa[1] * qa[3], yz = qa[2] * qa[3];
    const float wx = qa[0] * qa[1], wy = qa[0] * qa[2], wz = qa[0] * qa[3];
    const float r[9] = {ww + xx - yy - zz, 2.0f * (xy - wz),  2.0f * (xz + wy),
                        2.0f * (xy + wz),  ww - xx + yy - zz, 2.0f * (yz - wx),
                        2.0f * (xz - wy),  2.0f * (yz + wx),  ww - xx - yy + zz};

    // ---- gyro bias in motion: the tilt correction rate c = -LP(R)_xy b_err, so b_err ~ -LP(R)_xy^T c
    if (p.bias_motion) {
      // The regressor through the same low-pass as the specific force.
      if (p.acc_lowpass) {
        for (int i = 0; i < 6; ++i) {
          st.r2[i] += lp_a * (r[i] - st.r1[i]) - lp_b * st.r2[i];
          st.r1[i] += st.r2[i];
        }
      } else {
        for (int i = 0; i < 6; ++i) st.r1[i] += c_.k_acc * (r[i] - st.r1[i]);
      }
      if (acc_ok && !rest) {
        const float* h = st.r1;
        const float inv_dt = 1.0f / dt;
        const float zx = -(h[0] * cx + h[3] * cy) * inv_dt;
        const float zy = -(h[1] * cx + h[4] * cy) * inv_dt;
        const float zz2 = -(h[2] * cx + h[5] * cy) * inv_dt;
        const float kb = st.p_bias / (st.p_bias + c_.r_motion);
        st.bias[0] += kb * zx;
        st.bias[1] += kb * zy;
        st.bias[2] += kb * zz2;
        st.p_bias -= (2.0f / 3.0f) * kb * st.p_bias;
      }
    }
    for (int i = 0; i < 3; ++i) st.bias[i] = clampf(st.bias[i], p.bias_limit_rads);

    // ---- magnetometer: heading only, gated against the learned reference field
    st.mag_age_s += dt;
    st.good_age_s += dt;
    st.mag_dt_s += dt;
    if (mag_ok) {
      const float me[3] = {r[0] * m[0] + r[1] * m[1] + r[2] * m[2], r[3] * m[0] + r[4] * m[1] + r[5] * m[2],
                           r[6] * m[0] + r[7] * m[1] + r[8] * m[2]};
      const float h2 = me[0] * me[0] + me[1] * me[1];
      const float hn = std::sqrt(h2);
      const float norm = std::sqrt(h2 + me[2] * me[2]);
      const float dip = atan2_fast(-me[2], hn);
      const float dip_th = p.mag_dip_th_deg * kDegToRad;
      if (!st.ref_valid) {
        st.ref_norm = norm;
        st.ref_dip = dip;
        st.ref_valid = true;
      }
      const float dtm = st.mag_dt_s;  // the time this field sample stands for
      st.mag_dt_s = 0.0f;
      const bool in_gate = !p.mag_gating ||
                           (std::fabs(norm - st.ref_norm) < p.mag_norm_th * st.ref_norm &&
                            std::fabs(dip - st.ref_dip) < dip_th);
      st.undisturbed_s = in_gate ? st.undisturbed_s + dtm : 0.0f;
      bool use = in_gate && (st.undisturbed_s >= p.mag_undisturbed_s || st.mag_n == 0 || !p.mag_gating);
      bool fallback = false;
      float k = dtm / p.tau_mag_s;
      const float hxm[2] = {me[0], me[1]};
      float fx = hxm[0], fy = hxm[1];
      if (use) {
        st.ref_norm += (dtm / p.mag_ref_tau_s) * (norm - st.ref_norm);
        st.ref_dip += (dtm / p.mag_ref_tau_s) * (dip - st.ref_dip);
        if (st.undisturbed_s >= p.mag_new_field_first_s) st.ref_confirmed = true;
        st.cand_valid = false;
        st.off_started = false;
      } else {
        if (!in_gate) flags |= kFlagMagDisturbed;
        // A new field: steady norm and dip while the sensor turns (a field fixed to the sensor
        // would change them), for long enough.
        if (!in_gate) {
          const bool steady = st.cand_valid && std::fabs(norm - st.cand_norm) < p.mag_norm_th * st.cand_norm &&
                              std::fabs(dip - st.cand_dip) < dip_th;
          if (!steady) {
            st.cand_norm = norm;
            st.cand_dip = dip;
            st.cand_s = 0.0f;
            st.cand_valid = true;
          } else {
            st.cand_norm += (dtm / p.mag_ref_tau_s) * (norm - st.cand_norm);
            st.cand_dip += (dtm / p.mag_ref_tau_s) * (dip - st.cand_dip);
            const float w2 = (g[0] - st.bias[0]) * (g[0] - st.bias[0]) + (g[1] - st.bias[1]) * (g[1] - st.bias[1]) +
                             (g[2] - st.bias[2]) * (g[2] - st.bias[2]);
            if (w2 > p.mag_new_field_rate_rads * p.mag_new_field_rate_rads) st.cand_s += dtm;
            if (st.cand_s >= (st.ref_confirmed ? p.mag_new_field_s : p.mag_new_field_first_s)) {
              st.ref_norm = st.cand_norm;
              st.ref_dip = st.cand_dip;
              st.ref_confirmed = true;
              st.cand_valid = false;
              st.undisturbed_s = p.mag_undisturbed_s;
              use = true;
            }
          }
        }
        // A sensor-frame offset (a magnet on the board): residual = m - R^T m_ref, low-passed.
        if (!use && p.mag_offset && st.ref_valid) {
          const float c = st.qh[0] * st.qh[0] - st.qh[1] * st.qh[1], sn = 2.0f * st.qh[0] * st.qh[1];
          const float cd = std::cos(st.ref_dip) * st.ref_norm, sd = std::sin(st.ref_dip) * st.ref_norm;
          const float ref[3] = {sn * cd, c * cd, -sd};  // the reference field in the pre-heading frame
          float res[3];
          for (int i = 0; i < 3; ++i) res[i] = m[i] - (r[i] * ref[0] + r[3 + i] * ref[1] + r[6 + i] * ref[2]);
          const float ko = dtm / p.mag_offset_tau_s;
          if (!st.off_started) {
            std::memcpy(st.off, res, sizeof st.off);
            st.off_var = 4.0f * p.mag_norm_th * p.mag_norm_th * st.ref_norm * st.ref_norm;  // (2 x the gate)^2
            st.off_started = true;
          } else {
            float d2 = 0.0f;
            for (int i = 0; i < 3; ++i) {
              const float d = res[i] - st.off[i];
              st.off[i] += ko * d;
              d2 += d * d;
            }
            st.off_var += ko * (d2 - st.off_var);
          }
          const float o2 = st.off[0] * st.off[0] + st.off[1] * st.off[1] + st.off[2] * st.off[2];
          const float lim = p.mag_norm_th * st.ref_norm;
          if (o2 > p.mag_offset_min_uT * p.mag_offset_min_uT && st.off_var < lim * lim) {
            const float mc[3] = {m[0] - st.off[0], m[1] - st.off[1], m[2] - st.off[2]};
            const float mce[3] = {r[0] * mc[0] + r[1] * mc[1] + r[2] * mc[2], r[3] * mc[0] + r[4] * mc[1] + r[5] * mc[2],
                                  r[6] * mc[0] + r[7] * mc[1] + r[8] * mc[2]};
            const float ch2 = mce[0] * mce[0] + mce[1] * mce[1];
            const float cn = std::sqrt(ch2 + mce[2] * mce[2]);
            const float cdip = atan2_fast(-mce[2], std::sqrt(ch2));
            if (std::fabs(cn - st.ref_norm) < lim && std::fabs(cdip - st.ref_dip) < dip_th) {
              fx = mce[0];
              fy = mce[1];
              use = true;
              flags |= kFlagMagOffset;
            }
          }
        }
        if (!use && st.good_age_s > p.mag_reject_max_s) {
          use = true;  // gyro-only for too long: trust the field again, at a lower gain
          k *= p.mag_reject_gain;
          fallback = true;
        }
      }
      if (use) {
        ++st.mag_n;
        const float k0 = 1.0f / static_cast<float>(st.mag_n);
        if (k0 > k) k = k0;
        if (k > 1.0f) k = 1.0f;
        const float c = st.qh[0] * st.qh[0] - st.qh[1] * st.qh[1], sn = 2.0f * st.qh[0] * st.qh[1];
        const float nx = c * fx - sn * fy, ny = sn * fx + c * fy;
        if (nx * nx + ny * ny > 0.0f) {
          const float err = atan2_fast(nx, ny);
          turn_heading(st.qh, k * err);
          if (!p.heading_only) {
            // Ablation: the field's whole direction corrects the attitude (tilt too), as the
            // paper's EKF does. In the heading-aligned frame the measured direction is about
            // (0, mh, mz), the reference (0, rh, rz): their cross product is about east. The turn
            // is applied to the whole attitude before the heading, i.e. to q_gyr (as a gyro error
            // would be), so the low-passed specific force takes tau_acc_s to undo it.
            const float inv = 1.0f / norm;
            const float mz = me[2] * inv, mh = hn * inv;
            const float rz = -std::sin(st.ref_dip);
            const float rh = std::cos(st.ref_dip);
            const float ang = k * (mh * rz - mz * rh);  // about east
            const float c2 = st.qh[0] * st.qh[0] - st.qh[1] * st.qh[1], s2 = 2.0f * st.qh[0] * st.qh[1];
            // east of the final frame in the pre-heading frame: R_z(-psi) e_x = (cos psi, -sin psi, 0)
            const float d_e[4] = {1.0f, 0.5f * ang * c2, -0.5f * ang * s2, 0.0f};
            // d_I = q_tilt* (x) d_E (x) q_tilt, then q_gyr <- d_I (x) q_gyr
            const float qtc[4] = {st.qt[0], -st.qt[1], -st.qt[2], -st.qt[3]};
            float t1[4], d_i[4], qg2[4];
            qmul(qtc, d_e, t1);
            qmul(t1, st.qt, d_i);
            qmul(d_i, st.qg, qg2);
            normalise4(qg2);
            std::memcpy(st.qg, qg2, sizeof qg2);
          }
        }
        st.mag_age_s = 0.0f;
        if (!fallback) st.good_age_s = 0.0f;
      }
    }
  }

  Output o;
  // q = q_head (x) q_tilt (x) q_gyr
  float qa[4];
  qmul(st.qt, st.qg, qa);
  const float w = st.qh[0], z = st.qh[1];
  v4::f4 q = {w * qa[0] - z * qa[3], w * qa[1] - z * qa[2], w * qa[2] + z * qa[1], w * qa[3] + z * qa[0]};
  if (q[0] < 0.0f) q = -q;
  std::memcpy(o.q.data(), &q, sizeof q);
  const v4::f4 rpy = v4::euler_zyx_rad(q) * kRadToDeg;
  o.euler_deg = {rpy[0], rpy[1], rpy[2]};
  o.euler_comp_deg = o.euler_deg;
  o.flags = flags;
  o.gyro_bias_rads = {bias_used[0], bias_used[1], bias_used[2]};
  o.mag_age_s = st.mag_age_s;
  return o;
}

}  // namespace ahrs::core
