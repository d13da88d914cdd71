// SampleConditioner and make_attitude_report: what turns a sensor sample into an estimator input,
// and an estimator output into what every encoder reads.
#include <gtest/gtest.h>

#include <cmath>

#include "ahrs/core/attitude_report.hpp"
#include "ahrs/core/frames.hpp"
#include "ahrs/core/sample_conditioner.hpp"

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
