// The frame / rotation module of core/: quaternions, rotation matrices, ZYX Euler angles, ENU/NED
// (METHOD.md section 0). Every conversion between these outside the estimators' vector kernels uses
// this header; the float names (Quatf, Vec3f, Mat3f) are the production ones, the same templates in
// double are what the metrics (metrics.hpp) score with.
//
// Conventions: Hamilton product, scalar first {w, x, y, z}; q = q_nb maps body (sensor) vectors to
// the navigation frame: v_nav = q (x) [0, v_body] (x) q* = R(q) v_body. Matrices are row-major
// std::array rows, v' = M v. Euler angles are ZYX: R = Rz(yaw) Ry(pitch) Rx(roll), as [roll, pitch,
// yaw]. ENU: x east, y north, z up; NED: x north, y east, z down.
//
// Every function is a template on the scalar T (float or double), deduced from the arguments; a
// braced list argument (no deduction) means float. Header-only, noexcept, no heap, no OS headers.
//
// The estimators' hot paths keep their own vector forms of some of these (quaternion.hpp on Eigen
// vectors for TRIAD and the tests, vec4.hpp's four-lane euler_zyx_rad with atan2_fast, the EKF
// kernel's quat_mul4 / Rotation in attitude_estimator.cpp): see the comments there for how they
// differ. Their NED -> ENU output conversion is this header's enu_from_ned.
#pragma once

#include <array>
#include <cmath>

#include "ahrs/core/estimator.hpp"  // Vec3f, Quatf, NavFrame

namespace ahrs::core {

template <class T>
using Vec3 = std::array<T, 3>;
template <class T>
using Quat = std::array<T, 4>;  // {w, x, y, z}
template <class T>
using Mat3 = std::array<std::array<T, 3>, 3>;  // row-major: m[row][col], v' = M v

using Mat3f = Mat3<float>;
using Vec3d = Vec3<double>;
using Quatd = Quat<double>;
using Mat3d = Mat3<double>;

namespace frames_detail {
inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kInvSqrt2 = 0.70710678118654752440;
template <class T>
inline constexpr T kPiT = static_cast<T>(kPi);
template <class T>
inline constexpr T kRad2DegT = static_cast<T>(180.0 / kPi);
template <class T>
inline constexpr T kDeg2RadT = static_cast<T>(kPi / 180.0);
template <class T>
inline T clamp(T v, T lo, T hi) noexcept {
  return v < lo ? lo : (v > hi ? hi : v);
}
}  // namespace frames_detail

// ---- quaternions --------------------------------------------------------------------------------

// Hamilton product a (x) b (apply b first, then a).
template <class T = float>
[[nodiscard]] inline Quat<T> quat_mul(const Quat<T>& a, const Quat<T>& b) noexcept {
  return {a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
          a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
          a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
          a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]};
}

template <class T = float>
[[nodiscard]] inline Quat<T> quat_conj(const Quat<T>& q) noexcept {
  return {q[0], -q[1], -q[2], -q[3]};
}

// The same rotation with w >= 0: all four components negated when the sign bit of w is set (so
// w = -0 becomes +0 too, as the estimators' outputs always did).
template <class T = float>
[[nodiscard]] inline Quat<T> quat_positive(const Quat<T>& q) noexcept {
  if (std::signbit(q[0])) return {-q[0], -q[1], -q[2], -q[3]};
  return q;
}

// q / |q|. Returns false (q unchanged) when |q| is zero or not finite.
template <class T>
[[nodiscard]] inline bool quat_normalise(Quat<T>& q) noexcept {
  const T n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (!(n > T(0)) || !std::isfinite(n)) return false;
  for (T& v : q) v /= n;
  return true;
}

// ---- rotation matrices --------------------------------------------------------------------------

template <class T = float>
[[nodiscard]] inline Mat3<T> mat_mul(const Mat3<T>& a, const Mat3<T>& b) noexcept {
  Mat3<T> c{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
  return c;
}

template <class T = float>
[[nodiscard]] inline Mat3<T> transpose(const Mat3<T>& m) noexcept {
  return {{{m[0][0], m[1][0], m[2][0]}, {m[0][1], m[1][1], m[2][1]}, {m[0][2], m[1][2], m[2][2]}}};
}

template <class T = float>
[[nodiscard]] inline Vec3<T> mat_vec(const Mat3<T>& m, const Vec3<T>& v) noexcept {
  return {m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2], m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
          m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2]};
}

