#include "ahrs/drivers/synthetic_motion.hpp"

#include <cmath>

namespace ahrs::drivers {
namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr double kG = 9.80665;

// v_sensor = R(q)^T v_enu, q = sensor -> ENU (Hamilton, w first).
std::array<double, 3> rotate_inverse(const std::array<double, 4>& q, const std::array<double, 3>& v) {
  const double w = q[0], x = -q[1], y = -q[2], z = -q[3];  // conjugate
  // t = 2 * cross(q.xyz, v); v' = v + w t + cross(q.xyz, t)
  const double tx = 2.0 * (y * v[2] - z * v[1]);
  const double ty = 2.0 * (z * v[0] - x * v[2]);
  const double tz = 2.0 * (x * v[1] - y * v[0]);
  return {v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz),
          v[2] + w * tz + (x * ty - y * tx)};
}

bool any_nonzero(const std::array<double, 3>& v) { return v[0] != 0.0 || v[1] != 0.0 || v[2] != 0.0; }

// 0 -> 1 smoothly for x in [0, 1] (smootherstep, C2), clipped outside; f = S, d = S', dd = S''.
struct Smooth {
  double f, d, dd;
};
Smooth smootherstep(double x) {
  if (x <= 0.0) return {0.0, 0.0, 0.0};
  if (x >= 1.0) return {1.0, 0.0, 0.0};
  return {x * x * x * (10.0 + x * (-15.0 + 6.0 * x)), 30.0 * x * x * (1.0 - x) * (1.0 - x),
          60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)};
}
}  // namespace

std::array<double, 3> SyntheticMotion::gyro_bias_rads_at(double t) const noexcept {
  std::array<double, 3> b{};
  for (std::size_t i = 0; i < 3; ++i) b[i] = static_cast<double>(p_.gyro_bias_dps[i]) * kDeg;
  if (any_nonzero(p_.bias_step_rads) && t >= p_.bias_step_at_s)
    for (std::size_t i = 0; i < 3; ++i) b[i] += p_.bias_step_rads[i];
  return b;
}

bool SyntheticMotion::magnet_on_at(double t) const noexcept {
  return any_nonzero(p_.magnet_offset_uT) && t >= p_.magnet_on_s && t < p_.magnet_off_s;
}

bool SyntheticMotion::ext_field_on_at(double t) const noexcept {
  return any_nonzero(p_.ext_field_uT) && t >= p_.ext_field_on_s && t < p_.ext_field_off_s;
}

bool SyntheticMotion::lin_acc_on_at(double t) const noexcept {
  return p_.lin_acc_ms2 != 0.0 && t >= p_.lin_acc_on_s && t < p_.lin_acc_off_s;
}

std::array<double, 3> SyntheticMotion::lin_acc_enu_at(double t) const noexcept {
  if (!lin_acc_on_at(t)) return {0.0, 0.0, 0.0};
  // Position p = r e(t) u(t) about the start point, r = A / om^2: u = (cos, sin, 0) on the circle,
  // (sin, 0, 0) for the oscillation; e the envelope, smootherstep ramps at both ends, so position
  // and velocity start and end at 0. a = p'' = r (e'' u + 2 e' u' + e u''); |a| = A between the ramps.
  const double om = 2.0 * kPi * p_.lin_acc_freq_hz;
  const double tl = t - p_.lin_acc_on_s;
  double e = 1.0, de = 0.0, dde = 0.0;
  const double T = p_.lin_acc_ramp_s;
  if (T > 0.0) {
    const Smooth up = smootherstep(tl / T), down = smootherstep((p_.lin_acc_off_s - t) / T);
    e = up.f * down.f;
    de = (up.d * down.f - up.f * down.d) / T;
    dde = (up.dd * down.f - 2.0 * up.d * down.d + up.f * down.dd) / (T * T);
  }
  const double r = om > 0.0 ? p_.lin_acc_ms2 / (om * om) : 0.0;
  const double c = std::cos(om * tl), sn = std::sin(om * tl);
  if (p_.lin_acc_circular) {
    // u = (c, s), u' = om (-s, c), u'' = -om^2 (c, s)
    return {r * (dde * c - 2.0 * de * om * sn - e * om * om * c), r * (dde * sn + 2.0 * de * om * c - e * om * om * sn),
            0.0};
  }
  // u = (s, 0), u' = om (c, 0), u'' = -om^2 (s, 0)
  return {r * (dde * sn + 2.0 * de * om * c - e * om * om * sn), 0.0, 0.0};
}

