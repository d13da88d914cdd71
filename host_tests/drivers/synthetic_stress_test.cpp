// SyntheticMotion's stress cases (gyro bias step, magnet on the board, external field, sustained
// linear acceleration) against the same run without them: with the same seed the noise is the
// same, so each difference must be exactly the stressor (in the right frame, in the right window),
// and the truth orientation must not change. With the stressors switched off (zero amplitude, or
// an empty window) the output is bit-for-bit the plain run's.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "ahrs/drivers/synthetic_motion.hpp"

namespace {

using ahrs::drivers::SyntheticMotion;
using ahrs::drivers::SyntheticMotionParams;
using ahrs::drivers::TruthSample;
using ahrs::hal::Status;

constexpr double kPi = 3.14159265358979323846;

std::vector<TruthSample> all(const SyntheticMotionParams& p) {
  SyntheticMotion s(p);
  std::vector<TruthSample> v;
  TruthSample t;
  while (s.next(t) == Status::Ok) v.push_back(t);
  return v;
}

SyntheticMotionParams base() {
  SyntheticMotionParams p;
  p.rate_hz = 100.0;
  p.duration_s = 20.0;
  p.seed = 11;
  return p;
}

// v_sensor = R(q)^T v_enu for q = sensor -> ENU (w first), in double.
std::array<double, 3> to_sensor(const std::array<float, 4>& qf, const std::array<double, 3>& v) {
  const double w = static_cast<double>(qf[0]), x = static_cast<double>(qf[1]), y = static_cast<double>(qf[2]),
               z = static_cast<double>(qf[3]);
  const double r[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
                          {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
                          {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
  std::array<double, 3> o{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) o[static_cast<std::size_t>(i)] += r[j][i] * v[static_cast<std::size_t>(j)];
  return o;
}

void expect_identical(const std::vector<TruthSample>& a, const std::vector<TruthSample>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t k = 0; k < a.size(); ++k) {
    ASSERT_EQ(a[k].t_ns, b[k].t_ns);
    for (std::size_t i = 0; i < 3; ++i) {
      ASSERT_EQ(a[k].gyr_rads[i], b[k].gyr_rads[i]) << k;
      ASSERT_EQ(a[k].acc_ms2[i], b[k].acc_ms2[i]) << k;
      ASSERT_EQ(a[k].mag_uT[i], b[k].mag_uT[i]) << k;
    }
    for (std::size_t i = 0; i < 4; ++i) ASSERT_EQ(a[k].ref_q[i], b[k].ref_q[i]) << k;
    ASSERT_EQ(a[k].moving, b[k].moving) << k;
  }
}

TEST(SyntheticStress, SwitchedOffStressorsLeaveTheOutputUnchanged) {
  const auto plain = all(base());
  SyntheticMotionParams p = base();
  p.bias_step_at_s = 5.0;  // times without amplitudes
  p.magnet_on_s = 2.0;
  p.magnet_off_s = 8.0;
  p.ext_field_on_s = 2.0;
  p.ext_field_off_s = 8.0;
  p.lin_acc_on_s = 2.0;
  p.lin_acc_off_s = 8.0;
  expect_identical(plain, all(p));
  SyntheticMotionParams q = base();  // amplitudes with empty windows
  q.magnet_offset_uT = {10.0, 0.0, 0.0};
  q.ext_field_uT = {10.0, 0.0, 0.0};
  q.lin_acc_ms2 = 2.0;
  q.bias_step_rads = {0.01, 0.0, 0.0};
  q.bias_step_at_s = 100.0;
  expect_identical(plain, all(q));
}

TEST(SyntheticStress, EachStressorIsExactlyItsTruth) {
  const SyntheticMotionParams b = base();
  const auto plain = all(b);
  SyntheticMotionParams p = b;
  p.bias_step_at_s = 5.0;
  p.bias_step_rads = {0.01, -0.02, 0.005};
  p.magnet_offset_uT = {25.0, -20.0, 30.0};
  p.magnet_on_s = 6.0;
  p.magnet_off_s = 9.0;
  p.ext_field_uT = {15.0, 5.0, -10.0};
  p.ext_field_on_s = 12.0;
  p.ext_field_off_s = 14.0;
  p.lin_acc_ms2 = 3.0;
  p.lin_acc_on_s = 10.0;
  p.lin_acc_off_s = 18.0;
  SyntheticMotion src(p);
  const auto s = all(p);
  ASSERT_EQ(s.size(), plain.size());

  constexpr double kTolG = 1e-6, kTolA = 2e-5, kTolM = 2e-5;  // float rounding of the outputs
  double max_lin = 0.0;
  for (std::size_t k = 0; k < s.size(); ++k) {
    const double t = static_cast<double>(s[k].t_ns) * 1e-9;
    for (std::size_t i = 0; i < 4; ++i) ASSERT_EQ(s[k].ref_q[i], plain[k].ref_q[i]) << "truth changed at " << t;
    // gyro: + the step from 5 s on
    for (std::size_t i = 0; i < 3; ++i) {
      const double want = t >= 5.0 ? p.bias_step_rads[i] : 0.0;
      ASSERT_NEAR(static_cast<double>(s[k].gyr_rads[i] - plain[k].gyr_rads[i]), want, kTolG) << t;
    }
    // magnetometer: + the sensor-frame offset in [6, 9), + R^T ext in [12, 14)
    std::array<double, 3> dm{};
    if (t >= 6.0 && t < 9.0) dm = p.magnet_offset_uT;
    if (t >= 12.0 && t < 14.0) dm = to_sensor(s[k].ref_q, p.ext_field_uT);
    EXPECT_EQ(src.magnet_on_at(t), t >= 6.0 && t < 9.0);
    EXPECT_EQ(src.ext_field_on_at(t), t >= 12.0 && t < 14.0);
    for (std::size_t i = 0; i < 3; ++i)
      ASSERT_NEAR(static_cast<double>(s[k].mag_uT[i] - plain[k].mag_uT[i]), dm[i], kTolM) << t;
    // accelerometer: + R^T a_lin, a_lin horizontal, |a_lin| = amplitude between the ramps
    const std::array<double, 3> al = src.lin_acc_enu_at(t);
    EXPECT_EQ(al[2], 0.0);
    const double n = std::hypot(al[0], al[1]);
    EXPECT_LE(n, 1.5 * p.lin_acc_ms2);
    if (t >= 10.0 + p.lin_acc_ramp_s && t < 18.0 - p.lin_acc_ramp_s) {
      EXPECT_NEAR(n, p.lin_acc_ms2, 1e-9) << t;
    }
    if (t < 10.0 || t >= 18.0) {
      EXPECT_EQ(n, 0.0) << t;
    }
    max_lin = std::max(max_lin, n);
    const std::array<double, 3> da = to_sensor(s[k].ref_q, al);
    for (std::size_t i = 0; i < 3; ++i)
      ASSERT_NEAR(static_cast<double>(s[k].acc_ms2[i] - plain[k].acc_ms2[i]), da[i], kTolA) << t;
    EXPECT_EQ(s[k].moving, plain[k].moving);  // moving anyway here
  }
  EXPECT_GE(max_lin, 3.0 - 1e-9);
  const auto bias = src.gyro_bias_rads_at(6.0);
  for (std::size_t i = 0; i < 3; ++i)
    EXPECT_NEAR(bias[i], static_cast<double>(p.gyro_bias_dps[i]) * kPi / 180.0 + p.bias_step_rads[i], 1e-15);
}

TEST(SyntheticStress, LinearAccelerationTurnsAndItsVelocityStaysBounded) {
  SyntheticMotionParams p = base();
  p.moving = false;  // flat, translated only: the stressor is all there is
  p.noise = false;
  p.duration_s = 40.0;
  p.lin_acc_ms2 = 4.0;
  p.lin_acc_freq_hz = 0.5;
  p.lin_acc_on_s = 5.0;
  p.lin_acc_off_s = 35.0;
  SyntheticMotion src(p);
  const auto s = all(p);
  // flat: the specific force is a_lin + g up, in the sensor axes directly; moving while translated
  std::array<double, 2> v{}, vmax{};
  for (const TruthSample& x : s) {
    const double t = static_cast<double>(x.t_ns) * 1e-9;
    const auto al = src.lin_acc_enu_at(t);
    EXPECT_NEAR(static_cast<double>(x.acc_ms2[0]), al[0], 1e-5);
    EXPECT_NEAR(static_cast<double>(x.acc_ms2[1]), al[1], 1e-5);
    EXPECT_NEAR(static_cast<double>(x.acc_ms2[2]), 9.80665, 1e-5);
    EXPECT_EQ(x.moving, t >= 5.0 && t < 35.0) << t;
    for (std::size_t i = 0; i < 2; ++i) {
      v[i] += al[i] / p.rate_hz;
      vmax[i] = std::max(vmax[i], std::fabs(v[i]));
    }
  }
  // circular motion of radius A / om^2 = 0.41 m at speed A / om = 1.27 m/s, from rest back to rest
  const double speed = p.lin_acc_ms2 / (2 * kPi * p.lin_acc_freq_hz);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_LT(vmax[i], 1.1 * speed) << i;
    EXPECT_GT(vmax[i], 0.9 * speed) << i;
    EXPECT_LT(std::fabs(v[i]), 0.01 * speed) << "velocity left after the motion, axis " << i;
  }
}

}  // namespace

namespace {

// Roll, pitch (ZYX) of a sensor -> ENU quaternion, degrees.
std::array<double, 2> roll_pitch_deg(const std::array<float, 4>& q) {
  const std::array<double, 3> up = to_sensor(q, {0.0, 0.0, 1.0});
  return {std::atan2(up[1], up[2]) * 180.0 / kPi, -std::asin(std::clamp(up[0], -1.0, 1.0)) * 180.0 / kPi};
}

TEST(SyntheticModes, PosesHoldEachFaceUpAtRestThenTurn) {
  for (const int n : {6, 12}) {
    SyntheticMotionParams p = base();
    p.poses = n;
    p.noise = false;
    p.duration_s = 6.0 * n;
    const std::vector<TruthSample> v = all(p);
    std::vector<std::array<double, 3>> held;  // the up axis in the sensor frame at the end of each hold
    for (std::size_t k = 1; k < v.size(); ++k)
      if (!v[k].moving && v[k - 1].moving == false && (k + 1 == v.size() || v[k + 1].moving)) {
        held.push_back(to_sensor(v[k].ref_q, {0.0, 0.0, 1.0}));
        // at rest the accelerometer reads g along that axis, the gyro only its bias
        for (std::size_t i = 0; i < 3; ++i) {
          EXPECT_NEAR(static_cast<double>(v[k].acc_ms2[i]), 9.80665 * held.back()[i], 2e-3) << n << " " << k;
          EXPECT_NEAR(static_cast<double>(v[k].gyr_rads[i]), static_cast<double>(p.gyro_bias_dps[i]) * kPi / 180.0,
                      1e-6);
        }
      }
    ASSERT_EQ(held.size(), static_cast<std::size_t>(n)) << n;
    // every face up once: each axis +1 and -1 among the first six; all poses at least 40 deg apart
    const std::array<std::array<double, 3>, 6> faces{{{0, 0, 1}, {1, 0, 0}, {0, 0, -1}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}}};
    for (std::size_t k = 0; k < 6; ++k)
      for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(held[k][i], faces[k][i], 2e-3) << n << " pose " << k;
    for (std::size_t a = 0; a < held.size(); ++a)
      for (std::size_t b = a + 1; b < held.size(); ++b) {
        const double c = held[a][0] * held[b][0] + held[a][1] * held[b][1] + held[a][2] * held[b][2];
        EXPECT_LT(c, std::cos(40.0 * kPi / 180.0)) << n << ": poses " << a << " and " << b;
      }
  }
}

TEST(SyntheticModes, BoatHeelsWithinItsLimitAndTurns) {
  SyntheticMotionParams p = base();
  p.boat = true;
  p.noise = false;
  p.duration_s = 120.0;
  const std::vector<TruthSample> v = all(p);
  double max_roll = 0.0, max_pitch = 0.0;
  for (const TruthSample& t : v) {
    const std::array<double, 2> rp = roll_pitch_deg(t.ref_q);
    max_roll = std::max(max_roll, std::fabs(rp[0]));
    max_pitch = std::max(max_pitch, std::fabs(rp[1]));
    EXPECT_TRUE(t.moving);
  }
  EXPECT_NEAR(max_roll, 15.0, 0.3);
  EXPECT_NEAR(max_pitch, 5.0, 0.3);
  // three 90 degree turns in 120 s: the sensor's x axis ends pointing the other way (180 + 90)
  const auto& q = v.back().ref_q;
  const double w = static_cast<double>(q[0]), z = static_cast<double>(q[3]);
  const double yaw = 2.0 * std::atan2(z, w) * 180.0 / kPi;  // about the vertical, tilt aside
  EXPECT_NEAR(std::remainder(yaw - 270.0, 360.0), 0.0, 8.0) << yaw;
}

}  // namespace