// R(q) = C_b^n with v_nav = R v_body, for a unit q (the same arithmetic as dcm_from_quat).
template <class T = float>
[[nodiscard]] inline Mat3<T> matrix_from_quat(const Quat<T>& q) noexcept {
  const T w = q[0], x = q[1], y = q[2], z = q[3];
  const T ww = w * w, xx = x * x, yy = y * y, zz = z * z;
  const T xy = x * y, xz = x * z, yz = y * z, wx = w * x, wy = w * y, wz = w * z;
  return {{{ww + xx - yy - zz, T(2) * (xy - wz), T(2) * (xz + wy)},
           {T(2) * (xy + wz), ww - xx + yy - zz, T(2) * (yz - wx)},
           {T(2) * (xz - wy), T(2) * (yz + wx), ww - xx - yy + zz}}};
}

// The unit quaternion of a rotation matrix (inverse of matrix_from_quat), Shepperd's method: the
// largest of w, x, y, z is taken from the diagonal, so it is well conditioned for every rotation,
// 180 degrees included. Normalised, w >= 0. A matrix that is not a rotation gives the quaternion of
// a nearby one; check with is_rotation() first where the input is not trusted.
template <class T = float>
[[nodiscard]] inline Quat<T> quat_from_matrix(const Mat3<T>& c) noexcept {
  const T tr = c[0][0] + c[1][1] + c[2][2];
  Quat<T> q;
  if (tr >= c[0][0] && tr >= c[1][1] && tr >= c[2][2]) {
    const T w = T(0.5) * std::sqrt(T(1) + tr);
    const T f = T(0.25) / w;
    q = {w, (c[2][1] - c[1][2]) * f, (c[0][2] - c[2][0]) * f, (c[1][0] - c[0][1]) * f};
  } else if (c[0][0] >= c[1][1] && c[0][0] >= c[2][2]) {
    const T x = T(0.5) * std::sqrt(T(1) + c[0][0] - c[1][1] - c[2][2]);
    const T f = T(0.25) / x;
    q = {(c[2][1] - c[1][2]) * f, x, (c[0][1] + c[1][0]) * f, (c[0][2] + c[2][0]) * f};
  } else if (c[1][1] >= c[2][2]) {
    const T y = T(0.5) * std::sqrt(T(1) - c[0][0] + c[1][1] - c[2][2]);
    const T f = T(0.25) / y;
    q = {(c[0][2] - c[2][0]) * f, (c[0][1] + c[1][0]) * f, y, (c[1][2] + c[2][1]) * f};
  } else {
    const T z = T(0.5) * std::sqrt(T(1) - c[0][0] - c[1][1] + c[2][2]);
    const T f = T(0.25) / z;
    q = {(c[1][0] - c[0][1]) * f, (c[0][2] + c[2][0]) * f, (c[1][2] + c[2][1]) * f, z};
  }
  (void)quat_normalise(q);
  return quat_positive(q);
}

// v_nav = R(q) v_body for a unit q, without forming R: v + w t + u x t, t = 2 u x v, u = (x, y, z).
template <class T = float>
[[nodiscard]] inline Vec3<T> rotate(const Quat<T>& q, const Vec3<T>& v) noexcept {
  const T ux = q[1], uy = q[2], uz = q[3];
  const T tx = T(2) * (uy * v[2] - uz * v[1]);
  const T ty = T(2) * (uz * v[0] - ux * v[2]);
  const T tz = T(2) * (ux * v[1] - uy * v[0]);
  return {v[0] + q[0] * tx + (uy * tz - uz * ty), v[1] + q[0] * ty + (uz * tx - ux * tz),
          v[2] + q[0] * tz + (ux * ty - uy * tx)};
}

// Orthonormal (|M M^T - I| <= tol element-wise) with det = +1 (within tol), all entries finite.
template <class T = float>
[[nodiscard]] inline bool is_rotation(const Mat3<T>& m, T tol) noexcept {
  for (const auto& row : m)
    for (T v : row)
      if (!std::isfinite(v)) return false;
  const Mat3<T> p = mat_mul(m, transpose(m));
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (!(std::fabs(p[i][j] - (i == j ? T(1) : T(0))) <= tol)) return false;
  const T det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  return std::fabs(det - T(1)) <= tol;
}

// ---- ZYX Euler angles ---------------------------------------------------------------------------

// [roll, pitch, yaw] [rad] of q = q_nb (frame -> nav), METHOD.md section 6: roll = atan2(R32, R33),
// pitch = asin(-R31) (clamped), yaw = atan2(R21, R11) in (-pi, pi] (atan2's -pi is returned as pi).
template <class T = float>
[[nodiscard]] inline Vec3<T> euler_zyx_rad(const Quat<T>& q) noexcept {
  const T w = q[0], x = q[1], y = q[2], z = q[3];
  const T roll = std::atan2(T(2) * (w * x + y * z), T(1) - T(2) * (x * x + y * y));
  const T pitch = std::asin(frames_detail::clamp(T(2) * (w * y - x * z), T(-1), T(1)));
  T yaw = std::atan2(T(2) * (w * z + x * y), T(1) - T(2) * (y * y + z * z));
  if (yaw == -frames_detail::kPiT<T>) yaw = frames_detail::kPiT<T>;
  return {roll, pitch, yaw};
}

