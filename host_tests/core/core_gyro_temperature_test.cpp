// Gyro bias over die temperature (core/gyro_temperature.hpp): the fit on synthetic rest points
// (linear and cubic truths, the order rule, the refusals), the model's evaluation and clamping,
// the rest-window collector, and the sample conditioner applying bias(T) on every sample.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "ahrs/core/estimator_params.hpp"
#include "ahrs/core/gyro_temperature.hpp"
#include "ahrs/core/robust_estimator.hpp"
#include "ahrs/core/sample_conditioner.hpp"

using namespace ahrs::core;

namespace {

constexpr double kDeg = 0.017453292519943295;

// Points every 0.25 deg C over [lo, hi] with bias = f(T) per axis plus Gaussian noise of `sigma`.
template <class F>
std::vector<GyroTempPoint> points(double lo, double hi, F f, double sigma, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<GyroTempPoint> p;
  for (double t = lo; t <= hi + 1e-9; t += 0.25) {
    GyroTempPoint q;
    q.temp_degC = t;
    q.bias_rads = f(t);
    for (double& b : q.bias_rads) b += sigma * n(rng);
    p.push_back(q);
  }
  return p;
}

Vec3d linear_truth(double t) {
  return {(0.1 + 0.02 * (t - 25.0)) * kDeg, (-0.15 - 0.03 * (t - 25.0)) * kDeg,
          (0.2 + 0.01 * (t - 25.0)) * kDeg};
}

Vec3d cubic_truth(double t) {
  const double x = t - 35.0;
  return {(0.3 + 0.01 * x - 0.002 * x * x + 0.0002 * x * x * x) * kDeg, (-0.4 + 0.0003 * x * x * x) * kDeg,
          (0.1 - 0.02 * x + 0.001 * x * x) * kDeg};
}

float eval(const GyroTempModel& m, double t, std::size_t axis) {
  int side = 0;
  return gyro_temp_bias(m, static_cast<float>(t), side)[axis];
}

}  // namespace

TEST(GyroTempFit, LinearTruthGivesTheLinearModel) {
  const auto p = points(20.0, 50.0, linear_truth, 0.007 * kDeg);  // the noise of a 1 s window at 200 Hz
  const GyroTempFit f = fit_gyro_temperature(p);
  ASSERT_TRUE(f.ok) << f.reason;
  EXPECT_EQ(f.model.order, 1);
  EXPECT_NEAR(f.lo_degC, 20.0, 1e-9);
  EXPECT_NEAR(f.hi_degC, 50.0, 1e-9);
  for (double t : {20.0, 27.5, 35.0, 45.0, 50.0})
    for (std::size_t a = 0; a < 3; ++a)
      EXPECT_NEAR(eval(f.model, t, a), linear_truth(t)[a], 0.003 * kDeg) << t;
  for (std::size_t a = 0; a < 3; ++a) EXPECT_LT(f.residual_rads[a], 0.01 * kDeg);
  EXPECT_STREQ(validate_gyro_temp(f.model), "");
}

TEST(GyroTempFit, CubicTruthGivesTheCubicModel) {
  const auto p = points(15.0, 55.0, cubic_truth, 0.007 * kDeg);
  const GyroTempFit f = fit_gyro_temperature(p);
  ASSERT_TRUE(f.ok) << f.reason;
  EXPECT_EQ(f.model.order, 3);
  EXPECT_LT(f.cubic_residual_rads, 0.8 * f.linear_residual_rads);
  for (double t : {15.0, 25.0, 35.0, 47.0, 55.0})
    for (std::size_t a = 0; a < 3; ++a)
      EXPECT_NEAR(eval(f.model, t, a), cubic_truth(t)[a], 0.005 * kDeg) << t;
}

TEST(GyroTempFit, NoiseAloneDoesNotBuyTheCubicTerms) {
  // The same linear truth, 10x the noise: the cubic fit lowers the residual a little by fitting
  // noise, not by 20 %: linear.
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const GyroTempFit f = fit_gyro_temperature(points(20.0, 50.0, linear_truth, 0.07 * kDeg, seed));
    ASSERT_TRUE(f.ok) << f.reason;
    EXPECT_EQ(f.model.order, 1) << "seed " << seed;
  }
}

TEST(GyroTempFit, TooNarrowARangeIsRefusedWithTheReason) {
  const GyroTempFit f = fit_gyro_temperature(points(30.0, 39.5, linear_truth, 0.0));
  EXPECT_FALSE(f.ok);
  EXPECT_NE(f.reason.find("spans 9.5 deg C (at least 10.0 needed)"), std::string::npos) << f.reason;
  GyroTempFitOptions o;
  o.min_range_degC = 5.0;
  EXPECT_TRUE(fit_gyro_temperature(points(30.0, 39.5, linear_truth, 0.0), o).ok);
}

