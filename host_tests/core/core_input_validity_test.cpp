// What the estimators do with samples they cannot trust (issue 20): a stall (a gap in the samples
// longer than dt_max_s: the loop stopped while the chip kept sampling) re-initialises the attitude
// and keeps the gyro bias learned before it; samples the driver or the conditioner marked invalid
// (Sample::gyr_valid / acc_valid) are flagged and never learned from; an all-zero magnetometer is
// rejected and the estimator runs 6-axis without a heading. Every estimator kind (ekf, ekf+comp,
// robust), on the simulated chip's synthetic motion with known truth.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/gyro_check.hpp"
#include "ahrs/core/metrics.hpp"
#include "ahrs/core/sample_conditioner.hpp"
#include "ahrs/drivers/synthetic_motion.hpp"

namespace {

using namespace ahrs::core;
using ahrs::drivers::SyntheticMotion;
using ahrs::drivers::SyntheticMotionParams;
using ahrs::drivers::TruthSample;

constexpr double kRad2Deg = 57.29577951308232;

EstimatorParams params_of(EstimatorKind kind) {
  EstimatorParams p;
  p.kind = kind;
  return p;
}

const EstimatorKind kKinds[] = {EstimatorKind::Ekf, EstimatorKind::EkfComp, EstimatorKind::Robust};

std::string name_of(EstimatorKind k) { return std::string(to_string(k)); }

SyntheticMotionParams motion(double duration_s) {
  SyntheticMotionParams sp;
  sp.rate_hz = 100.0;
  sp.duration_s = duration_s;
  sp.seed = 3;
  return sp;
}

// One step's result against the truth.
struct Rec {
  double t = 0.0;
  double total_deg = 0.0, incl_deg = 0.0;
  std::uint32_t flags = 0;
  Vec3f bias{};        // the bias the output says it subtracted
  Vec3f bias_after{};  // est.gyro_bias() after the step
};

double rms_total(const std::vector<Rec>& r, double from, double to, double* incl = nullptr) {
  double s = 0.0, si = 0.0;
  std::size_t n = 0;
  for (const Rec& x : r) {
    if (x.t < from || x.t >= to) continue;
    s += x.total_deg * x.total_deg;
    si += x.incl_deg * x.incl_deg;
    ++n;
  }
  if (incl != nullptr) *incl = n ? std::sqrt(si / static_cast<double>(n)) : 0.0;
  return n ? std::sqrt(s / static_cast<double>(n)) : 0.0;
}

// The source through `est`, the samples with gap_from <= t < gap_to never given to it (a stall:
// the first sample after carries the whole gap as its dt). `edit` may change each sample.
template <class Edit>
std::vector<Rec> run(Estimator& est, const SyntheticMotionParams& sp, double gap_from, double gap_to,
                     Edit edit) {
  SyntheticMotion src(sp);
  std::vector<Rec> out;
  TruthSample ts;
  double t_prev = -1.0;
  while (src.next(ts) == ahrs::hal::Status::Ok) {
    const double t = static_cast<double>(ts.t_ns) * 1e-9;
    if (t >= gap_from && t < gap_to) continue;
    Sample s;
    s.dt_s = t_prev < 0.0 ? 0.0f : static_cast<float>(t - t_prev);
    s.gyr_rads = ts.gyr_rads;
    s.acc_ms2 = ts.acc_ms2;
    s.mag_uT = ts.mag_uT;
    s.mag_fresh = true;
    edit(t, s);
    t_prev = t;
    const Output o = est.step(s);
    Rec r;
    r.t = t;
    BroadError e;
    if (broad_error(o.q, ts.ref_q, e)) {
      r.total_deg = e.total_rad * kRad2Deg;
      r.incl_deg = e.inclination_rad * kRad2Deg;
    }
    r.flags = o.flags;
    r.bias = o.gyro_bias_rads;
    r.bias_after = est.gyro_bias();
    out.push_back(r);
  }
  return out;
}
std::vector<Rec> run(Estimator& est, const SyntheticMotionParams& sp, double gap_from = -1.0,
                     double gap_to = -1.0) {
  return run(est, sp, gap_from, gap_to, [](double, Sample&) {});
}

void report(const std::string& what, double v) {
  std::printf("[ numbers  ] %s: %.3f\n", what.c_str(), v);
  ::testing::Test::RecordProperty(what, std::to_string(v));
}

// ---------------------------------------------------------------------------------------------
// Stall: a 3 s gap in motion (the samples of 5 s <= t < 8 s never reach the estimator).

TEST(Stall, AGapLongerThanDtMaxReinitialisesTheAttitudeAndKeepsTheBias) {
  const SyntheticMotionParams sp = motion(38.0);
  for (const EstimatorKind kind : kKinds) {
    SCOPED_TRACE(name_of(kind));
    AnyEstimator ref(params_of(kind));
    AnyEstimator est(params_of(kind));
    // The EKF learns no bias by default: give both a bias to carry (the motion's own, roughly).
    if (kind != EstimatorKind::Robust) {
      const Vec3f seed{0.0017f, -0.0026f, 0.0035f};
      ref.seed_gyro_bias(seed);
      est.seed_gyro_bias(seed);
    }
    const std::vector<Rec> r0 = run(ref, sp);
    const std::vector<Rec> r1 = run(est, sp, 5.0, 8.0);

    // The first sample after the gap: flagged stall (and dt_clamped), and only that one.
    std::size_t at = 0;
    while (at < r1.size() && r1[at].t < 8.0) ++at;
    ASSERT_LT(at, r1.size());
    ASSERT_GT(at, 0u);
    EXPECT_NE(r1[at].flags & kFlagStall, 0u) << "flags 0x" << std::hex << r1[at].flags;
    EXPECT_NE(r1[at].flags & kFlagDtClamped, 0u);
    EXPECT_EQ(r1[at].flags & kFlagInitialising, 0u) << "re-initialised on that very sample";
    std::size_t stalls = 0;
    for (const Rec& x : r1) stalls += (x.flags & kFlagStall) != 0u;
    EXPECT_EQ(stalls, 1u);

    // The bias: the one learned before the gap, exactly (nothing learned across it).
    for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(r1[at].bias[i], r1[at - 1].bias_after[i]) << "axis " << i;

    // The attitude right after the gap comes from the accelerometer and the magnetometer, and the
    // 30 s after it are close to the run without a gap (measured, RMS total 8..38 s: robust 5.3 deg
    // vs 4.2 without the gap, EKF 3.1 vs 1.0; the EKF and ekf+comp carried the old attitude across
    // the gap before, which failed these bounds).
    EXPECT_LT(r1[at].total_deg, 15.0);
    double incl = 0.0;
    const double after = rms_total(r1, 8.0, 38.0, &incl);
    double ref_incl = 0.0;
    const double ref_after = rms_total(r0, 8.0, 38.0, &ref_incl);
    report(name_of(kind) + " rms total 8..38 s after the stall [deg]", after);
    report(name_of(kind) + " rms total 8..38 s without it [deg]", ref_after);
    report(name_of(kind) + " rms inclination 8..38 s after the stall [deg]", incl);
    report(name_of(kind) + " rms inclination 8..38 s without it [deg]", ref_incl);
    for (std::size_t i = 0; i < 3; ++i) {
      report(name_of(kind) + " bias before the stall [deg/s] axis " + std::to_string(i),
             static_cast<double>(r1[at - 1].bias_after[i]) * kRad2Deg);
      report(name_of(kind) + " bias at 38 s [deg/s] axis " + std::to_string(i),
             static_cast<double>(r1.back().bias_after[i]) * kRad2Deg);
      report(name_of(kind) + " bias at 38 s without the stall [deg/s] axis " + std::to_string(i),
             static_cast<double>(r0.back().bias_after[i]) * kRad2Deg);
    }
    EXPECT_LT(after, ref_after + 3.0);
    EXPECT_LT(incl, ref_incl + 2.0);
    // ... and the bias at the end is where the run without a gap has it (robust: learned in motion).
    for (std::size_t i = 0; i < 3; ++i)
      EXPECT_NEAR(static_cast<double>(r1.back().bias_after[i]) * kRad2Deg,
                  static_cast<double>(r0.back().bias_after[i]) * kRad2Deg, 0.4)
          << "axis " << i;
  }
}

TEST(Stall, GapsUpToDtMaxAreNotStalls) {
  const SyntheticMotionParams sp = motion(10.0);
  for (const EstimatorKind kind : kKinds) {
    SCOPED_TRACE(name_of(kind));
    AnyEstimator est(params_of(kind));
    // 0.09 s missing: dt = 0.1 s (the default dt_max_s) at 100 Hz
    const std::vector<Rec> r = run(est, sp, 5.0, 5.09);
    for (const Rec& x : r) EXPECT_EQ(x.flags & kFlagStall, 0u) << "t " << x.t;
  }
}

TEST(Stall, AStallBeforeAnAccelerometerSampleStaysFlaggedUntilTheAttitudeIsBack) {
  const SyntheticMotionParams sp = motion(12.0);
  for (const EstimatorKind kind : kKinds) {
    SCOPED_TRACE(name_of(kind));
    AnyEstimator est(params_of(kind));
    // after the gap the accelerometer reads 0 for 0.5 s: nothing to re-initialise from
    const std::vector<Rec> r = run(est, sp, 5.0, 8.0, [](double t, Sample& s) {
      if (t >= 8.0 && t < 8.5) s.acc_ms2 = {0.0f, 0.0f, 0.0f};
    });
    for (const Rec& x : r) {
      if (x.t >= 8.0 && x.t < 8.5) {
        EXPECT_NE(x.flags & kFlagStall, 0u) << "t " << x.t;
        EXPECT_NE(x.flags & kFlagInitialising, 0u) << "t " << x.t;
      } else if (x.t > 8.51) {
        EXPECT_EQ(x.flags & (kFlagStall | kFlagInitialising), 0u) << "t " << x.t;
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Samples the sensor marked invalid (the driver's saturation flags -> Sample::gyr_valid / acc_valid)

TEST(InvalidSamples, ASaturatedGyroIsFlaggedAndNeverLearnedFrom) {
  SyntheticMotionParams sp = motion(20.0);
  sp.moving = false;  // at rest: the robust estimator learns its bias from rest
  for (const EstimatorKind kind : kKinds) {
    SCOPED_TRACE(name_of(kind));
    EstimatorParams p = params_of(kind);
    p.gyro_bias.window_s = 30.0f;  // the EKF's start-up rest window open the whole run
    AnyEstimator est(p);
    Vec3f before{};
    std::vector<Rec> r = run(est, sp, -1.0, -1.0, [&](double t, Sample& s) {
      if (t >= 10.0 && t < 12.0) {  // 2 s of a saturated gyro: full scale on x
        s.gyr_rads = {34.9f, 0.0f, 0.0f};
        s.gyr_valid = false;
      }
    });
    for (const Rec& x : r) {
      if (x.t < 9.999) before = x.bias_after;
      if (x.t >= 10.0 && x.t < 12.0) {
        EXPECT_NE(x.flags & kFlagGyroInvalid, 0u) << "t " << x.t;
        EXPECT_FALSE(attitude_valid(x.flags));
        for (std::size_t i = 0; i < 3; ++i)
          EXPECT_EQ(x.bias_after[i], before[i]) << "t " << x.t << " axis " << i;
      }
    }
    // the attitude did not turn with the saturated reading (34.9 rad/s for 2 s)
    double max_after = 0.0;
    for (const Rec& x : r)
      if (x.t >= 12.0) max_after = std::max(max_after, x.total_deg);
    EXPECT_LT(max_after, 5.0);
  }
}

// A saturated stretch in motion (1 s of the gyro flagged invalid, 10 <= t < 11): the rotation over it
// is unknown, as over a gap. The first valid sample after it is flagged stall and the attitude starts
// again from the accelerometer and magnetometer, the bias kept; before, the estimators carried on
// from the held rate (robust) or without prediction (EKF), and the error stayed large for seconds.
TEST(InvalidSamples, ASaturatedStretchLongerThanDtMaxIsAStall) {
  const SyntheticMotionParams sp = motion(20.0);
  for (const EstimatorKind kind : kKinds) {
    SCOPED_TRACE(name_of(kind));
    AnyEstimator est(params_of(kind));
    Vec3f before{};
    const std::vector<Rec> r = run(est, sp, -1.0, -1.0, [&](double t, Sample& s) {
      if (t >= 10.0 && t < 11.0) s.gyr_valid = false;
    });
    const Rec* first_after = nullptr;
    for (const Rec& x : r) {
      if (x.t < 9.999) before = x.bias_after;
      if (x.t >= 11.0 && first_after == nullptr) first_after = &x;
    }
    ASSERT_NE(first_after, nullptr);
    EXPECT_NE(first_after->flags & kFlagStall, 0u) << "flags 0x" << std::hex << first_after->flags;
    EXPECT_FALSE(attitude_valid(first_after->flags));
    for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(first_after->bias_after[i], before[i], 1e-6) << "axis " << i;
    const double after = rms_total(r, 11.5, 14.0);
    report(name_of(kind) + " RMS 11.5-14 s after a 1 s saturated stretch [deg]", after);
    EXPECT_LT(after, 20.0);  // measured 7.4 (ekf) / 12.0 (robust); without the re-initialisation 50.0 / 57.8
    // a short clip (below dt_max_s) is not a stall
    AnyEstimator est2(params_of(kind));
    const std::vector<Rec> r2 = run(est2, sp, -1.0, -1.0, [&](double t, Sample& s) {
      if (t >= 10.0 && t < 10.05) s.gyr_valid = false;
    });
    for (const Rec& x : r2) EXPECT_EQ(x.flags & kFlagStall, 0u) << "t " << x.t;
  }
}

TEST(InvalidSamples, AnAccelerometerMarkedInvalidIsRejected) {
  const SyntheticMotionParams sp = motion(20.0);
  for (const EstimatorKind kind : kKinds) {
    SCOPED_TRACE(name_of(kind));
    AnyEstimator est(params_of(kind));
    // saturated at 16 g on x (what --sim-acc-scale=1e30,1,1 makes of the chip's registers)
    std::vector<Rec> r = run(est, sp, -1.0, -1.0, [](double t, Sample& s) {
      if (t >= 8.0 && t < 10.0) {
        s.acc_ms2[0] = 156.9f;
        s.acc_valid = false;
      }
    });
    for (const Rec& x : r)
      if (x.t >= 8.0 && x.t < 10.0) {
        EXPECT_NE(x.flags & kFlagAccRejected, 0u) << "t " << x.t;
      }
    double incl = 0.0;
    (void)rms_total(r, 8.0, 20.0, &incl);
    report(name_of(kind) + " rms inclination 8..20 s with 2 s of invalid accel [deg]", incl);
    EXPECT_LT(incl, 5.0);
  }
}

TEST(InvalidSamples, TheConditionerCarriesTheSensorsVerdict) {
  SampleConditioner c;
  ASSERT_STREQ(c.configure(ConditionerConfig{}), "");
  SensorSample s;
  s.t_ns = 1;
  s.gyr_valid = false;
  ConditionedSample out;
  ASSERT_EQ(c.condition(s, out), Conditioned::Step);
  EXPECT_FALSE(out.in.gyr_valid);
  EXPECT_TRUE(out.in.acc_valid);
  s.t_ns = 2;
  s.gyr_valid = true;
  s.acc_valid = false;
  ASSERT_EQ(c.condition(s, out), Conditioned::Step);
  EXPECT_TRUE(out.in.gyr_valid);
  EXPECT_FALSE(out.in.acc_valid);
}

// ---------------------------------------------------------------------------------------------
// A magnetometer that reads exactly 0, 0, 0: 6-axis, flagged, no heading

TEST(DeadMagnetometer, AllZeroRunsSixAxisWithoutAHeading) {
  const SyntheticMotionParams sp = motion(20.0);
  for (const EstimatorKind kind : kKinds) {
    SCOPED_TRACE(name_of(kind));
    AnyEstimator est(params_of(kind));
    std::vector<Rec> r = run(est, sp, -1.0, -1.0, [](double t, Sample& s) {
      if (t < 15.0) s.mag_uT = {0.0f, 0.0f, 0.0f};
    });
    ASSERT_FALSE(r.empty());
    EXPECT_EQ(r[1].flags & kFlagInitialising, 0u) << "the EKF initialises without a field too";
    for (const Rec& x : r) {
      if (x.t < 15.0) {
        EXPECT_EQ(x.flags & (kFlagMagRejected | kFlagNoHeading), kFlagMagRejected | kFlagNoHeading)
            << "t " << x.t;
        EXPECT_FALSE(heading_valid(x.flags));
      } else {
        EXPECT_EQ(x.flags & kFlagNoHeading, 0u) << "t " << x.t;
      }
    }
    double incl = 0.0;
    (void)rms_total(r, 1.0, 15.0, &incl);
    report(name_of(kind) + " rms inclination 1..15 s without a magnetometer [deg]", incl);
    EXPECT_LT(incl, 5.0);
  }
}

// ---------------------------------------------------------------------------------------------
// A gyro that disagrees with the accelerometer (GyroConsistency, used by the run loop)

TEST(GyroConsistency, AGoodGyroAgreesThroughRotationAndTranslation) {
  SyntheticMotionParams sp = motion(60.0);
  sp.rate_hz = 200.0;  // as the simulated chip of ahrs run
  SyntheticMotion src(sp);
  GyroConsistency check;
  TruthSample ts;
  std::size_t flagged = 0;
  double prev = -1.0;
  while (src.next(ts) == ahrs::hal::Status::Ok) {
    const double t = static_cast<double>(ts.t_ns) * 1e-9;
    flagged += check.step(ts.gyr_rads, ts.acc_ms2, prev < 0.0 ? 0.0f : static_cast<float>(t - prev)) ? 1 : 0;
    prev = t;
  }
  report("GyroConsistency windows judged in 60 s", static_cast<double>(check.windows_judged()));
  EXPECT_GT(check.windows_judged(), 100u);
  EXPECT_EQ(flagged, 0u);
}

TEST(GyroConsistency, AnOffsetOfHundredsOfDegreesPerSecondIsFound) {
  for (const float bias_dps : {1000.0f, -1000.0f}) {
    SCOPED_TRACE(bias_dps);
    SyntheticMotionParams sp = motion(20.0);
    sp.rate_hz = 200.0;
    sp.gyro_bias_dps = {bias_dps, 0.0f, 0.0f};
    SyntheticMotion src(sp);
    GyroConsistency check;
    TruthSample ts;
    double prev = -1.0, first = -1.0;
    std::size_t flagged = 0, n = 0;
    while (src.next(ts) == ahrs::hal::Status::Ok) {
      const double t = static_cast<double>(ts.t_ns) * 1e-9;
      const bool bad = check.step(ts.gyr_rads, ts.acc_ms2, prev < 0.0 ? 0.0f : static_cast<float>(t - prev));
      if (bad && first < 0.0) first = t;
      flagged += bad ? 1 : 0;
      ++n;
      prev = t;
    }
    report("GyroConsistency first flagged [s], bias " + std::to_string(bias_dps), first);
    report("GyroConsistency fraction flagged, bias " + std::to_string(bias_dps),
           static_cast<double>(flagged) / static_cast<double>(n));
    EXPECT_GE(first, 0.0);
    EXPECT_LT(first, 5.0);
    EXPECT_GT(static_cast<double>(flagged), 0.4 * static_cast<double>(n));
  }
}

}  // namespace
