// The Eigen forms of the quaternion / rotation module (rotation.hpp has the conventions and the
// table of twins): the EKF's own types (Quat4, V3, M3, M4) and its building blocks (Xi, Omega, the
// transition matrix, the nav-vector measurement and its Jacobian), TRIAD's quat_from_dcm, and the
// scalar fast paths of the estimators (atan2_fast, cos_sinc, wrap_deg).
//
// Header-only, fixed-size float, allocation-free, exception-free, no OS headers.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross()
#include <cmath>

#include "ahrs/core/rotation.hpp"

namespace ahrs::core {

using Quat4 = Eigen::Vector4f;  // {w, x, y, z}
using V3 = Eigen::Vector3f;
using M3 = Eigen::Matrix3f;
using M4 = Eigen::Matrix4f;

// Hamilton product a (x) b.
inline Quat4 quat_mul(const Quat4& a, const Quat4& b) noexcept {
  return Quat4(a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
               a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
               a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
               a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]);
}

inline Quat4 quat_conj(const Quat4& q) noexcept { return Quat4(q[0], -q[1], -q[2], -q[3]); }

// C_b^n(q) (METHOD.md section 0), valid for unit q.
inline M3 dcm_from_quat(const Quat4& q) noexcept {
  const float w = q[0], x = q[1], y = q[2], z = q[3];
  const float ww = w * w, xx = x * x, yy = y * y, zz = z * z;
  const float xy = x * y, xz = x * z, yz = y * z, wx = w * x, wy = w * y, wz = w * z;
  M3 c;  // element-wise: Eigen's comma initializer costs ~10x more here
  c(0, 0) = ww + xx - yy - zz;
  c(0, 1) = 2.0f * (xy - wz);
  c(0, 2) = 2.0f * (xz + wy);
  c(1, 0) = 2.0f * (xy + wz);
  c(1, 1) = ww - xx + yy - zz;
  c(1, 2) = 2.0f * (yz - wx);
  c(2, 0) = 2.0f * (xz - wy);
  c(2, 1) = 2.0f * (yz + wx);
  c(2, 2) = ww - xx - yy + zz;
  return c;
}

// v^n = C_b^n(q) v^b for unit q, without forming C (v + 2w (u x v) + 2 u x (u x v)).
inline V3 rotate_body_to_nav(const Quat4& q, const V3& v) noexcept {
  const V3 u(q[1], q[2], q[3]);
  const V3 t = 2.0f * u.cross(v);
  return v + q[0] * t + u.cross(t);
}

// Shepperd's method (METHOD.md section 2): quaternion of C = C_b^n, robust for every rotation
// including those near 180 degrees. Result normalised, w >= 0.
inline Quat4 quat_from_dcm(const M3& c) noexcept {
  const float tr = c(0, 0) + c(1, 1) + c(2, 2);
  Quat4 q;
  if (tr >= c(0, 0) && tr >= c(1, 1) && tr >= c(2, 2)) {
    const float w = 0.5f * std::sqrt(1.0f + tr);
    const float f = 0.25f / w;
    q = Quat4(w, (c(2, 1) - c(1, 2)) * f, (c(0, 2) - c(2, 0)) * f, (c(1, 0) - c(0, 1)) * f);
  } else if (c(0, 0) >= c(1, 1) && c(0, 0) >= c(2, 2)) {
    const float x = 0.5f * std::sqrt(1.0f + c(0, 0) - c(1, 1) - c(2, 2));
    const float f = 0.25f / x;
    q = Quat4((c(2, 1) - c(1, 2)) * f, x, (c(0, 1) + c(1, 0)) * f, (c(0, 2) + c(2, 0)) * f);
  } else if (c(1, 1) >= c(2, 2)) {
    const float y = 0.5f * std::sqrt(1.0f - c(0, 0) + c(1, 1) - c(2, 2));
    const float f = 0.25f / y;
    q = Quat4((c(0, 2) - c(2, 0)) * f, (c(0, 1) + c(1, 0)) * f, y, (c(1, 2) + c(2, 1)) * f);
  } else {
    const float z = 0.5f * std::sqrt(1.0f - c(0, 0) - c(1, 1) + c(2, 2));
    const float f = 0.25f / z;
    q = Quat4((c(1, 0) - c(0, 1)) * f, (c(0, 2) + c(2, 0)) * f, (c(1, 2) + c(2, 1)) * f, z);
  }
  q.normalize();
  if (q[0] < 0.0f) q = -q;
  return q;
}

