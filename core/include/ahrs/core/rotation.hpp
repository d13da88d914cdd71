// The quaternion / rotation module of core/ (METHOD.md section 0): quaternions, rotation matrices,
// ZYX Euler angles, ENU/NED, heading, and the 4-lane forms the estimators' kernels build on. Every
// conversion between these outside the estimators' private kernels uses this module. It is two
// headers: this one (std::array templates and the 4-lane forms, no Eigen) and rotation_eigen.hpp
// (the same operations on Eigen vectors for the EKF, TRIAD and the synthetic IMU, plus the scalar
// fast paths); they are apart only so that the sources that need no Eigen do not compile it.
//
// Conventions: Hamilton product, scalar first {w, x, y, z}; q = q_nb maps body vectors (the
// estimator's body frame: the sensor axes after the mount rotation) to the navigation frame:
// v_nav = q (x) [0, v_body] (x) q* = R(q) v_body. Matrices are row-major std::array rows, v' = M v.
// Euler angles are ZYX: R = Rz(yaw) Ry(pitch) Rx(roll), as [roll, pitch, yaw]. ENU: x east, y north,
// z up; NED: x north, y east, z down.
//
// The array API is templates on the scalar T (float or double), deduced from the arguments; a braced
// list argument (no deduction) means float. The float names (Quatf, Vec3f, Mat3f) are the production
// ones; the same templates in double are what the metrics (metrics.hpp) score with.
//
// Twins: one operation in several forms. "A = B" means the same arithmetic (bit for bit in float,
// with -ffp-contract=off); "A ~ B" the same function with other roundings or edge cases, as said.
// [array] is this header's std::array API, [eigen] rotation_eigen.hpp, [v4] this header's 4-lane
// forms, [ekf] and [robust] the kernels' private helpers in attitude_estimator.cpp and
// robust_estimator.cpp.
//
//   a (x) b          [array] quat_mul = [eigen] quat_mul = [ekf] quat_mul4 = [robust] qmul
//   q*               [array] quat_conj = [eigen] quat_conj
//   R(q) = C_b^n     [array] matrix_from_quat = [eigen] dcm_from_quat (column-major storage)
//                    ~ [robust] rows_of (the rows, from (w^2 - |v|^2) I + 2 v v^T + 2 w [v]x)
//   R(q) v           [array] rotate = [eigen] rotate_body_to_nav = [ekf] Rotation::apply (on [0, v])
//                    = [robust] rotate (on [v, 0])
//   q of R           [array] quat_from_matrix ~ [eigen] quat_from_dcm (Eigen's normalize(): a
//                    vectorised sum of squares, may differ in the last bit)
//   q / |q|          [array] quat_normalise ~ [robust] normalised (q times 1/sqrt), renormalised
//                    (first order, no sqrt) ~ [ekf] EstimatorKernel::normalise (with the covariance)
//   u x v            [eigen] V3::cross ~ [ekf] cross3 (on [0, v]) ~ [robust] cross3 (on [v, 0])
//   ZYX Euler [rad]  [array] euler_zyx_rad (std::atan2 / std::asin, yaw -pi returned as +pi)
//                    = [eigen] euler_zyx except that its yaw -pi stays -pi
//                    ~ [v4] euler_zyx_rad (atan2_fast4, pitch by atan2; <= 3e-7 rad; -pi stays)
//   atan2            std::atan2 ~ [eigen] atan2_fast (<= 3e-7 rad), atan2_via_atan
//                    ~ [v4] atan2_fast4 (atan2_fast's algorithm, branch-free on four lanes)
//   cos, sin(a)/a    [eigen] cos_sinc, cos_sinc_sq ~ [ekf] EstimatorKernel::predict (cos_sinc_sq's
//                    series on two lanes); [robust] turn_heading calls cos_sinc_sq
//   NED <-> ENU      [array] enu_from_ned, ned_from_enu, nav_to_enu, enu_to_nav (the EKF's output
//                    calls enu_from_ned)
//   Sample -> lanes  [v4] load_sample = load_sample_by_element (core_math_test checks both)
//   wrap to 180 deg  [eigen] wrap_deg (float) ~ metrics.hpp wrap_deg (double)
//
// The kernels' own helpers stay private to attitude_estimator.cpp (EKF: lanes [w, x, y, z] and
// nav vectors [0, x, y, z]) and robust_estimator.cpp (vectors [x, y, z, 0]): their lane layouts
// differ, so they are not shared.
//
// Header-only, noexcept, no heap, no OS headers.
#pragma once

#include <array>
#include <cmath>
#include <cstddef>
#include <cstring>

#include "ahrs/core/estimator.hpp"  // Vec3f, Quatf, NavFrame, Sample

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

