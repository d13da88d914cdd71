// SampleConditioner and make_attitude_report: what turns a sensor sample into an estimator input,
// and an estimator output into what every encoder reads.
#include <gtest/gtest.h>

#include <cmath>

#include "ahrs/core/attitude_report.hpp"
#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/frozen_sensor.hpp"
#include "ahrs/core/robust_estimator.hpp"
#include "ahrs/core/rotation.hpp"
#include "ahrs/core/sample_conditioner.hpp"

#include <algorithm>
#include <cstdint>
#include <random>
#include <vector>

using namespace ahrs::core;

namespace {

SensorSample sample_at(std::int64_t t_ns, MagState mag = MagState::Fresh) {
  SensorSample s;
  s.t_ns = t_ns;
  s.gyr_rads = {0.1f, 0.2f, 0.3f};
  s.acc_ms2 = {1.0f, 2.0f, 9.0f};
  s.mag_uT = {20.0f, -5.0f, -40.0f};
  s.mag = mag;
  return s;
}

constexpr Mat3f kFrd{{{1, 0, 0}, {0, -1, 0}, {0, 0, -1}}};

}  // namespace

TEST(Conditioner, DtFromTimestampsDuplicatesAndBackwardsAreNotStepped) {
  SampleConditioner c;
  ASSERT_STREQ(c.configure({}), "");
  ConditionedSample o;
  ASSERT_EQ(c.condition(sample_at(1'000'000'000), o), Conditioned::Step);
  EXPECT_TRUE(o.first);
  EXPECT_EQ(o.in.dt_s, 0.0f);
  EXPECT_EQ(c.condition(sample_at(1'000'000'000), o), Conditioned::Duplicate);
  EXPECT_EQ(c.condition(sample_at(999'000'000), o), Conditioned::Backwards);
  ASSERT_EQ(c.condition(sample_at(1'005'000'000), o), Conditioned::Step);
  EXPECT_FALSE(o.first);
  EXPECT_EQ(o.dt_ns, 5'000'000) << "from the last stepped sample, not the refused ones";
  EXPECT_FLOAT_EQ(o.in.dt_s, 0.005f);
}

TEST(Conditioner, MagnetometerHoldFeedsHeldValuesOnlyWhenAsked) {
  for (const bool hold : {true, false}) {
    SampleConditioner c;
    ConditionerConfig cc;
    cc.mag_hold = hold;
    ASSERT_STREQ(c.configure(cc), "");
    ConditionedSample o;
    (void)c.condition(sample_at(1, MagState::Fresh), o);
    EXPECT_TRUE(o.in.mag_fresh);
    (void)c.condition(sample_at(2, MagState::Held), o);
    EXPECT_EQ(o.in.mag_fresh, hold);
    (void)c.condition(sample_at(3, MagState::Invalid), o);
    EXPECT_FALSE(o.in.mag_fresh) << "an invalid value is never fed";
  }
}

TEST(Conditioner, TheMountTurnsEveryVectorAndAPermutationEqualsTheFullProduct) {
  SampleConditioner frd, general;
  ConditionerConfig a;
  a.mount = kFrd;
  ASSERT_STREQ(frd.configure(a), "");
  // the same FRD mount, preceded by a tiny rotation about x, so that it is not a signed permutation
  const float e = 1e-7f;
  ConditionerConfig b;
  b.mount = {{{1, 0, 0}, {0, -std::cos(e), -std::sin(e)}, {0, std::sin(e), -std::cos(e)}}};
  ASSERT_STREQ(general.configure(b), "");
  ConditionedSample o1, o2;
  ASSERT_EQ(frd.condition(sample_at(1), o1), Conditioned::Step);
  ASSERT_EQ(general.condition(sample_at(1), o2), Conditioned::Step);
  EXPECT_FLOAT_EQ(o1.in.gyr_rads[0], 0.1f);
  EXPECT_FLOAT_EQ(o1.in.gyr_rads[1], -0.2f);
  EXPECT_FLOAT_EQ(o1.in.gyr_rads[2], -0.3f);
  EXPECT_FLOAT_EQ(o1.in.acc_ms2[2], -9.0f);
  EXPECT_FLOAT_EQ(o1.in.mag_uT[1], 5.0f);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(o1.in.gyr_rads[i], o2.in.gyr_rads[i], 1e-5f);
    EXPECT_NEAR(o1.in.acc_ms2[i], o2.in.acc_ms2[i], 1e-5f);
    EXPECT_NEAR(o1.in.mag_uT[i], o2.in.mag_uT[i], 1e-4f);
  }
}

TEST(Conditioner, CalibrationIsAppliedInTheSensorFrameBeforeTheMount) {
  SampleConditioner c;
  ConditionerConfig cc;
  cc.mount = kFrd;
  cc.calibration.gyro_bias_rads = {0.01f, 0.02f, -0.03f};
  cc.calibration.acc_offset_ms2 = {0.5f, 0.0f, 0.0f};
  cc.calibration.acc_matrix = {{{2, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  cc.calibration.mag_offset_uT = {5.0f, -3.0f, 1.0f};
  cc.calibration.mag_matrix = {{{1, 0, 0}, {0, 0.5f, 0}, {0, 0, 1}}};
  ASSERT_STREQ(c.configure(cc), "");
  ConditionedSample o;
  ASSERT_EQ(c.condition(sample_at(1), o), Conditioned::Step);
  EXPECT_FLOAT_EQ(o.in.gyr_rads[0], 0.1f - 0.01f);
  EXPECT_FLOAT_EQ(o.in.gyr_rads[1], -(0.2f - 0.02f));
  EXPECT_FLOAT_EQ(o.in.gyr_rads[2], -(0.3f + 0.03f));
  EXPECT_FLOAT_EQ(o.in.acc_ms2[0], 2.0f * (1.0f - 0.5f));
  EXPECT_FLOAT_EQ(o.in.mag_uT[0], 20.0f - 5.0f);
  EXPECT_FLOAT_EQ(o.in.mag_uT[1], -(0.5f * (-5.0f + 3.0f)));
  EXPECT_FLOAT_EQ(o.in.mag_uT[2], -(-40.0f - 1.0f));
}

TEST(Conditioner, RefusesWhatCannotBeApplied) {
  SampleConditioner c;
  ConditionerConfig cc;
  cc.mount = {{{1, 0, 0}, {0, 1, 0}, {0, 0, -1}}};
  EXPECT_STRNE(c.configure(cc), "") << "a reflection is not a mount";
  cc = {};
  cc.calibration.mag_matrix = {{{1, 0, 0}, {0, 0, 0}, {0, 0, 1}}};
  EXPECT_STRNE(c.configure(cc), "") << "a singular soft-iron matrix";
  cc = {};
  cc.calibration.gyro_bias_rads[1] = NAN;
  EXPECT_STRNE(c.configure(cc), "") << "a non-finite offset";
}

TEST(Report, LevelBodyFacingNorthInNedAndTheFieldDip) {
  // body FRD level facing north: body -> ENU maps x -> north (ENU y), y -> east (ENU x), z -> down.
  Output out;
  out.flags = 0;
  out.q = quat_positive(enu_from_ned(Quatf{1, 0, 0, 0}));
  ConditionedSample s;
  s.t_ns = 2'500'000'000;
  s.in.mag_uT = {20.0f, 0.0f, 40.0f};  // FRD: north and down
  const AttitudeReport r = make_attitude_report(out, s, 0x1u, 500'000'000, ReportConfig{});
  EXPECT_EQ(r.t_ns, 2'000'000'000);
  EXPECT_FALSE(r.initialising);
  EXPECT_NEAR(r.q_ned[0], 1.0f, 1e-6f);
  EXPECT_NEAR(r.rpy_rad[0], 0.0f, 1e-6f);
  EXPECT_NEAR(r.rpy_rad[1], 0.0f, 1e-6f);
  EXPECT_NEAR(r.heading_deg, 0.0f, 1e-4f);
  EXPECT_NEAR(r.mag_norm_uT, std::sqrt(2000.0f), 1e-3f);
  EXPECT_NEAR(r.mag_dip_deg, std::atan2(40.0f, 20.0f) * 57.2957795f, 1e-3f);
  EXPECT_EQ(r.sample_flags, 0x1u);
}

// ---- frozen sensor ------------------------------------------------------------------------------

namespace {
// `n` samples 5 ms apart, all identical (a frozen chip), from t0; returns the frozen flags.
std::vector<bool> frozen_flags(SampleConditioner& c, const SensorSample& s0, int n, std::int64_t t0_ns) {
  std::vector<bool> f;
  for (int i = 0; i < n; ++i) {
    SensorSample s = s0;
    s.t_ns = t0_ns + 5'000'000LL * i;
    ConditionedSample o;
    EXPECT_EQ(c.condition(s, o), Conditioned::Step);
    f.push_back(o.frozen);
  }
  return f;
}
}  // namespace

TEST(FrozenSensor, ExactlyTheNthIdenticalSampleIsFrozenNotTheOneBefore) {
  SampleConditioner c;
  ConditionerConfig cfg;
  cfg.frozen_samples = 50;
  ASSERT_STREQ(c.configure(cfg), "");
  const std::vector<bool> f = frozen_flags(c, sample_at(0), 60, 0);
  for (int i = 0; i < 49; ++i)
    EXPECT_FALSE(f[static_cast<std::size_t>(i)]) << "sample " << i + 1 << " of the run";
  for (int i = 49; i < 60; ++i)
    EXPECT_TRUE(f[static_cast<std::size_t>(i)]) << "sample " << i + 1 << " of the run";
  // one different value ends the run; the next 49 identical ones are not frozen again
  SensorSample moved = sample_at(0);
  moved.gyr_rads[2] = std::nextafter(moved.gyr_rads[2], 1.0f);  // one bit of one axis
  const std::vector<bool> g = frozen_flags(c, moved, 50, 1'000'000'000);
  for (int i = 0; i < 49; ++i) EXPECT_FALSE(g[static_cast<std::size_t>(i)]) << i;
  EXPECT_TRUE(g[49]);
}

TEST(FrozenSensor, TheAccelerometerHasToRepeatTooAndTheMagnetometerDoesNotCount) {
  SampleConditioner c;
  ConditionerConfig cfg;
  cfg.frozen_samples = 20;
  ASSERT_STREQ(c.configure(cfg), "");
  int frozen = 0;
  for (int i = 0; i < 200; ++i) {
    SensorSample s = sample_at(5'000'000LL * i);
    s.acc_ms2[0] += (i % 2) ? 0.001f : 0.0f;  // the gyro repeats, the accelerometer does not
    ConditionedSample o;
    ASSERT_EQ(c.condition(s, o), Conditioned::Step);
    frozen += o.frozen;
  }
  EXPECT_EQ(frozen, 0);
  for (int i = 0; i < 25; ++i) {
    SensorSample s = sample_at(2'000'000'000LL + 5'000'000LL * i);
    s.mag_uT[0] += static_cast<float>(i);  // a moving field: still frozen (the AK8963 is its own die)
    ConditionedSample o;
    ASSERT_EQ(c.condition(s, o), Conditioned::Step);
    EXPECT_EQ(o.frozen, i >= 19) << i;
  }
}

TEST(FrozenSensor, OffByDefaultAndNoiseAtTheChipsResolutionNeverTriggers) {
  SampleConditioner off;
  ASSERT_STREQ(off.configure({}), "");
  const std::vector<bool> f = frozen_flags(off, sample_at(0), 500, 0);
  EXPECT_EQ(std::count(f.begin(), f.end(), true), 0) << "frozen_samples = 0: detection off";

  // The quietest real case: +-2000 dps (16.4 LSB per deg/s) and +-16 g (2048 LSB/g), the chip's
  // noise of MPU9250_REFERENCE.md section 7 at 200 Hz (0.1 deg/s, 2.1 mg rms), counts quantised as
  // the driver scales them; one million samples at rest.
  SampleConditioner c;
  ConditionerConfig cfg;
  cfg.frozen_samples = frozen_samples_for_rate(200.0);
  ASSERT_EQ(cfg.frozen_samples, 50u);
  ASSERT_STREQ(c.configure(cfg), "");
  std::mt19937 rng(7);
  std::normal_distribution<float> gn(0.0f, 0.1f * 16.4f), an(0.0f, 0.0021f * 2048.0f);
  std::uint32_t longest = 0;
  int frozen = 0;
  for (int i = 0; i < 1'000'000; ++i) {
    SensorSample s;
    s.t_ns = 5'000'000LL * i;
    for (std::size_t k = 0; k < 3; ++k) {
      s.gyr_rads[k] = std::nearbyint(gn(rng)) / 16.4f * 0.017453292f;
      s.acc_ms2[k] = std::nearbyint((k == 2 ? 2048.0f : 0.0f) + an(rng)) / 2048.0f * 9.80665f;
    }
    ConditionedSample o;
    ASSERT_EQ(c.condition(s, o), Conditioned::Step);
    longest = std::max(longest, o.identical_run);
    frozen += o.frozen;
  }
  EXPECT_EQ(frozen, 0);
  EXPECT_LT(longest, 4u) << "identical reads in a row at the chip's noise";
}

TEST(FrozenSensor, SamplesForRateKeepTheDetectionWithinHalfASecond) {
  EXPECT_EQ(frozen_samples_for_rate(200.0), 50u);
  EXPECT_EQ(frozen_samples_for_rate(1000.0), 50u);
  EXPECT_EQ(frozen_samples_for_rate(100.0), 25u);
  EXPECT_EQ(frozen_samples_for_rate(4.0), kFrozenSamplesMin);
  for (double r = 32.0; r <= 1000.0; r += 1.0)
    EXPECT_LE((frozen_samples_for_rate(r) - 1) / r, 0.5)
        << r << " Hz: the N-th identical read comes within 0.5 s";
}

TEST(FrozenGuard, HoldsTheAttitudeLearnsNothingAndReinitialisesWhenTheDataMove) {
  EstimatorParams p;
  p.kind = EstimatorKind::Robust;
  AnyEstimator est(p);
  SampleConditioner c;
  ConditionerConfig cfg;
  cfg.frozen_samples = 50;
  ASSERT_STREQ(c.configure(cfg), "");
  FrozenGuard guard;
  guard.configure(50);
  std::mt19937 rng(3);
  std::normal_distribution<float> n(0.0f, 0.002f);
  auto moving = [&](std::int64_t t) {
    SensorSample s = sample_at(t);
    for (std::size_t k = 0; k < 3; ++k) {
      s.gyr_rads[k] = 0.01f + n(rng);
      s.acc_ms2[k] += n(rng);
    }
    return s;
  };
  std::int64_t t = 0;
  Output o;
  ConditionedSample cs;
  for (int i = 0; i < 400; ++i, t += 5'000'000) {
    ASSERT_EQ(c.condition(moving(t), cs), Conditioned::Step);
    o = guard.step(est, cs);
  }
  ASSERT_TRUE(attitude_valid(o.flags));
  const Vec3f bias_before = est.gyro_bias();
  // frozen: a gyro value far off (2 rad/s) for 10 s; the first 49 reads are still stepped
  SensorSample stuck = moving(t);
  stuck.gyr_rads = {2.0f, -2.0f, 2.0f};
  int held = 0;
  Output first_held;
  Vec3f bias_detected{};
  for (int i = 0; i < 2000; ++i, t += 5'000'000) {
    stuck.t_ns = t;
    ASSERT_EQ(c.condition(stuck, cs), Conditioned::Step);
    o = guard.step(est, cs);
    if (i < 49) {
      EXPECT_FALSE(guard.frozen()) << i;
      continue;
    }
    if (i == 49) {
      first_held = o;
      bias_detected = est.gyro_bias();
    }
    ++held;
    EXPECT_TRUE(guard.frozen());
    EXPECT_EQ(guard.episode_started(), i == 49);
    EXPECT_NE(o.flags & kFlagSensorFrozen, 0u);
    EXPECT_FALSE(attitude_valid(o.flags));
    if (HasFailure()) return;
  }
  EXPECT_EQ(guard.episodes(), 1u);
  EXPECT_EQ(guard.held(), static_cast<std::uint64_t>(held));
  const Vec3f bias_frozen = est.gyro_bias();
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(bias_frozen[k], bias_detected[k]) << "axis " << k << ": not stepped once frozen";
    EXPECT_NEAR(bias_frozen[k], bias_before[k], 0.002f)
        << "axis " << k << ": the 49 reads before the detection";
  }
  for (std::size_t k = 0; k < 4; ++k) EXPECT_EQ(o.q[k], first_held.q[k]) << "the attitude is held";
  // the data move again: re-initialised, flagged for 49 more samples, then valid
  for (int i = 0; i < 60; ++i, t += 5'000'000) {
    ASSERT_EQ(c.condition(moving(t), cs), Conditioned::Step);
    o = guard.step(est, cs);
    EXPECT_EQ(guard.resumed(), i == 0);
    EXPECT_EQ((o.flags & kFlagSensorFrozen) != 0, i < 49) << i;
  }
  EXPECT_TRUE(attitude_valid(o.flags));
}

TEST(NoHeading, TheRobustEstimatorHasNoHeadingUntilAMagnetometerSampleSetsIt) {
  EstimatorParams p;
  p.kind = EstimatorKind::Robust;
  RobustEstimator est;
  est.configure(p);
  Sample s;
  s.dt_s = 0.005f;
  s.acc_ms2 = {0.0f, 0.0f, 9.81f};
  s.mag_uT = {0.0f, 0.0f, 0.0f};
  s.mag_fresh = false;  // the AK8963's first measurement is ~10 ms after the first IMU sample
  for (int i = 0; i < 3; ++i) {
    const Output o = est.step(s);
    EXPECT_TRUE(attitude_valid(o.flags)) << "roll and pitch are known from the accelerometer";
    EXPECT_NE(o.flags & kFlagNoHeading, 0u) << "sample " << i;
    EXPECT_FALSE(heading_valid(o.flags));
  }
  s.mag_uT = {0.0f, 20.0f, -40.0f};
  s.mag_fresh = true;
  const Output o = est.step(s);
  EXPECT_EQ(o.flags & kFlagNoHeading, 0u);
  EXPECT_TRUE(heading_valid(o.flags));
  est.reinitialise();  // a new start: no heading again until the field is seen
  s.mag_fresh = false;
  EXPECT_NE(est.step(s).flags & kFlagNoHeading, 0u);
}
