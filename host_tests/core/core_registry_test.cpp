// The estimator registry (estimator_registry.hpp): names, AnyEstimator switching classes in place,
// the Estimator interface's bias contract for both estimators, and no heap in the robust step.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/estimator_params.hpp"
#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/robust_estimator.hpp"
#include "ahrs/core/synthetic.hpp"
#include "test_support.hpp"

using namespace ahrs::core;

TEST(EstimatorRegistry, NamesRoundTripAndUnknownNamesFail) {
  EXPECT_EQ(estimator_kind_names(), "ekf|ekf+comp|robust");
  for (const EstimatorEntry& e : estimators()) {
    EstimatorKind k{};
    ASSERT_TRUE(parse_estimator_kind(e.name, k)) << e.name;
    EXPECT_EQ(k, e.kind);
    EXPECT_EQ(to_string(k), e.name);
    EXPECT_LE(e.size, kEstimatorStorageBytes);
    EXPECT_FALSE(e.summary.empty());
  }
  EstimatorKind k = EstimatorKind::Ekf;
  EXPECT_FALSE(parse_estimator_kind("Robust", k));
  EXPECT_FALSE(parse_estimator_kind("", k));
  EXPECT_EQ(k, EstimatorKind::Ekf);
}

TEST(EstimatorRegistry, AnyEstimatorRunsTheSelectedClass) {
  EstimatorParams p;
  p.kind = EstimatorKind::Robust;
  AnyEstimator any(p);
  RobustEstimator direct(p);
  SyntheticImu a, b;
  for (int i = 0; i < 2000; ++i) {
    const Output x = any.step(a.next()), y = direct.step(b.next());
    ASSERT_EQ(x.q, y.q) << "step " << i;
    ASSERT_EQ(x.flags, y.flags) << "step " << i;
  }
  EXPECT_EQ(any.params().kind, EstimatorKind::Robust);
  // switched to the paper's EKF: the same as an AttitudeEstimator of those parameters
  p.kind = EstimatorKind::Ekf;
  any.configure(p);
  AttitudeEstimator ekf(p);
  SyntheticImu c, d;
  for (int i = 0; i < 2000; ++i) ASSERT_EQ(any.step(c.next()).q, ekf.step(d.next()).q) << "step " << i;
  EXPECT_EQ(any.params().kind, EstimatorKind::Ekf);
}

// reinitialise() restarts the attitude but keeps the gyro bias, for both estimators; reset() clears it.
TEST(EstimatorRegistry, ReinitialiseKeepsTheGyroBiasResetClearsIt) {
  for (EstimatorKind kind : {EstimatorKind::Ekf, EstimatorKind::Robust}) {
    EstimatorParams p;
    p.kind = kind;
    p.gyro_bias.window_s = 5.0f;  // the EKF's start-up stage
    AnyEstimator est(p);
    Sample s;
    s.dt_s = 0.005f;
    s.gyr_rads = {0.004f, -0.003f, 0.002f};
    s.acc_ms2 = {0.0f, 0.0f, 9.81f};
    s.mag_uT = {0.0f, 20.0f, -40.0f};
    for (int i = 0; i < 2000; ++i) (void)est.step(s);  // 10 s at rest
    const Vec3f b = est.gyro_bias();
    for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(b[i], s.gyr_rads[i], 2e-4f) << to_string(kind) << " axis " << i;
    est.reinitialise();
    const Vec3f b2 = est.gyro_bias();
    for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(b2[i], b[i]) << to_string(kind) << " axis " << i;
    const Output o = est.step(s);
    for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(o.gyro_bias_rads[i], b[i]) << to_string(kind);
    est.reset();
    const Vec3f b3 = est.gyro_bias();
    for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(b3[i], 0.0f) << to_string(kind);
    est.seed_gyro_bias({0.01f, 0.0f, -0.01f});
    EXPECT_EQ(est.step(s).gyro_bias_rads[0], 0.01f) << to_string(kind);
  }
}

