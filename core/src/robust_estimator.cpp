// RobustEstimator: see robust_estimator.hpp for the design.
#include "ahrs/core/robust_estimator.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "ahrs/core/rotation.hpp"
#include "ahrs/core/rotation_eigen.hpp"

namespace ahrs::core {

namespace {

using v4::bc;
using v4::f4;
using v4::shuf;

constexpr f4 kZero4 = {0.0f, 0.0f, 0.0f, 0.0f};

// Lanes 0-2 of a vector (lane 3 is 0 or ignored).
inline float dot3(f4 a, f4 b) noexcept {
  const f4 t = a * b;
  return t[0] + t[1] + t[2];
}
inline f4 cross3(f4 a, f4 b) noexcept {
  return shuf<1, 2, 0, 3>(a) * shuf<2, 0, 1, 3>(b) - shuf<2, 0, 1, 3>(a) * shuf<1, 2, 0, 3>(b);
}
inline f4 vec3(const Vec3f& v) noexcept { return f4{v[0], v[1], v[2], 0.0f}; }

// a (x) b, Hamilton, on four lanes [w, x, y, z].
inline f4 qmul(f4 a, f4 b) noexcept {
  return bc<0>(a) * b + bc<1>(a) * shuf<1, 0, 3, 2>(b) * f4{-1.0f, 1.0f, -1.0f, 1.0f} +
         bc<2>(a) * shuf<2, 3, 0, 1>(b) * f4{-1.0f, 1.0f, 1.0f, -1.0f} +
         bc<3>(a) * shuf<3, 2, 1, 0>(b) * f4{-1.0f, -1.0f, 1.0f, 1.0f};
}
inline f4 normalised(f4 q) noexcept {
  const f4 t = q * q;
  return q * (1.0f / std::sqrt((t[0] + t[1]) + (t[2] + t[3])));
}
// First-order renormalisation (q (3 - |q|^2) / 2): its error is (|q| - 1)^2, below 1e-11 for the
// |q| - 1 of 16 products of unit quaternions in float (about 2e-6), and no square root.
inline f4 renormalised(f4 q) noexcept {
  const f4 t = q * q;
  return q * (1.5f - 0.5f * ((t[0] + t[1]) + (t[2] + t[3])));
}
// v' = q v q* for unit q (v in lanes 0-2): v + w t + u x t with t = 2 u x v.
inline f4 rotate(f4 q, f4 v) noexcept {
  const f4 u = shuf<1, 2, 3, 3>(q) * f4{1.0f, 1.0f, 1.0f, 0.0f};
  const f4 t = 2.0f * cross3(u, v);
  return v + bc<0>(q) * t + cross3(u, t);
}
// The shortest rotation taking the unit vector (ux, uy, uz) to +z: [1 + uz, uy, -ux, 0] / sqrt(2 (1 + uz)).
inline f4 to_vertical(float ux, float uy, float uz) noexcept {
  if (!(uz > -0.9999f)) return f4{0.0f, 1.0f, 0.0f, 0.0f};  // upside down: half a turn about x
  const float w = std::sqrt(0.5f * (1.0f + uz));
  const float k = 0.5f / w;
  return f4{w, uy * k, -ux * k, 0.0f};
}
// Lane-wise clamp to [-lim, lim].
inline f4 clamp4(f4 v, float lim) noexcept {
  const f4 hi = v4::splat(lim), lo = v4::splat(-lim);
  v = v4::from_bits((v4::bits(hi) & (v > hi)) | (v4::bits(v) & ~(v > hi)));
  return v4::from_bits((v4::bits(lo) & (v < lo)) | (v4::bits(v) & ~(v < lo)));
}
// The heading quaternion (w, 0, 0, z) turned by a about the vertical: exact for large angles, the
// second-order small-angle form (renormalised to first order) for the usual small corrections.
inline void turn_heading(float qh[2], float a) noexcept {
  float c, s;
  if (std::fabs(a) < 0.01f) {
    c = 1.0f - 0.125f * a * a;
    s = 0.5f * a;
  } else {
    float sinc = 1.0f;
    cos_sinc_sq(0.25f * a * a, c, sinc);
    s = 0.5f * a * sinc;
  }
  const float w = c * qh[0] - s * qh[1];
  const float z = c * qh[1] + s * qh[0];
  const float f = 1.5f - 0.5f * (w * w + z * z);
  qh[0] = w * f;
  qh[1] = z * f;
}
// Rows x, y, z of R(q) (unit q = w + v) as vectors: R = (w^2 - |v|^2) I + 2 v v^T + 2 w [v]x.
inline void rows_of(f4 q, f4& rx, f4& ry, f4& rz) noexcept {
  const f4 v = shuf<1, 2, 3, 0>(q) * f4{1.0f, 1.0f, 1.0f, 0.0f};  // [x, y, z, 0]
  const f4 v2 = v + v;
  const f4 sw = v4::splat(q[0] * q[0] - dot3(v, v));
  const f4 tw = v4::splat(2.0f * q[0]);
  rx = bc<0>(v) * v2 + tw * (shuf<3, 2, 1, 3>(v) * f4{0.0f, -1.0f, 1.0f, 0.0f}) + sw * f4{1.0f, 0.0f, 0.0f, 0.0f};
  ry = bc<1>(v) * v2 + tw * (shuf<2, 3, 0, 3>(v) * f4{1.0f, 0.0f, -1.0f, 0.0f}) + sw * f4{0.0f, 1.0f, 0.0f, 0.0f};
  rz = bc<2>(v) * v2 + tw * (shuf<1, 0, 3, 3>(v) * f4{-1.0f, 1.0f, 0.0f, 0.0f}) + sw * f4{0.0f, 0.0f, 1.0f, 0.0f};
}
// sin of the angle between the dips (s, c) and (rs, rc), and whether it is under 90 degrees.
inline bool dip_within(float s, float c, float rs, float rc, float sin_th) noexcept {
  return std::fabs(s * rc - c * rs) < sin_th && c * rc + s * rs > 0.0f;
}

// The gyro bias in motion is updated at most this often [Hz]: its regressor is low-passed with
// tau_acc_s (seconds), so a slower update than the sample rate changes nothing that matters, and
// the correction of the steps in between is summed.
constexpr float kBiasMotionHz = 100.0f;
// The offset tracker inside the gate (a weak magnet) is updated at most this often [Hz], with the
// time since its last update: its low-pass is mag_offset_tau_s (seconds).
constexpr float kOffsetGateHz = 25.0f;
constexpr float kOffsetGateDt = 0.95f / kOffsetGateHz;
constexpr float kMinAccNorm2 = 1e-6f;  // |f|^2 below this: no direction [m^2/s^4]
constexpr float kMinMagNorm2 = 1e-6f;  // |m|^2 below this: no field [uT^2]

bool finite3(const Vec3f& v) noexcept {
  const float z = (v[0] - v[0]) + (v[1] - v[1]) + (v[2] - v[2]);
  return z == 0.0f;
}

inline float gain_of(float dt, float tau) noexcept { return 1.0f - std::exp(-dt / tau); }

}  // namespace

std::string_view robust_param_rules(const RobustParams& p) noexcept {
  // set by the program from a gyro temperature model (not a table parameter: no params-file key)
  if (!(p.bias_sigma_start_rads >= 0.0f && p.bias_sigma_start_rads <= p.bias_sigma0_rads))
    return "robust.bias_sigma_start_rads must be in [0, bias_sigma0_rads] [rad/s]";
  for (float b : p.bias_seed_rads)
    if (!(std::fabs(b) <= p.bias_limit_rads))
      return "robust.bias_seed_rads must lie within +-bias_limit_rads [rad/s]";
  return "";
}

void RobustEstimator::configure(const EstimatorParams& params) noexcept {
  params_ = params;
  c_ = Coefficients{};
  c_.sin_dip_th = std::sin(params.robust.mag_dip_th_deg * kDegToRad);
  // 0.9: a field sample that arrives a little early (timing jitter) is not skipped
  c_.mag_min_dt = params.robust.mag_rate_max_hz > 0.0f ? 0.9f / params.robust.mag_rate_max_hz : 0.0f;
  c_.gyr_max2 = params.robust.gyr_max_rads * params.robust.gyr_max_rads;
  c_.rest_g2 = params.robust.rest_gyr_rads * params.robust.rest_gyr_rads;
  c_.rest_a2 = params.robust.rest_acc_ms2 * params.robust.rest_acc_ms2;
  c_.p0 = params.robust.bias_sigma0_rads * params.robust.bias_sigma0_rads;
  c_.acc_max2 = params.robust.acc_max_ms2 * params.robust.acc_max_ms2;
  c_.mag_max2 = params.robust.mag_max_uT * params.robust.mag_max_uT;
  c_.new_field_rate2 = params.robust.mag_new_field_rate_rads * params.robust.mag_new_field_rate_rads;
  c_.off_gate_min2 = params.robust.mag_offset_gate_min_uT * params.robust.mag_offset_gate_min_uT;
  c_.inv_off_tau = 1.0f / params.robust.mag_offset_tau_s;
  c_.settle_s = 3.0f * params.robust.tau_mag_s;
  state_resets_ = 0;
  reset();
}

void RobustEstimator::set_rate(float dt) noexcept {
  const RobustParams& p = params_.robust;
  c_.dt = dt;
  c_.dt_tol = 0.01f * dt;
  c_.lead_k = p.output_lead_s / dt;
  // The in-motion bias update every bm_steps-th step (at most kBiasMotionHz), its low-pass for that period.
  const float bm = std::floor(1.0f / (dt * kBiasMotionHz));
  c_.bm_steps = bm >= 1.0f ? static_cast<std::uint32_t>(std::min(bm, 1000.0f)) : 1u;
  const float dtb = dt * static_cast<float>(c_.bm_steps);
  c_.k_acc_b = gain_of(dtb, p.tau_acc_s);
  c_.lp_a_b = (dtb / p.tau_acc_s) * (dtb / p.tau_acc_s);
  c_.lp_b_b = 2.0f * p.acc_lp_zeta * (dtb / p.tau_acc_s);
  c_.inv_dt = 1.0f / dt;
  st_.bm_left = std::min(st_.bm_left, c_.bm_steps);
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
  const float sigma_start = p.bias_sigma_start_rads > 0.0f ? p.bias_sigma_start_rads : p.bias_sigma0_rads;
  st_.p_bias = sigma_start * sigma_start;
  seed_gyro_bias(p.bias_seed_rads);
}

void RobustEstimator::reinitialise() noexcept {
  const State keep = st_;
  st_ = State{};
  st_.bias = keep.bias;
  st_.p_bias = keep.p_bias;
  st_.ref_norm = keep.ref_norm;
  st_.ref_sdip = keep.ref_sdip;
  st_.ref_cdip = keep.ref_cdip;
  st_.ref_valid = keep.ref_valid;
  st_.ref_confirmed = keep.ref_confirmed;
}

float RobustEstimator::bias_sigma_rads() const noexcept { return std::sqrt(st_.p_bias); }

void RobustEstimator::seed_gyro_bias(const Vec3f& b) noexcept {
  st_.bias = finite3(b) ? clamp4(vec3(b), params_.robust.bias_limit_rads) : kZero4;
}

// The body-frame offset estimate: the residual m - R^T m_ref (the reference field turned into the
// body frame by the current attitude) low-passed with mag_offset_tau_s, and the spread of the
// residual around it. It starts again from the residual when it has not started or when the field
// leaves the gate (`jump`: the first sample outside it after tracking inside) with a residual more
// than twice the gate away from the offset (a strong magnet brought close: tracking the old offset
// there would take several mag_offset_tau_s).
void RobustEstimator::track_offset(f4 m, f4 rx, f4 ry, f4 rz, float dtm, bool jump) noexcept {
  State& st = st_;
  const float c = st.qh[0] * st.qh[0] - st.qh[1] * st.qh[1], sn = 2.0f * st.qh[0] * st.qh[1];
  const float hr = st.ref_cdip * st.ref_norm;
  // the reference field in the pre-heading frame: R_z(-psi) (0, hr, -vr)
  const f4 res = m - (rx * (sn * hr) + ry * (c * hr) - rz * (st.ref_sdip * st.ref_norm));
  const float lim = params_.robust.mag_norm_th * st.ref_norm;
  const f4 d = res - st.off;
  const float d2 = dot3(d, d);
  if (!st.off_started || (jump && st.off_in_gate && d2 > 4.0f * lim * lim)) {
    st.off = res;
    st.off_var = 4.0f * lim * lim;  // (twice the gate)^2
    st.off_started = true;
  } else {
    const float ko = dtm * c_.inv_off_tau;
    st.off += ko * d;
    st.off_var += ko * (d2 - st.off_var);
  }
  st.off_in_gate = !jump;
}

void RobustEstimator::init_from(f4 a, f4 m, bool mag_ok) noexcept {
  State& st = st_;
  // q_gyr = identity, so I = the sensor frame now; q_tilt makes a vertical.
  const float inv = 1.0f / std::sqrt(dot3(a, a));
  st.qg = f4{1.0f, 0.0f, 0.0f, 0.0f};
  st.qt = to_vertical(a[0] * inv, a[1] * inv, a[2] * inv);
  st.s1 = f4{0.0f, 0.0f, 1.0f / inv, 0.0f};  // the first sample in E': vertical
  st.s2 = kZero4;
  f4 rz;
  rows_of(st.qt, st.r1x, st.r1y, rz);
  st.r2x = st.r2y = kZero4;
  st.qh[0] = 1.0f;
  st.qh[1] = 0.0f;
  st.mag_n = 0;
  if (mag_ok) {
    const f4 me = rotate(st.qt, m);
    const float h = std::sqrt(me[0] * me[0] + me[1] * me[1]);
    if (h > 0.0f) {
      turn_heading(st.qh, atan2_fast(me[0], me[1]));
      st.mag_n = 1;
      if (!st.ref_valid) {
        const float n = std::sqrt(h * h + me[2] * me[2]);
        st.ref_norm = n;
        st.ref_sdip = -me[2] / n;
        st.ref_cdip = h / n;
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
  const f4 a = vec3(s.acc_ms2), m = vec3(s.mag_uT);
  f4 g = vec3(s.gyr_rads);
  // Range checks against what the chip can report (its largest full scales + 15 %): a non-finite
  // value fails them too (a NaN or infinite square sum compares false), and so does a finite but
  // absurd one, which would otherwise overflow the strapdown or the filters.
  const float a2 = dot3(a, a), m2 = dot3(m, m);
  // The sensor's own verdict (a saturated axis: Sample::gyr_valid / acc_valid) rejects them too.
  const bool gyr_ok = s.gyr_valid && dot3(g, g) <= c_.gyr_max2;
  const bool acc_ok = s.acc_valid && a2 > kMinAccNorm2 && a2 <= c_.acc_max2;
  const bool mag_ok = s.mag_fresh && m2 > kMinMagNorm2 && m2 <= c_.mag_max2;
  if (!s.mag_fresh) flags |= kFlagMagStale;
  else if (!mag_ok) flags |= kFlagMagRejected;
  if (!acc_ok) flags |= kFlagAccRejected;
  if (!gyr_ok) flags |= kFlagGyroInvalid;
  // A magnetometer that reads exactly 0, 0, 0 (a real AK8963 always has noise: dead, not
  // connected, a recording without one): 6-axis, no heading, until it reads a field again.
  if (s.mag_fresh) st.mag_dead = m[0] == 0.0f && m[1] == 0.0f && m[2] == 0.0f;
  if (st.mag_dead) flags |= kFlagNoHeading;
  // A stall: a gap longer than dt_max_s (the loop stopped, the chip kept sampling). The rotation over
  // it is unknown, so the attitude starts again from this sample (accelerometer and magnetometer);
  // the bias and the field reference are the sensor's and are kept as they were before the gap.
  // A stretch of invalid (saturated, absurd) gyro samples longer than dt_max_s is the same: the
  // rotation over it is unknown, so the first valid sample after it starts the attitude again.
  bool gyro_lost = false;
  if (!gyr_ok) [[unlikely]] {
    if (s.dt_s > 0.0f && s.dt_s <= p.dt_max_s) st.gyr_invalid_s += s.dt_s;
  } else if (st.gyr_invalid_s > 0.0f) [[unlikely]] {
    gyro_lost = st.gyr_invalid_s > p.dt_max_s;
    st.gyr_invalid_s = 0.0f;
  }
  if (st.initialised && (s.dt_s > p.dt_max_s || gyro_lost)) [[unlikely]] {
    reinitialise();
    st.stalled = true;
    // The tilt correction of the next seconds is the re-initialisation's error converging (a
    // single accelerometer sample in motion), not a bias: no bias from motion for 2 tau_acc_s.
    st.bias_hold_s = 2.0f * p.tau_acc_s;
    if (!gyro_lost) flags |= kFlagDtClamped;
  }
  // A non-finite gyro sample: the rotation of that step is not skipped but taken from the last
  // valid rate (zero-order hold; the bias is not updated on it).
  if (gyr_ok) {
    st.g_last = g;
    st.g_last_valid = true;
  } else {
    g = st.g_last;
  }
  const f4 bias_used = st.bias;

  float dt = 0.0f;
  f4 lead = kZero4;  // [x, y, z, 0]: half the rotation the output is turned ahead by (output_lead_s)
  if (!st.initialised) {
    if (acc_ok) init_from(a, m, mag_ok);
    if (!st.initialised) flags |= kFlagInitialising;
    if (st.stalled) {  // kFlagStall until the attitude is re-initialised, on that sample too
      flags |= kFlagStall;
      st.stalled = !st.initialised;
    }
  } else {
    const bool dt_ok = s.dt_s > 0.0f && s.dt_s <= p.dt_max_s;  // false for NaN
    if (!dt_ok) flags |= kFlagDtClamped;
    if (dt_ok && (gyr_ok || st.g_last_valid)) dt = s.dt_s;
  }

  if (dt > 0.0f) {
    if (std::fabs(dt - c_.dt) > c_.dt_tol) set_rate(dt);

    // ---- rest detector (low-passed gyro and accelerometer steady, the gyro slow) and the bias at rest
    if (!st.rest_lp_started) {
      st.gyr_lp = g;
      if (acc_ok) st.acc_lp = a;
      st.rest_lp_started = true;
    }
    st.gyr_lp += c_.k_rest * (g - st.gyr_lp);
    const f4 eg = g - st.gyr_lp;
    float da = 0.0f;
    if (acc_ok) {
      st.acc_lp += c_.k_rest * (a - st.acc_lp);
      const f4 ea = a - st.acc_lp;
      da = dot3(ea, ea);
    }
    const bool still = acc_ok && dot3(eg, eg) < c_.rest_g2 && dot3(st.gyr_lp, st.gyr_lp) < c_.rest_g2 &&
                       da < c_.rest_a2;
    st.rest_s = still ? st.rest_s + dt : 0.0f;
    const bool rest = st.rest_s >= p.rest_min_s;
    if (rest) flags |= kFlagRest;
    st.p_bias = std::min(st.p_bias + c_.p_walk, c_.p0);
    if (rest && p.bias_rest && gyr_ok) {
      const float k = st.p_bias / (st.p_bias + c_.r_rest);
      st.bias = clamp4(st.bias + k * (st.gyr_lp - st.bias), p.bias_limit_rads);
      st.p_bias -= k * st.p_bias;
    }

    // ---- strapdown of the bias-corrected gyro: q_gyr <- q_gyr (x) exp(w dt / 2)
    const f4 h = (0.5f * dt) * (g - bias_used);
    lead = c_.lead_k * h;  // half the rotation vector of output_lead_s at this rate (the output lead)
    const float hh = dot3(h, h);

    float cw, sinc;
    if (hh < 1e-3f) {  // |w| dt < 0.063 rad: the first omitted terms are below 3e-13
      cw = 1.0f - hh * (0.5f - hh * (1.0f / 24.0f));
      sinc = 1.0f - hh * (1.0f / 6.0f - hh * (1.0f / 120.0f));
    } else {
      cos_sinc_sq(hh, cw, sinc);
    }
    f4 dq = shuf<3, 0, 1, 2>(h * sinc);
    dq[0] = cw;
    // Products of unit quaternions stay unit to float rounding (1e-7 per step): renormalised every
    // 16th step (q_gyr and q_tilt), which keeps |q| - 1 under 2e-6.
    const bool renorm = (++st.steps & 15u) == 0;
    st.qg = qmul(st.qg, dq);
    if (renorm) st.qg = renormalised(st.qg);

    // ---- R(q_tilt q_gyr): the attitude before the heading correction (rows)
    f4 rx, ry, rz;
    rows_of(qmul(st.qt, st.qg), rx, ry, rz);

    // ---- inclination: the specific force low-passed in the gyro frame I, made vertical by q_tilt.
    // The filter state is kept in the pre-heading earth frame E' = R(q_tilt) I, which is the same
    // filter (q_tilt is constant during one low-pass step), and turned with q_tilt's correction.
    float cx = 0.0f, cy = 0.0f;  // the tilt correction of this step (rotation vector, earth x, y)
    if (acc_ok) {
      const f4 ae = f4{dot3(rx, a), dot3(ry, a), dot3(rz, a), 0.0f};
      // Second order (u = dt y'): u += (w dt)^2 (x - y) - 2 zeta w dt u, y += u; or first order.
      if (p.acc_lowpass) {
        st.s2 += c_.lp_a * (ae - st.s1) - c_.lp_b * st.s2;
        st.s1 += st.s2;
      } else {
        st.s1 += c_.k_acc * (ae - st.s1);
      }
      const float n2 = dot3(st.s1, st.s1);
      if (n2 > kMinAccNorm2) {
        const float n = std::sqrt(n2), inv = 1.0f / n;
        const f4 corr = to_vertical(st.s1[0] * inv, st.s1[1] * inv, st.s1[2] * inv);
        st.qt = qmul(corr, st.qt);
        if (renorm) st.qt = renormalised(st.qt);
        cx = 2.0f * corr[1];
        cy = 2.0f * corr[2];
        // The state turns with the frame: s1 is now vertical. s2 (dt times the rate of s1, itself
        // small) would turn by the correction too (~1e-5 rad per step): a second-order term, left out.
        st.s1 = f4{0.0f, 0.0f, n, 0.0f};
      }
    }

    // ---- gyro bias in motion: the tilt correction rate c = -LP(R)_xy b_err, so b_err ~ -LP(R)_xy^T c.
    // Every bm_steps-th step (at most kBiasMotionHz) with the corrections of the steps in between summed.
    if (p.bias_motion) {
      if (st.bias_hold_s > 0.0f) st.bias_hold_s -= dt;
      if (acc_ok && !rest && gyr_ok && !(st.bias_hold_s > 0.0f)) {
        st.bm_cx += cx;
        st.bm_cy += cy;
        ++st.bm_n;
      }
      if (--st.bm_left == 0) {
        st.bm_left = c_.bm_steps;
        // The regressor through the same low-pass as the specific force (at the update's period).
        if (p.acc_lowpass) {
          st.r2x += c_.lp_a_b * (rx - st.r1x) - c_.lp_b_b * st.r2x;
          st.r2y += c_.lp_a_b * (ry - st.r1y) - c_.lp_b_b * st.r2y;
          st.r1x += st.r2x;
          st.r1y += st.r2y;
        } else {
          st.r1x += c_.k_acc_b * (rx - st.r1x);
          st.r1y += c_.k_acc_b * (ry - st.r1y);
        }
        if (st.bm_n > 0) {
          // n steps: the mean rate sum(c) / (n dt), its variance r_motion / n.
          const float n = static_cast<float>(st.bm_n);
          const float kb = n * st.p_bias / (n * st.p_bias + c_.r_motion);
          st.bias = clamp4(st.bias - (kb * c_.inv_dt / n) * (st.r1x * st.bm_cx + st.r1y * st.bm_cy),
                           p.bias_limit_rads);
          st.p_bias -= (2.0f / 3.0f) * kb * st.p_bias;
          st.bm_cx = st.bm_cy = 0.0f;
          st.bm_n = 0;
        }
      }
    }

    // ---- magnetometer: heading only, gated against the learned reference field
    st.mag_age_s += dt;
    st.good_age_s += dt;
    st.mag_dt_s += dt;
    // The field is used at most at mag_rate_max_hz (150 Hz: every new value of the AK8963, which
    // measures at 100 Hz; a faster stream of held values is thinned; the heading gain is per
    // second). On BROAD (286 Hz) every second sample is used, with the same results as all.
    if (mag_ok && st.mag_dt_s >= c_.mag_min_dt) {
      const f4 me = f4{dot3(rx, m), dot3(ry, m), dot3(rz, m), 0.0f};  // the field in the pre-heading frame
      const float h2 = me[0] * me[0] + me[1] * me[1];
      const float hn = std::sqrt(h2);
      const float norm = std::sqrt(h2 + me[2] * me[2]);
      const float inv_norm = 1.0f / norm;
      const float sdip = -me[2] * inv_norm, cdip = hn * inv_norm;  // dip below the horizontal
      if (!st.ref_valid) {
        st.ref_norm = norm;
        st.ref_sdip = sdip;
        st.ref_cdip = cdip;
        st.ref_valid = true;
      }
      const float dtm = st.mag_dt_s;  // the time this field sample stands for
      st.mag_dt_s = 0.0f;
      const bool in_gate = !p.mag_gating || (std::fabs(norm - st.ref_norm) < p.mag_norm_th * st.ref_norm &&
                                             dip_within(sdip, cdip, st.ref_sdip, st.ref_cdip, c_.sin_dip_th));
      st.undisturbed_s = in_gate ? st.undisturbed_s + dtm : 0.0f;
      bool use = in_gate && (st.undisturbed_s >= p.mag_undisturbed_s || st.mag_n == 0 || !p.mag_gating);
      bool fallback = false;
      float k = dtm / p.tau_mag_s;
      float fx = me[0], fy = me[1];
      const float kr = dtm / p.mag_ref_tau_s;
      const f4 wb = g - st.bias;  // the sensor turns: |w| above mag_new_field_rate_rads
      if (use) {
        st.ref_norm += kr * (norm - st.ref_norm);
        st.ref_sdip += kr * (sdip - st.ref_sdip);
        st.ref_cdip += kr * (cdip - st.ref_cdip);  // (|(s, c)| stays 1 to the square of the dip's spread)
        if (st.undisturbed_s >= p.mag_new_field_first_s) st.ref_confirmed = true;
        st.cand_valid = false;
        // (only once the heading has settled, 3 tau_mag_s of accepted field after the start: before
        // that the residual is the start-up heading error, and tracking it would slow the heading)
        if (p.mag_offset && p.mag_offset_gate && st.settle_s >= c_.settle_s) {
          // A weak magnet on the board: its offset turns with the sensor, so the field stays inside
          // the gate while its earth-frame direction wobbles with the attitude. The offset tracker
          // keeps running while the sensor turns (then an earth-frame residual, a heading error,
          // turns in the sensor frame and averages out; a sensor-frame offset does not). A steady
          // offset above mag_offset_gate_min_uT corrects the field that steers the heading.
          // (at most kOffsetGateHz: the low-pass takes seconds, and this runs on most samples)
          st.off_dt += dtm;
          if (st.off_dt >= kOffsetGateDt) {
            if (dot3(wb, wb) > c_.new_field_rate2) track_offset(m, rx, ry, rz, st.off_dt, false);
            st.off_dt = 0.0f;
          }
          // (hysteresis: once used, the offset stays in use down to half mag_offset_gate_min_uT)
          const float lim = p.mag_norm_th * st.ref_norm;
          const float o2 = dot3(st.off, st.off);
          st.off_in_use = st.off_started && st.off_var < lim * lim &&
                          o2 > (st.off_in_use ? 0.25f * c_.off_gate_min2 : c_.off_gate_min2);
          if (st.off_in_use) {
            fx -= dot3(rx, st.off);
            fy -= dot3(ry, st.off);
            flags |= kFlagMagOffset;
          }
        } else {
          st.off_started = false;
          st.settle_s += dtm;
        }
      } else {
        if (!in_gate) {
          flags |= kFlagMagDisturbed;
          // A new field: steady norm and dip while the sensor turns (a field fixed to the sensor
          // would change them), for long enough.
          const bool steady = st.cand_valid && std::fabs(norm - st.cand_norm) < p.mag_norm_th * st.cand_norm &&
                              dip_within(sdip, cdip, st.cand_sdip, st.cand_cdip, c_.sin_dip_th);
          if (!steady) {
            st.cand_norm = norm;
            st.cand_sdip = sdip;
            st.cand_cdip = cdip;
            st.cand_s = 0.0f;
            st.cand_valid = true;
          } else {
            st.cand_norm += kr * (norm - st.cand_norm);
            st.cand_sdip += kr * (sdip - st.cand_sdip);
            st.cand_cdip += kr * (cdip - st.cand_cdip);
            if (dot3(wb, wb) > c_.new_field_rate2) st.cand_s += dtm;
            if (st.cand_s >= (st.ref_confirmed ? p.mag_new_field_s : p.mag_new_field_first_s)) {
              const float rn = 1.0f / std::sqrt(st.cand_sdip * st.cand_sdip + st.cand_cdip * st.cand_cdip);
              st.ref_norm = st.cand_norm;
              st.ref_sdip = st.cand_sdip * rn;
              st.ref_cdip = st.cand_cdip * rn;
              st.ref_confirmed = true;
              st.cand_valid = false;
              st.undisturbed_s = p.mag_undisturbed_s;
              use = true;
            }
          }
        }
        // A sensor-frame offset (a magnet on the board): residual = m - R^T m_ref, low-passed.
        if (!use && p.mag_offset) {
          track_offset(m, rx, ry, rz, dtm, true);
          const float lim = p.mag_norm_th * st.ref_norm;
          if (dot3(st.off, st.off) > p.mag_offset_min_uT * p.mag_offset_min_uT && st.off_var < lim * lim) {
            const f4 mc = m - st.off;
            const float ex = dot3(rx, mc), ey = dot3(ry, mc), ez = dot3(rz, mc);
            const float ch = std::sqrt(ex * ex + ey * ey);
            const float cn = std::sqrt(ch * ch + ez * ez);
            if (std::fabs(cn - st.ref_norm) < lim &&
                dip_within(-ez / cn, ch / cn, st.ref_sdip, st.ref_cdip, c_.sin_dip_th)) {
              fx = ex;
              fy = ey;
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
        k = std::min(std::max(k, k0), 1.0f);
        const float c = st.qh[0] * st.qh[0] - st.qh[1] * st.qh[1], sn = 2.0f * st.qh[0] * st.qh[1];
        const float nx = c * fx - sn * fy, ny = sn * fx + c * fy;
        if (nx * nx + ny * ny > 0.0f) {
          turn_heading(st.qh, k * atan2_fast(nx, ny));
          if (!p.heading_only) {
            // Ablation: the field's whole direction corrects the attitude (tilt too), as the
            // paper's EKF does. In the heading-aligned frame the measured direction is about
            // (0, cdip, -sdip), the reference (0, rc, -rs): their cross product is about east. The
            // turn goes to the whole attitude before the heading, i.e. to q_gyr (as a gyro error
            // would), so the low-passed specific force takes tau_acc_s to undo it.
            const float ang = k * (cdip * -st.ref_sdip + sdip * st.ref_cdip);  // about east
            const float c2 = st.qh[0] * st.qh[0] - st.qh[1] * st.qh[1], s2 = 2.0f * st.qh[0] * st.qh[1];
            // east of the final frame in the pre-heading frame: R_z(-psi) e_x = (cos psi, -sin psi, 0)
            const f4 d_e = {1.0f, 0.5f * ang * c2, -0.5f * ang * s2, 0.0f};
            const f4 qtc = st.qt * f4{1.0f, -1.0f, -1.0f, -1.0f};
            st.qg = normalised(qmul(qmul(qmul(qtc, d_e), st.qt), st.qg));  // q_tilt* d_E q_tilt q_gyr
          }
        }
        st.mag_age_s = 0.0f;
        if (!fallback) st.good_age_s = 0.0f;
      }
    }
  }

  Output o;
  // q = q_head (x) q_tilt (x) q_gyr, with q_head = w + z k: w qa + z (k (x) qa)
  f4 qa = qmul(st.qt, st.qg);
  if (c_.lead_k != 0.0f) {
    // The output lead: the attitude output_lead_s ahead at the current rate, qa (x) (1, v) with
    // v = w output_lead_s / 2 in the sensor frame, scaled by 1 - |v|^2 / 2 (unit to fourth order).
    // Only the output turns: the frames the sensors are compared in stay where the samples are.
    qa = (qa + qmul(qa, shuf<3, 0, 1, 2>(lead))) * (1.0f - 0.5f * dot3(lead, lead));
  }
  f4 q = st.qh[0] * qa + st.qh[1] * (shuf<3, 2, 1, 0>(qa) * f4{-1.0f, -1.0f, 1.0f, 1.0f});
  const float qs = (q[0] + q[1]) + (q[2] + q[3]);
  if (!(qs - qs == 0.0f)) {
    // Not finite (nothing above should let it happen): start again from the next sample, bias
    // included, count it and say so; never hand a NaN on.
    const std::uint32_t n = state_resets_ + 1;
    reset();
    state_resets_ = n;
    flags |= kFlagStateReset | kFlagInitialising;
    q = f4{1.0f, 0.0f, 0.0f, 0.0f};
  }
  if (q[0] < 0.0f) q = -q;
  std::memcpy(o.q.data(), &q, sizeof o.q);
  const f4 rpy = v4::euler_zyx_rad(q) * kRadToDeg;
  o.euler_deg = {rpy[0], rpy[1], rpy[2]};
  o.euler_comp_deg = o.euler_deg;
  // No magnetometer sample has set the heading since the (re)initialisation: the yaw is arbitrary.
  if (st.mag_n == 0) flags |= kFlagNoHeading;
  o.flags = flags;
  o.gyro_bias_rads = {bias_used[0], bias_used[1], bias_used[2]};
  o.mag_age_s = st.mag_age_s;
  return o;
}

}  // namespace ahrs::core