TEST(GyroTempFit, DegenerateDataIsRefusedNeverNonFinite) {
  EXPECT_FALSE(fit_gyro_temperature({}).ok);
  // too few points
  auto few = points(20.0, 50.0, linear_truth, 0.0);
  few.resize(5);
  EXPECT_FALSE(fit_gyro_temperature(few).ok);
  // every point at one temperature: no range
  std::vector<GyroTempPoint> same(50);
  for (auto& q : same) q.temp_degC = 30.0, q.bias_rads = linear_truth(30.0);
  GyroTempFit f = fit_gyro_temperature(same);
  EXPECT_FALSE(f.ok);
  EXPECT_NE(f.reason.find("spans 0.0 deg C"), std::string::npos) << f.reason;
  // two clusters only (20 and 40 deg C): linear is determined, the cubic terms are not (singular):
  // the linear model, finite
  std::vector<GyroTempPoint> two;
  for (int i = 0; i < 20; ++i) {
    GyroTempPoint q;
    q.temp_degC = i % 2 ? 40.0 : 20.0;
    q.bias_rads = linear_truth(q.temp_degC);
    two.push_back(q);
  }
  f = fit_gyro_temperature(two);
  ASSERT_TRUE(f.ok) << f.reason;
  EXPECT_EQ(f.model.order, 1);
  EXPECT_STREQ(validate_gyro_temp(f.model), "");
  // a non-finite point
  auto bad = points(20.0, 50.0, linear_truth, 0.0);
  bad[3].bias_rads[1] = std::nan("");
  f = fit_gyro_temperature(bad);
  EXPECT_FALSE(f.ok);
  EXPECT_EQ(f.reason, "a rest point is not finite");
  bad[3].bias_rads[1] = 0.0;
  bad[4].temp_degC = INFINITY;
  EXPECT_FALSE(fit_gyro_temperature(bad).ok);
  // an absurd bias (10 rad/s): the model would exceed the limit: refused, not clipped
  auto huge = points(
      20.0, 50.0,
      [](double t) {
        return Vec3d{10.0 + 0.0 * t, 0.0, 0.0};
      },
      0.0);
  f = fit_gyro_temperature(huge);
  EXPECT_FALSE(f.ok);
  EXPECT_NE(f.reason.find("not usable"), std::string::npos) << f.reason;
  EXPECT_FALSE(f.model.enabled);
}

TEST(GyroTempModel, ClampsToTheRangeEdgeAndSaysWhichSide) {
  GyroTempModel m;
  m.enabled = true;
  m.order = 1;
  m.ref_degC = 30.0f;
  m.lo_degC = 20.0f;
  m.hi_degC = 40.0f;
  m.coeff[0] = {0.01f, 0.0f, -0.01f};
  m.coeff[1] = {0.001f, -0.002f, 0.0f};
  ASSERT_STREQ(validate_gyro_temp(m), "");
  int side = 9;
  Vec3f b = gyro_temp_bias(m, 35.0f, side);
  EXPECT_EQ(side, 0);
  EXPECT_FLOAT_EQ(b[0], 0.015f);
  EXPECT_FLOAT_EQ(b[1], -0.01f);
  b = gyro_temp_bias(m, 55.0f, side);
  EXPECT_EQ(side, 1);
  EXPECT_FLOAT_EQ(b[0], 0.02f);  // the value at 40
  b = gyro_temp_bias(m, -5.0f, side);
  EXPECT_EQ(side, -1);
  EXPECT_NEAR(b[0], 0.0f, 1e-8f);  // the value at 20
  // what validate refuses
  GyroTempModel w = m;
  w.order = 2;
  EXPECT_STRNE(validate_gyro_temp(w), "");
  w = m;
  w.lo_degC = 41.0f;
  EXPECT_STRNE(validate_gyro_temp(w), "");
  w = m;
  w.ref_degC = 45.0f;
  EXPECT_STRNE(validate_gyro_temp(w), "");
  w = m;
  w.coeff[3][1] = 1e-6f;  // above the order
  EXPECT_STRNE(validate_gyro_temp(w), "");
  w = m;
  w.coeff[1][0] = NAN;
  EXPECT_STRNE(validate_gyro_temp(w), "");
  w = m;
  w.coeff[1][0] = 0.2f;  // 2 rad/s at the edge
  EXPECT_STRNE(validate_gyro_temp(w), "");
}