TEST(RobustEstimator, NoHeapAllocationOver100000StepsWithEveryPath) {
  EstimatorParams p;
  p.kind = EstimatorKind::Robust;
  RobustEstimator est(p);
  SyntheticImu imu;
  Sample buf[400];
  for (Sample& s : buf) s = imu.next();
  const ahrs::test::HeapGuard guard;
  float sink = 0;
  std::uint32_t seen = 0;
  for (int i = 0; i < 100000; ++i) {
    Sample s = buf[i % 400];
    if (i % 1000 == 7) s.acc_ms2[0] = std::numeric_limits<float>::quiet_NaN();
    if (i % 1000 == 9) s.mag_fresh = false;
    if (i % 1000 == 11) s.dt_s = 1.0f;  // a gap
    if (i % 20000 > 15000) s.mag_uT[0] += 40.0f;  // a magnet on the board: gating, offset tracking
    if (i == 50000) est.reinitialise();
    const Output o = est.step(s);
    seen |= o.flags;
    sink += o.euler_deg[2] + o.q[0];
  }
  EXPECT_EQ(guard.allocations(), 0u);
  EXPECT_TRUE(std::isfinite(sink));
  EXPECT_NE(seen & kFlagMagDisturbed, 0u) << "the disturbed path ran";
  EXPECT_NE(seen & kFlagAccRejected, 0u);
  EXPECT_NE(seen & kFlagDtClamped, 0u);
}

TEST(RobustEstimator, ValidateNamesTheField) {
  EstimatorParams p;
  p.kind = EstimatorKind::Robust;
  EXPECT_TRUE(validate_params(p).empty());
  p.robust.mag_norm_th = 1.5f;
  EXPECT_NE(validate_params(p).message().find("robust.mag_norm_th"), std::string_view::npos);
  p = EstimatorParams{};
  p.robust.tau_acc_s = std::numeric_limits<float>::infinity();
  EXPECT_NE(validate_params(p).message().find("robust.tau_acc_s"), std::string_view::npos);
  p = EstimatorParams{};
  p.robust.bias_seed_rads = {0.1f, 0.0f, 0.0f};  // beyond bias_limit_rads
  EXPECT_NE(validate_params(p).message().find("robust.bias_seed_rads"), std::string_view::npos);
}

// Finite but absurd samples (issue 11's 1e20 rad/s gyro row) are rejected like non-finite ones:
// flagged, the rate held, and no NaN ever leaves the estimator.
TEST(RobustEstimator, AbsurdSamplesAreRejectedAndNeverMakeANaN) {
  EstimatorParams p;
  p.kind = EstimatorKind::Robust;
  RobustEstimator est(p), clean(p);
  SyntheticImu a, b;
  std::uint32_t flags_at_bad = 0;
  double max_diff = 0.0;
  for (int i = 0; i < 8000; ++i) {
    Sample s = a.next();
    const Sample c = b.next();
    if (i == 3000) s.gyr_rads = {1e20f, -1e30f, 3e38f};
    if (i == 3100) s.acc_ms2 = {1e30f, 0.0f, 0.0f};
    if (i == 3200) s.mag_uT = {1e25f, 0.0f, 0.0f};
    const Output o = est.step(s), r = clean.step(c);
    for (float x : o.q) ASSERT_TRUE(std::isfinite(x)) << "step " << i;
    for (float x : o.euler_deg) ASSERT_TRUE(std::isfinite(x)) << "step " << i;
    if (i == 3000) flags_at_bad |= o.flags & kFlagGyroInvalid;
    if (i == 3100) flags_at_bad |= o.flags & kFlagAccRejected;
    if (i == 3200) flags_at_bad |= o.flags & kFlagMagRejected;
    EXPECT_EQ(o.flags & kFlagStateReset, 0u) << "step " << i;
    if (i > 3000) {
      const double d = std::fabs(static_cast<double>(o.q[0] * r.q[0] + o.q[1] * r.q[1] + o.q[2] * r.q[2] + o.q[3] * r.q[3]));
      max_diff = std::max(max_diff, 2.0 * std::acos(std::min(1.0, d)) * 57.29577951308232);
    }
  }
  EXPECT_EQ(flags_at_bad, kFlagGyroInvalid | kFlagAccRejected | kFlagMagRejected);
  EXPECT_EQ(est.state_resets(), 0u);
  EXPECT_LT(max_diff, 1.0) << "one held gyro sample and two rejected ones barely change the attitude";
  // A limit below the data: everything is rejected, flagged, still no NaN.
  p.robust.gyr_max_rads = 1e-3f;
  RobustEstimator tight(p);
  SyntheticImu c;
  for (int i = 0; i < 500; ++i) {
    const Output o = tight.step(c.next());
    for (float x : o.q) ASSERT_TRUE(std::isfinite(x));
    if (i > 0) {
      EXPECT_NE(o.flags & kFlagGyroInvalid, 0u);
    }
  }
}