std::array<double, 4> SyntheticMotion::pose(int k) const noexcept {
  // The sensor axis that points up in each pose: the six faces, then six edges between them (every
  // pair of axes with both signs of their product: the cross-axis terms of a calibration need them).
  static constexpr std::array<std::array<double, 3>, 12> kUp{{{0, 0, 1},
                                                               {1, 0, 0},
                                                               {0, 0, -1},
                                                               {-1, 0, 0},
                                                               {0, 1, 0},
                                                               {0, -1, 0},
                                                               {1, 1, 0},
                                                               {-1, 1, 0},
                                                               {1, 0, 1},
                                                               {1, 0, -1},
                                                               {0, 1, 1},
                                                               {0, -1, 1}}};
  const int n = p_.poses == 12 ? 12 : 6;
  const auto& u = kUp[static_cast<std::size_t>(((k % n) + n) % n)];
  const double un = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
  const std::array<double, 3> a{u[0] / un, u[1] / un, u[2] / un};
  // R a = up: about a x up by acos(a_z); a = -up: half a turn about x.
  std::array<double, 3> ax{a[1], -a[0], 0.0};
  const double an = std::sqrt(ax[0] * ax[0] + ax[1] * ax[1]);
  if (an < 1e-12) return a[2] > 0 ? std::array<double, 4>{1, 0, 0, 0} : std::array<double, 4>{0, 1, 0, 0};
  const double ang = std::acos(a[2]);
  const double sh = std::sin(ang / 2) / an;
  return {std::cos(ang / 2), ax[0] * sh, ax[1] * sh, 0.0};
}

// The pose sequence: segment k holds pose k for pose_hold_s, then turns to pose k + 1. The turn's
// axis and angle come from the orientation reached (q_), so small integration errors do not add up.
bool SyntheticMotion::pose_rate(double t, std::array<double, 3>& w) noexcept {
  w = {0.0, 0.0, 0.0};
  const double seg_s = p_.pose_hold_s + p_.pose_turn_s;
  const auto seg = static_cast<std::int64_t>(std::floor(t / seg_s));
  const double tau = t - static_cast<double>(seg) * seg_s - p_.pose_hold_s;
  if (tau < 0.0) return true;
  if (seg != turn_seg_) {
    const std::array<double, 4> a = q_, b = pose(static_cast<int>((seg + 1) % 12));
    // d = conj(a) * b: the turn in the body frame
    std::array<double, 4> d{a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3],
                            a[0] * b[1] - a[1] * b[0] - a[2] * b[3] + a[3] * b[2],
                            a[0] * b[2] + a[1] * b[3] - a[2] * b[0] - a[3] * b[1],
                            a[0] * b[3] - a[1] * b[2] + a[2] * b[1] - a[3] * b[0]};
    if (d[0] < 0.0)
      for (auto& v : d) v = -v;
    const double vn = std::sqrt(d[1] * d[1] + d[2] * d[2] + d[3] * d[3]);
    turn_angle_ = 2.0 * std::atan2(vn, d[0]);
    turn_axis_ = vn > 0.0 ? std::array<double, 3>{d[1] / vn, d[2] / vn, d[3] / vn} : std::array<double, 3>{1, 0, 0};
    turn_seg_ = seg;
  }
  const Smooth sm = smootherstep(tau / p_.pose_turn_s);
  for (std::size_t i = 0; i < 3; ++i) w[i] = turn_axis_[i] * turn_angle_ * sm.d / p_.pose_turn_s;
  return false;
}

SyntheticMotion::SyntheticMotion(const SyntheticMotionParams& p) noexcept : p_(p) { restart(); }

void SyntheticMotion::restart() noexcept {
  rng_ = p_.seed * 0x9E3779B97F4A7C15ull + 0x2545F4914F6CDD1Dull;
  index_ = 0;
  // Start tilted and turned a little, so no axis is special.
  const double a = 0.3, ax = 0.48, ay = 0.6, az = 0.64;  // unit axis
  q_ = {std::cos(a / 2), ax * std::sin(a / 2), ay * std::sin(a / 2), az * std::sin(a / 2)};
  if (!p_.moving || p_.poses > 0) q_ = {1.0, 0.0, 0.0, 0.0};
  turn_seg_ = -1;
}