// The same in degrees.
template <class T = float>
[[nodiscard]] inline Vec3<T> euler_zyx_deg(const Quat<T>& q) noexcept {
  const Vec3<T> e = euler_zyx_rad(q);
  constexpr T k = frames_detail::kRad2DegT<T>;
  return {e[0] * k, e[1] * k, e[2] * k};
}

// The inverse: q_nb = Rz(yaw) Ry(pitch) Rx(roll) from [roll, pitch, yaw] [rad]; unit, w >= 0.
template <class T = float>
[[nodiscard]] inline Quat<T> quat_from_euler_zyx_rad(const Vec3<T>& rpy) noexcept {
  const T hr = T(0.5) * rpy[0], hp = T(0.5) * rpy[1], hy = T(0.5) * rpy[2];
  const T cr = std::cos(hr), sr = std::sin(hr), cp = std::cos(hp), sp = std::sin(hp), cy = std::cos(hy),
          sy = std::sin(hy);
  return quat_positive(Quat<T>{cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr, cy * sp * cr + sy * cp * sr,
                               sy * cp * cr - cy * sp * sr});
}

// The same from degrees.
template <class T = float>
[[nodiscard]] inline Quat<T> quat_from_euler_zyx_deg(const Vec3<T>& rpy_deg) noexcept {
  constexpr T k = frames_detail::kDeg2RadT<T>;
  return quat_from_euler_zyx_rad(Vec3<T>{rpy_deg[0] * k, rpy_deg[1] * k, rpy_deg[2] * k});
}

// A heading (compass, clockwise from north) in [0, 360) degrees from a NED yaw [rad]; NaN stays NaN.
// (From an ENU yaw: heading_deg(pi/2 - yaw_enu).)
template <class T = float>
[[nodiscard]] inline T heading_deg(T yaw_rad) noexcept {
  T h = std::fmod(yaw_rad * frames_detail::kRad2DegT<T>, T(360));  // (-360, 360)
  if (h < T(0)) h += T(360);
  if (h >= T(360)) h -= T(360);  // -tiny + 360 rounds to 360
  return h;
}

// ---- ENU / NED ----------------------------------------------------------------------------------
// NED <- ENU and ENU <- NED are the same rotation, (x, y, z) -> (y, x, -z): the quaternion
// q_EN = (0, 1/sqrt2, 1/sqrt2, 0), an involution up to sign (q_EN (x) q_EN = -1).

// The same body's attitude relative to ENU from the one relative to NED: q_EN (x) q_body_ned
// (written out: the products with the zeros of q_EN dropped, the arithmetic the EKF always used).
// The sign is not normalised (apply quat_positive for w >= 0).
template <class T = float>
[[nodiscard]] inline Quat<T> enu_from_ned(const Quat<T>& q) noexcept {
  constexpr T r2 = static_cast<T>(frames_detail::kInvSqrt2);
  return {-r2 * (q[1] + q[2]), r2 * (q[0] + q[3]), r2 * (q[0] - q[3]), r2 * (q[2] - q[1])};
}

// The attitude relative to NED from the one relative to ENU: q_EN* (x) q_body_enu (the same rotation
// as q_EN (x) q, the opposite sign, so that enu_from_ned(ned_from_enu(q)) is q, not -q).
template <class T = float>
[[nodiscard]] inline Quat<T> ned_from_enu(const Quat<T>& q) noexcept {
  constexpr T r2 = static_cast<T>(frames_detail::kInvSqrt2);
  return {r2 * (q[1] + q[2]), -r2 * (q[0] + q[3]), -r2 * (q[0] - q[3]), -r2 * (q[2] - q[1])};
}

// q (frame -> nav) as frame -> ENU: enu_from_ned for NavFrame::Ned, unchanged for NavFrame::Enu.
template <class T = float>
[[nodiscard]] inline Quat<T> nav_to_enu(const Quat<T>& q_nav, NavFrame frame) noexcept {
  return frame == NavFrame::Enu ? q_nav : enu_from_ned(q_nav);
}

// The inverse: ned_from_enu for NavFrame::Ned, unchanged for NavFrame::Enu.
template <class T = float>
[[nodiscard]] inline Quat<T> enu_to_nav(const Quat<T>& q_enu, NavFrame frame) noexcept {
  return frame == NavFrame::Enu ? q_enu : ned_from_enu(q_enu);
}

}  // namespace ahrs::core