// ---- 4 lanes ------------------------------------------------------------------------------------
// 4-float vectors for the estimators' hot paths (GCC/Clang vector extension: SSE on x86-64, NEON on
// aarch64, scalar code where the target has no vector unit), atan2 and the ZYX Euler angles on four
// lanes at once, and a Sample read into lanes.
namespace ahrs::core::v4 {

typedef float f4 __attribute__((vector_size(16)));
typedef int i4 __attribute__((vector_size(16)));

template <int A, int B, int C, int D>
inline f4 shuf(f4 v) noexcept {
#if defined(__clang__)
  return __builtin_shufflevector(v, v, A, B, C, D);
#else
  return __builtin_shuffle(v, i4{A, B, C, D});
#endif
}
// Lanes of a (0-3) and b (4-7).
template <int A, int B, int C, int D>
inline f4 shuf2(f4 a, f4 b) noexcept {
#if defined(__clang__)
  return __builtin_shufflevector(a, b, A, B, C, D);
#else
  return __builtin_shuffle(a, b, i4{A, B, C, D});
#endif
}
template <int I>
inline f4 bc(f4 v) noexcept {
  return shuf<I, I, I, I>(v);
}
inline f4 splat(float x) noexcept { return f4{x, x, x, x}; }
inline i4 bits(f4 v) noexcept { return reinterpret_cast<i4>(v); }
inline f4 from_bits(i4 v) noexcept { return reinterpret_cast<f4>(v); }
inline f4 load4(const void* p) noexcept {
  f4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline void store4(f4 v, void* p) noexcept { std::memcpy(p, &v, sizeof v); }

// atan2(y, x) lane by lane, in [-pi, pi]: the same algorithm and polynomial as atan2_fast
// (rotation_eigen.hpp), branch-free: octant reduction by min/max, tan(pi/8) reduction, odd degree-9
// polynomial, quadrant by sign masks. Error <= 3e-7 rad against the double atan2 of the float
// inputs (host_tests/core). (0, 0) -> 0 and (+-0, x < 0) -> +pi as atan2_fast. For finite input
// only (the estimator calls it on the entries of a rotation matrix).
inline f4 atan2_fast4(f4 y, f4 x) noexcept {
  constexpr i4 kSign = {static_cast<int>(0x80000000u), static_cast<int>(0x80000000u),
                        static_cast<int>(0x80000000u), static_cast<int>(0x80000000u)};
  constexpr f4 kZero = {0.0f, 0.0f, 0.0f, 0.0f}, kOne = {1.0f, 1.0f, 1.0f, 1.0f};
  constexpr f4 kTanPi8 = {0.414213562373095f, 0.414213562373095f, 0.414213562373095f, 0.414213562373095f};
  constexpr f4 kC4 = {8.05374449538e-2f, 8.05374449538e-2f, 8.05374449538e-2f, 8.05374449538e-2f};
  constexpr f4 kC3 = {1.38776856032e-1f, 1.38776856032e-1f, 1.38776856032e-1f, 1.38776856032e-1f};
  constexpr f4 kC2 = {1.99777106478e-1f, 1.99777106478e-1f, 1.99777106478e-1f, 1.99777106478e-1f};
  constexpr f4 kC1 = {3.33329491539e-1f, 3.33329491539e-1f, 3.33329491539e-1f, 3.33329491539e-1f};
  constexpr f4 kQuarterPi = {0.785398163397448f, 0.785398163397448f, 0.785398163397448f, 0.785398163397448f};
  constexpr f4 kHalfPi = {1.57079632679490f, 1.57079632679490f, 1.57079632679490f, 1.57079632679490f};
  constexpr f4 kPi = {3.14159265358979f, 3.14159265358979f, 3.14159265358979f, 3.14159265358979f};
  const f4 ax = from_bits(bits(x) & ~kSign), ay = from_bits(bits(y) & ~kSign);
  const i4 swap = ay > ax;
  const f4 n = from_bits((bits(ax) & swap) | (bits(ay) & ~swap));  // min
  f4 d = from_bits((bits(ay) & swap) | (bits(ax) & ~swap));        // max
  d = from_bits(bits(d) | ((d == kZero) & bits(kOne)));            // (0, 0): t = 0 / 1
  const i4 mid = n > d * kTanPi8;
  const f4 t = (n - from_bits(bits(d) & mid)) / (d + from_bits(bits(n) & mid));  // |t| <= tan(pi/8)
  const f4 z = t * t;
  f4 r = ((kC4 * z - kC3) * z + kC2) * z - kC1;
  r = t + t * z * r;
  r += from_bits(bits(kQuarterPi) & mid);
  r = from_bits(bits(r) ^ (swap & kSign)) + from_bits(bits(kHalfPi) & swap);  // pi/2 - r
  const i4 neg_x = x < kZero;
  r = from_bits(bits(r) ^ (neg_x & kSign)) + from_bits(bits(kPi) & neg_x);  // pi - r
  return from_bits(bits(r) ^ ((y < kZero) & kSign));
}

// ZYX Euler angles [roll, pitch, yaw, -] in radians of the unit quaternion q = [w, x, y, z] (C = C_b^n
// = Rz(yaw) Ry(pitch) Rx(roll), METHOD.md section 6): roll = atan2(C32, C33), pitch = asin(-C31),
// yaw = atan2(C21, C11), with C32 = 2(yz + wx), -C31 = 2(wy - xz), C21 = 2(xy + wz),
// C33 = 1 - 2(xx + yy), C11 = 1 - 2(yy + zz). Pitch as atan2(-C31, |(C32, C33)|) (the rows of C
// are unit): the same angle, better conditioned near +-90 deg, no clamp; the three atan2 in one
// vector call (no libm call). Lane 3 is unused. The estimators' per-sample Euler output; it differs
// from the array euler_zyx_rad above (std::atan2 / std::asin) by <= 3e-7 rad (atan2_fast), and its yaw
// may be -pi where the array form returns +pi.
inline f4 euler_zyx_rad(f4 q) noexcept {
  const f4 yv = (shuf<2, 0, 1, 3>(q) * shuf<3, 2, 2, 3>(q) + shuf<0, 1, 0, 3>(q) * shuf<1, 3, 3, 3>(q) *
                 f4{1.0f, -1.0f, 1.0f, 1.0f}) * 2.0f;  // [C32, -C31, C21, -]
  const f4 sq = q * q;
  f4 xv = f4{1.0f, 1.0f, 1.0f, 1.0f} - (shuf<1, 0, 2, 0>(sq) + shuf<2, 0, 3, 0>(sq)) * 2.0f;  // [C33, -, C11, -]
  xv[1] = std::sqrt(yv[0] * yv[0] + xv[0] * xv[0]);
  return atan2_fast4(yv, xv);
}

// A Sample as the kernel's vectors, read by field name. When the fields are adjacent floats in the
// order dt, gyr, acc, mag (as estimator.hpp declares them today) the three vectors are 16-byte loads
// at offsets taken from offsetof (the lane before acc and mag is then a neighbour's value, masked);
// any other layout takes the element-wise path, with the same values (core_math_test checks both).
// So the kernel (attitude_estimator.cpp) does not depend on Sample's field order: estimator.hpp may
// reorder or extend Sample freely.
struct SampleVectors {
  f4 dw;  // [dt, w] [s, rad/s]
  f4 f;   // [0, acc] [m/s^2]
  f4 m;   // [0, mag] [uT]
  f4 zero_if_finite;  // all lanes 0 when dt, gyr, acc and mag are finite, some NaN otherwise
};
inline constexpr bool kSampleFloatsAdjacent =
    offsetof(Sample, gyr_rads) == offsetof(Sample, dt_s) + sizeof(float) &&
    offsetof(Sample, acc_ms2) == offsetof(Sample, gyr_rads) + sizeof(Vec3f) &&
    offsetof(Sample, mag_uT) == offsetof(Sample, acc_ms2) + sizeof(Vec3f) && sizeof(Vec3f) == 3 * sizeof(float);
inline SampleVectors load_sample_by_element(const Sample& s) noexcept {
  const f4 dw{s.dt_s, s.gyr_rads[0], s.gyr_rads[1], s.gyr_rads[2]};
  const f4 f{0.0f, s.acc_ms2[0], s.acc_ms2[1], s.acc_ms2[2]};
  const f4 m{0.0f, s.mag_uT[0], s.mag_uT[1], s.mag_uT[2]};
  return {dw, f, m, (dw - dw) + (f - f) + (m - m)};
}
inline SampleVectors load_sample(const Sample& s) noexcept {
  if constexpr (kSampleFloatsAdjacent) {
    constexpr i4 kLanes123 = {0, -1, -1, -1};
    const unsigned char* raw = reinterpret_cast<const unsigned char*>(&s);
    const f4 acc = load4(raw + offsetof(Sample, acc_ms2) - sizeof(float));  // [gyr z, acc]
    const f4 mag = load4(raw + offsetof(Sample, mag_uT) - sizeof(float));   // [acc z, mag]
    const f4 dw = load4(raw + offsetof(Sample, dt_s));
    return {dw, from_bits(bits(acc) & kLanes123), from_bits(bits(mag) & kLanes123), (dw - dw) + (acc - acc) + (mag - mag)};
  } else {
    return load_sample_by_element(s);
  }
}

}  // namespace ahrs::core::v4