// Xi(q) (the paper's vartheta, 4x3): q (x) [0, v] = Xi(q) v, Xi(q)^T q = 0.
inline Eigen::Matrix<float, 4, 3> xi_matrix(const Quat4& q) noexcept {
  Eigen::Matrix<float, 4, 3> m;
  m << -q[1], -q[2], -q[3],  //
      q[0], -q[3], q[2],     //
      q[3], q[0], -q[1],     //
      -q[2], q[1], q[0];
  return m;
}

// Xi(q) Xi(q)^T = |q|^2 I4 - q q^T exactly ([q, Xi(q)] has orthogonal columns of norm |q|), which
// is how the estimator forms Q and P0 (10 products instead of a 4x3x4 product).
inline M4 xi_xi_t(const Quat4& q) noexcept {
  return q.squaredNorm() * M4::Identity() - q * q.transpose();
}

// Omega(w) (the paper's mu, 4x4 skew): q_dot = 1/2 Omega(w) q = 1/2 q (x) [0, w].
inline M4 omega_matrix(const V3& w) noexcept {
  M4 m;
  m << 0.0f, -w[0], -w[1], -w[2],  //
      w[0], 0.0f, w[2], -w[1],     //
      w[1], -w[2], 0.0f, w[0],     //
      w[2], w[1], -w[0], 0.0f;
  return m;
}

// cos(a) and sin(a)/a. For |a| < 0.25 rad (a step of 0.5 rad, i.e. > 190 rad/s at 400 Hz) the
// truncated series is used: the first omitted terms are a^8/40320 and a^8/362880, < 4e-10, i.e.
// far below float resolution, so the result is exact in float and needs no sin/cos call.
inline void cos_sinc(float a, float& c, float& s) noexcept {
  const float a2 = a * a;
  if (a2 < 0.0625f) {
    c = 1.0f - a2 * (0.5f - a2 * (1.0f / 24.0f - a2 * (1.0f / 720.0f)));
    s = 1.0f - a2 * (1.0f / 6.0f - a2 * (1.0f / 120.0f - a2 * (1.0f / 5040.0f)));
  } else {
    c = std::cos(a);
    s = std::sin(a) / a;
  }
}

// cos(a) and sin(a)/a from a^2 (the same function as cos_sinc; the series needs no square root).
inline void cos_sinc_sq(float a2, float& c, float& s) noexcept {
  if (a2 < 0.0625f) {
    c = 1.0f - a2 * (0.5f - a2 * (1.0f / 24.0f - a2 * (1.0f / 720.0f)));
    s = 1.0f - a2 * (1.0f / 6.0f - a2 * (1.0f / 120.0f - a2 * (1.0f / 5040.0f)));
  } else {
    const float a = std::sqrt(a2);
    c = std::cos(a);
    s = std::sin(a) / a;
  }
}

// F_k = cos(theta/2) I4 + (dt/2) sinc(theta/2) Omega(w), theta = |w| dt (METHOD.md section 3).
// Orthogonal (norm-preserving) and exact for a rate constant over the step.
inline M4 transition_matrix(const V3& w, float dt) noexcept {
  float c = 1.0f, s = 1.0f;
  cos_sinc(0.5f * w.norm() * dt, c, s);
  return c * M4::Identity() + (0.5f * dt * s) * omega_matrix(w);
}

// The predicted measurement of a constant nav vector r: h_r(q) = C_n^b(q) r (homogeneous quadratic
// in q), and its Jacobian dh_r/dq = 2 [a | (v.r) I3 + [a x]] with a = w r + r x v, q = [w, v]
// (METHOD.md section 4, general form; for NED up/north its rows are 2*H9 of Eq. 9).
inline V3 predict_nav_vector(const Quat4& q, const V3& r) noexcept {
  const V3 v(q[1], q[2], q[3]);
  const V3 a = q[0] * r + r.cross(v);
  return q[0] * a + v.dot(r) * v + a.cross(v);
}
inline Eigen::Matrix<float, 3, 4> nav_vector_jacobian(const Quat4& q, const V3& r) noexcept {
  const V3 v(q[1], q[2], q[3]);
  const V3 a = q[0] * r + r.cross(v);
  const float d = v.dot(r);
  Eigen::Matrix<float, 3, 4> j;
  j << a[0], d, -a[2], a[1],  //
      a[1], a[2], d, -a[0],   //
      a[2], -a[1], a[0], d;
  return 2.0f * j;
}

