// 4-float vectors for the estimator's hot path (GCC/Clang vector extension: SSE on x86-64, NEON
// on aarch64, scalar code where the target has no vector unit), and atan2 on four lanes at once.
//
// Internal to core/ (attitude_estimator.cpp and its tests). Header-only, no OS, no heap.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstring>

#include "ahrs/core/estimator.hpp"  // Sample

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
// (quaternion.hpp), branch-free: octant reduction by min/max, tan(pi/8) reduction, odd degree-9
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
// from frames.hpp's euler_zyx_rad (std::atan2 / std::asin) by <= 3e-7 rad (atan2_fast), and its yaw
// may be -pi where frames.hpp returns +pi.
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