std::uint64_t SyntheticMotion::next_u64() noexcept {  // splitmix64
  std::uint64_t z = (rng_ += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

double SyntheticMotion::gauss() noexcept {  // Box-Muller, one value per call
  const double u1 = (static_cast<double>(next_u64() >> 11) + 1.0) * (1.0 / 9007199254740993.0);
  const double u2 = static_cast<double>(next_u64() >> 11) * (1.0 / 9007199254740992.0);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

hal::Status SyntheticMotion::next(TruthSample& out) noexcept {
  const double dt = 1.0 / p_.rate_hz;
  const double t = static_cast<double>(index_) * dt;
  if (t > p_.duration_s) return hal::Status::NoData;
  const bool posing = p_.poses > 0;
  std::array<double, 3> w{};  // angular rate (sensor frame), smooth
  const bool held = posing && pose_rate(t, w);
  const bool resting = posing ? held : !p_.moving || t < p_.rest_s;
  const double tm = t - (p_.moving ? p_.rest_s : 0.0);  // time of the motion (0 when it starts)

  if (!resting && !posing) {
    const double f = p_.rot_base_freq_hz, A = p_.rot_amplitude_rads;
    w = {A * std::sin(2 * kPi * f * tm) * std::cos(2 * kPi * 0.31 * f * tm),
         A * 0.8 * std::sin(2 * kPi * 1.7 * f * tm + 1.0),
         A * 0.6 * std::sin(2 * kPi * 2.3 * f * tm + 2.0)};
  }
  // Translation: p = A sin(2 pi f t + phase_i), a = -A (2 pi f)^2 sin(...), ENU.
  std::array<double, 3> acc_enu{0.0, 0.0, kG};
  if (!resting && !posing) {
    const double om = 2 * kPi * p_.trans_freq_hz;
    for (int i = 0; i < 3; ++i)
      acc_enu[static_cast<std::size_t>(i)] -=
          p_.trans_amplitude_m * om * om * std::sin(om * tm + 0.9 * i);
  }
  const bool lin_acc = lin_acc_on_at(t);
  if (lin_acc) {
    const std::array<double, 3> al = lin_acc_enu_at(t);
    for (std::size_t i = 0; i < 3; ++i) acc_enu[i] += al[i];
  }
  const double dip = static_cast<double>(p_.dip_deg) * kDeg;
  const double B = static_cast<double>(p_.field_uT);
  std::array<double, 3> mag_enu{0.0, B * std::cos(dip), -B * std::sin(dip)};
  if (ext_field_on_at(t))
    for (std::size_t i = 0; i < 3; ++i) mag_enu[i] += p_.ext_field_uT[i];

  std::array<double, 3> f_s = rotate_inverse(q_, acc_enu);
  std::array<double, 3> m_s = rotate_inverse(q_, mag_enu);
  if (magnet_on_at(t))
    for (std::size_t i = 0; i < 3; ++i) m_s[i] += p_.magnet_offset_uT[i];
  // sensor errors (identity by default)
  const std::array<double, 3> m_true = m_s;
  for (std::size_t i = 0; i < 3; ++i) {
    m_s[i] = p_.soft_iron[3 * i] * m_true[0] + p_.soft_iron[3 * i + 1] * m_true[1] + p_.soft_iron[3 * i + 2] * m_true[2] +
             p_.hard_iron_uT[i];
    f_s[i] = p_.acc_scale[i] * f_s[i] + p_.acc_offset_ms2[i];
  }
  const std::array<double, 3> bias = gyro_bias_rads_at(t);

  const double sg = p_.noise ? static_cast<double>(p_.gyro_noise_dps_rtHz) * kDeg * std::sqrt(p_.rate_hz / 2) : 0.0;
  const double sa = p_.noise ? static_cast<double>(p_.accel_noise_ug_rtHz) * 1e-6 * kG * std::sqrt(p_.rate_hz / 2) : 0.0;
  const double sm = p_.noise ? static_cast<double>(p_.mag_noise_uT) : 0.0;

  out.t_ns = static_cast<std::int64_t>(std::llround(t * 1e9));
  for (std::size_t i = 0; i < 3; ++i) {
    out.gyr_rads[i] = static_cast<float>(w[i] + bias[i] + sg * gauss());
    out.acc_ms2[i] = static_cast<float>(f_s[i] + sa * gauss());
    out.mag_uT[i] = static_cast<float>(m_s[i] + sm * gauss());
  }
  out.ref_q = {static_cast<float>(q_[0]), static_cast<float>(q_[1]), static_cast<float>(q_[2]),
               static_cast<float>(q_[3])};
  out.has_ref = true;
  out.moving = !resting || lin_acc;  // translated: not at rest either

  // Integrate the true rate over one step (exact for constant w): q <- q * exp(w dt / 2).
  const double wn = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
  if (wn > 0.0) {
    const double h = wn * dt / 2, s = std::sin(h) / wn;
    const std::array<double, 4> d{std::cos(h), w[0] * s, w[1] * s, w[2] * s};
    const auto& a = q_;
    std::array<double, 4> r{a[0] * d[0] - a[1] * d[1] - a[2] * d[2] - a[3] * d[3],
                            a[0] * d[1] + a[1] * d[0] + a[2] * d[3] - a[3] * d[2],
                            a[0] * d[2] - a[1] * d[3] + a[2] * d[0] + a[3] * d[1],
                            a[0] * d[3] + a[1] * d[2] - a[2] * d[1] + a[3] * d[0]};
    const double n = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
    for (auto& c : r) c /= n;
    q_ = r;
  }
  ++index_;
  return hal::Status::Ok;
}

}  // namespace ahrs::drivers