// Euler angles ZYX (METHOD.md section 6) of a unit quaternion, radians: roll, pitch, yaw.
inline V3 euler_zyx(const Quat4& q) noexcept {
  const float w = q[0], x = q[1], y = q[2], z = q[3];
  const float sp = 2.0f * (w * y - x * z);
  return V3(std::atan2(2.0f * (w * x + y * z), 1.0f - 2.0f * (x * x + y * y)),
            std::asin(sp > 1.0f ? 1.0f : (sp < -1.0f ? -1.0f : sp)),
            std::atan2(2.0f * (w * z + x * y), 1.0f - 2.0f * (y * y + z * z)));
}

// atan2(y, x) in (-pi, pi] as atan(y/x) plus the quadrant: the same function, with one rounding of
// y/x (relative 2^-24, which moves the result by at most half an ulp-equivalent) in front of a
// correctly-rounded-class atanf; about half the instructions of glibc's atan2f on x86-64.
// atan2_via_atan(0, 0) = 0; non-finite input gives NaN (as std::atan2 does for NaN).
inline float atan2_via_atan(float y, float x) noexcept {
  constexpr float kPi = 3.14159265358979f;
  constexpr float kHalfPi = 1.57079632679490f;
  if (x > 0.0f) return std::atan(y / x);
  if (x < 0.0f) return std::atan(y / x) + (y >= 0.0f ? kPi : -kPi);
  if (y > 0.0f) return kHalfPi;
  if (y < 0.0f) return -kHalfPi;
  return y == 0.0f ? 0.0f : y;  // y NaN stays NaN
}

// atan2(y, x) in [-pi, pi] (float pi) without a libm call (the estimator's per-sample path: alpha and the
// Euler angles). Octant reduction to t = min/max in [0, 1], then atan(t) = pi/4 + atan((t-1)/(t+1))
// above tan(pi/8), so the odd polynomial (Cephes atanf, degree 9) only sees |t| <= tan(pi/8).
// One division, no table. Error against the double atan2 of the float inputs <= 3e-7 rad over the
// whole plane (host_tests/core checks 2e7 random points and the quadrant edges), i.e. ~1.7e-5 deg,
// about one float ulp of pi. Same edge cases as atan2_via_atan: (0, 0) -> 0, (+-0, x < 0) -> +pi,
// NaN in -> NaN out.
inline float atan2_fast(float y, float x) noexcept {
  constexpr float kPi = 3.14159265358979f;
  constexpr float kHalfPi = 1.57079632679490f;
  constexpr float kQuarterPi = 0.785398163397448f;
  constexpr float kTanPi8 = 0.414213562373095f;
  const float ax = std::fabs(x), ay = std::fabs(y);
  const bool swap = ay > ax;
  const float n = swap ? ax : ay, d = swap ? ay : ax;  // n <= d (NaN: d or n is NaN)
  if (!(d > 0.0f)) return d == 0.0f ? 0.0f : d;        // (0, 0) -> 0; NaN x stays NaN
  const bool mid = n > kTanPi8 * d;
  const float t = mid ? (n - d) / (n + d) : n / d;  // |t| <= tan(pi/8)
  const float z = t * t;
  float r = t + t * z * (((8.05374449538e-2f * z - 1.38776856032e-1f) * z + 1.99777106478e-1f) * z -
                         3.33329491539e-1f);
  if (mid) r += kQuarterPi;
  if (swap) r = kHalfPi - r;
  if (x < 0.0f) r = kPi - r;
  return y < 0.0f ? -r : r;
}

// Wraps an angle in degrees to (-180, 180].
inline float wrap_deg(float a) noexcept {
  if (a > -180.0f && a <= 180.0f) return a;
  return a - 360.0f * std::ceil((a - 180.0f) / 360.0f);
}

constexpr float kRadToDeg = 57.29577951308232f;
constexpr float kDegToRad = 0.017453292519943295f;

}  // namespace ahrs::core
