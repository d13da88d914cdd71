// StartupGyroBias and its place in AttitudeEstimator::step: the mean gyro over the start-up rest is
// found and frozen, motion ends the window, a too short rest gives no bias, the estimator with the
// stage on drifts less than without it on a biased gyro, and window_s = 0 is the paper's filter.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/estimator_params.hpp"
#include "ahrs/core/gyro_bias.hpp"

namespace {

using namespace ahrs::core;

constexpr float kG = 9.81f;
const Vec3f kBias{0.004f, -0.002f, 0.003f};  // rad/s (0.23, -0.11, 0.17 deg/s)

struct Noise {
  std::mt19937 rng{7};
  std::normal_distribution<float> n{0.0f, 1.0f};
  Vec3f gyr_at_rest() { return {kBias[0] + 0.001f * n(rng), kBias[1] + 0.001f * n(rng), kBias[2] + 0.001f * n(rng)}; }
  Vec3f acc_level() { return {0.02f * n(rng), 0.02f * n(rng), kG + 0.02f * n(rng)}; }
};

GyroBiasParams window(float s) {
  GyroBiasParams p;
  p.window_s = s;
  return p;
}

TEST(StartupGyroBias, MeanOverTheRestIsFrozenAtTheEndOfTheWindow) {
  StartupGyroBias b(window(5.0f));
  Noise z;
  const float dt = 0.005f;  // 200 Hz
  int k = 0;
  for (; b.window_open(); ++k) {
    (void)b.update(z.gyr_at_rest(), z.acc_level(), dt);
    ASSERT_LT(k, 2000) << "the window never closed";
  }
  EXPECT_NEAR(static_cast<float>(k) * dt, 5.0f, 2 * dt);
  EXPECT_TRUE(b.applied());
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(b.bias()[i], kBias[i], 1e-4f) << "axis " << i;
  const Vec3f frozen = b.bias();
  // after the window: motion or not, the bias no longer changes
  const Vec3f& later = b.update({1.0f, 2.0f, 3.0f}, {0.0f, 0.0f, 20.0f}, dt);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(later[i], frozen[i]);
}

TEST(StartupGyroBias, RunningMeanIsAppliedOnlyAfterMinRest) {
  StartupGyroBias b(window(5.0f));
  Noise z;
  const float dt = 0.01f;
  for (int k = 0; k < 90; ++k) {  // 0.9 s < min_rest_s = 1 s
    const Vec3f& v = b.update(z.gyr_at_rest(), z.acc_level(), dt);
    EXPECT_EQ(v[0], 0.0f) << "sample " << k;
  }
  for (int k = 0; k < 20; ++k) (void)b.update(z.gyr_at_rest(), z.acc_level(), dt);
  EXPECT_TRUE(b.applied());
  EXPECT_TRUE(b.window_open());
  EXPECT_NEAR(b.bias()[2], kBias[2], 3e-4f);
}

TEST(StartupGyroBias, GyroMotionEndsTheWindowWithTheRestSoFar) {
  StartupGyroBias b(window(10.0f));
  Noise z;
  const float dt = 0.005f;
  for (int k = 0; k < 600; ++k) (void)b.update(z.gyr_at_rest(), z.acc_level(), dt);  // 3 s of rest
  ASSERT_TRUE(b.window_open());
  const Vec3f turning{kBias[0], kBias[1], kBias[2] + 0.2f};  // 11 deg/s about z
  (void)b.update(turning, z.acc_level(), dt);
  EXPECT_FALSE(b.window_open());
  EXPECT_NEAR(b.rest_s(), 3.0f, 2 * dt);
  EXPECT_NEAR(b.bias()[2], kBias[2], 2e-4f) << "the moving sample must not enter the mean";
}

TEST(StartupGyroBias, AccelerationEndsTheWindowToo) {
  StartupGyroBias b(window(10.0f));
  Noise z;
  for (int k = 0; k < 400; ++k) (void)b.update(z.gyr_at_rest(), z.acc_level(), 0.005f);
  (void)b.update(z.gyr_at_rest(), {0.0f, 3.0f, kG}, 0.005f);  // |acc| up by 0.44 m/s^2: still rest
  EXPECT_TRUE(b.window_open());
  (void)b.update(z.gyr_at_rest(), {0.0f, 4.0f, kG}, 0.005f);  // up by 0.78 m/s^2: a push
  EXPECT_FALSE(b.window_open());
}

TEST(StartupGyroBias, SwitchedOnWhileMovingGivesNoBias) {
  StartupGyroBias b(window(5.0f));
  Noise z;
  for (int k = 0; k < 100; ++k) (void)b.update(z.gyr_at_rest(), z.acc_level(), 0.005f);  // 0.5 s
  (void)b.update({0.5f, 0.0f, 0.0f}, z.acc_level(), 0.005f);
  EXPECT_FALSE(b.window_open());
  EXPECT_FALSE(b.applied());
  for (float x : b.bias()) EXPECT_EQ(x, 0.0f);
}

TEST(StartupGyroBias, WindowZeroIsOff) {
  StartupGyroBias b(window(0.0f));
  EXPECT_FALSE(b.window_open());
  const Vec3f& v = b.update({0.1f, 0.1f, 0.1f}, {0.0f, 0.0f, kG}, 0.01f);
  for (float x : v) EXPECT_EQ(x, 0.0f);
}

TEST(StartupGyroBias, ResetStartsAnewWindow) {
  StartupGyroBias b(window(1.0f));
  Noise z;
  for (int k = 0; k < 300; ++k) (void)b.update(z.gyr_at_rest(), z.acc_level(), 0.005f);
  ASSERT_FALSE(b.window_open());
  b.reset();
  EXPECT_TRUE(b.window_open());
  EXPECT_FALSE(b.applied());
  EXPECT_EQ(b.rest_s(), 0.0f);
}

// A level sensor at rest for 10 s, then 60 s at rest (so the truth stays identity): the heading
// drifts by the z bias times the time without the stage (bounded by the magnetometer update), and
// stays put with it.
float yaw_after(const EstimatorParams& p, Vec3f& bias_out) {
  AttitudeEstimator est(p);
  Noise z;
  Output o;
  for (int k = 0; k < 70 * 200; ++k) {
    Sample s;
    s.dt_s = 0.005f;
    s.gyr_rads = z.gyr_at_rest();
    s.acc_ms2 = z.acc_level();
    s.mag_uT = {0.0f, 20.0f, -40.0f};
    s.mag_fresh = k % 2 == 0;
    o = est.step(s);
  }
  bias_out = o.gyro_bias_rads;
  return o.euler_deg[2];
}

TEST(EstimatorWithGyroBias, RemovesTheDriftOfABiasedGyro) {
  EstimatorParams p;
  p.kind = EstimatorKind::Ekf;
  p.ekf.sigma_g_rads = 0.00125f;  // trust the gyro: the drift then shows
  p.ekf.kc = 1.2e-5f;
  p.ekf.kr_per_rad = 2.5e-4f;
  p.gyro_bias.window_s = 0.0f;  // off first (the shipped default is 5 s)
  Vec3f b_off{}, b_on{};
  const float yaw_off = yaw_after(p, b_off);
  p.gyro_bias = window(5.0f);
  const float yaw_on = yaw_after(p, b_on);
  for (float x : b_off) EXPECT_EQ(x, 0.0f);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(b_on[i], kBias[i], 1e-4f);
  // the TRIAD yaw of this field is 0 (sensor x east, horizontal field along +y = north)
  EXPECT_GT(std::fabs(yaw_off), 0.3f) << "the biased gyro should pull the heading off without the stage";
  EXPECT_LT(std::fabs(yaw_on), 0.5f * std::fabs(yaw_off));
}

TEST(EstimatorWithGyroBias, WhenOffTheOtherBiasFieldsDoNotMatter) {
  EstimatorParams a;
  a.gyro_bias.window_s = 0.0f;  // off (the shipped default is 5 s)
  EstimatorParams b = a;
  b.gyro_bias.rest_gyr_rads = 1.0f;  // other fields must not matter when off
  AttitudeEstimator ea(a), eb(b);
  Noise z;
  for (int k = 0; k < 2000; ++k) {
    Sample s;
    s.dt_s = 0.005f;
    s.gyr_rads = z.gyr_at_rest();
    s.acc_ms2 = z.acc_level();
    s.mag_uT = {0.0f, 20.0f, -40.0f};
    const Output oa = ea.step(s), ob = eb.step(s);
    for (int i = 0; i < 4; ++i) ASSERT_EQ(oa.q[i], ob.q[i]) << "step " << k;
  }
}

TEST(EstimatorWithGyroBias, ValidateRejectsBadWindows) {
  EstimatorParams p;
  p.gyro_bias.window_s = -1.0f;
  EXPECT_NE(validate_params(p).message().find("gyro_bias.window_s"), std::string_view::npos);
  p.gyro_bias.window_s = 5.0f;
  p.gyro_bias.rest_gyr_rads = 0.0f;
  EXPECT_NE(validate_params(p).message().find("gyro_bias.rest_gyr_rads"), std::string_view::npos);
}

}  // namespace