TEST(GyroTempCollector, StillWindowsBecomePointsMovingOnesAreSkipped) {
  GyroTempCollector c(100);
  std::mt19937 rng(3);
  std::normal_distribution<float> n(0.0f, 0.001f);
  for (int w = 0; w < 10; ++w)
    for (int i = 0; i < 100; ++i) {
      const float t = 20.0f + static_cast<float>(w);
      const bool moving = w == 4;
      const Vec3f g{0.01f + n(rng) + (moving ? 0.5f * std::sin(0.3f * static_cast<float>(i)) : 0.0f),
                    -0.02f + n(rng), n(rng)};
      c.add(g, {0.0f, 0.0f, 9.81f}, w == 7 ? NAN : t);
    }
  EXPECT_EQ(c.points().size(), 8u);
  EXPECT_EQ(c.moving_windows(), 1u);
  EXPECT_EQ(c.no_temperature_windows(), 1u);
  EXPECT_NEAR(c.points()[0].temp_degC, 20.0, 1e-6);
  EXPECT_NEAR(c.points()[0].bias_rads[0], 0.01, 0.001);
  EXPECT_NEAR(c.points()[0].bias_rads[1], -0.02, 0.001);
}

TEST(Conditioner, AppliesTheTemperatureModelOnEverySampleAndCountsTheEdges) {
  ConditionerConfig cfg;
  GyroTempModel& m = cfg.calibration.gyro_temp;
  m.enabled = true;
  m.order = 3;
  m.ref_degC = 30.0f;
  m.lo_degC = 20.0f;
  m.hi_degC = 40.0f;
  m.coeff[0] = {0.01f, -0.02f, 0.005f};
  m.coeff[1] = {0.001f, 0.0005f, 0.0f};
  m.coeff[3] = {1e-6f, 0.0f, 0.0f};
  cfg.calibration.gyro_bias_rads = {0.5f, 0.5f, 0.5f};  // [gyro]: used only without a temperature
  SampleConditioner c;
  ASSERT_STREQ(c.configure(cfg), "");
  ConditionedSample o;
  SensorSample s;
  s.gyr_rads = {0.1f, 0.2f, 0.3f};
  const float temps[] = {25.0f, 30.0f, 38.0f, 45.0f, 10.0f};
  for (std::size_t i = 0; i < 5; ++i) {
    s.t_ns = static_cast<std::int64_t>(i + 1) * 5'000'000;
    s.temp_degC = temps[i];
    ASSERT_EQ(c.condition(s, o), Conditioned::Step);
    int side = 0;
    const Vec3f b = gyro_temp_bias(m, temps[i], side);
    for (std::size_t a = 0; a < 3; ++a) {
      EXPECT_FLOAT_EQ(o.in.gyr_rads[a], s.gyr_rads[a] - b[a]) << temps[i];
      EXPECT_FLOAT_EQ(o.gyro_cal_bias_rads[a], b[a]);
    }
  }
  // 45 is clamped to 40's value, 10 to 20's
  int side = 0;
  EXPECT_FLOAT_EQ(o.in.gyr_rads[0], 0.1f - gyro_temp_bias(m, 20.0f, side)[0]);
  const GyroTempStats& st = c.gyro_temp_stats();
  EXPECT_EQ(st.applied, 5u);
  EXPECT_EQ(st.above, 1u);
  EXPECT_EQ(st.below, 1u);
  EXPECT_EQ(st.no_temperature, 0u);
  EXPECT_FLOAT_EQ(st.min_seen_degC, 10.0f);
  EXPECT_FLOAT_EQ(st.max_seen_degC, 45.0f);
  // no die temperature (a replay): the [gyro] bias, counted
  s.t_ns += 5'000'000;
  s.temp_valid = false;
  ASSERT_EQ(c.condition(s, o), Conditioned::Step);
  EXPECT_FLOAT_EQ(o.in.gyr_rads[0], 0.1f - 0.5f);
  EXPECT_EQ(c.gyro_temp_stats().no_temperature, 1u);
  // an unusable model is refused by configure
  m.lo_degC = 50.0f;
  EXPECT_STRNE(c.configure(cfg), "");
}

TEST(RobustEstimator, TheInitialBiasSigmaFollowsTheStartParameter) {
  EstimatorParams p;
  p.kind = EstimatorKind::Robust;
  RobustEstimator e(p);
  EXPECT_FLOAT_EQ(e.bias_sigma_rads(), p.robust.bias_sigma0_rads);
  p.robust.bias_sigma_start_rads = 0.0017f;
  ASSERT_EQ(validate_params(p).message(), "");
  RobustEstimator f(p);
  EXPECT_FLOAT_EQ(f.bias_sigma_rads(), 0.0017f);
  p.robust.bias_sigma_start_rads = 2.0f * p.robust.bias_sigma0_rads;
  EXPECT_NE(validate_params(p).message(), "");
}
