// Estimator property tests: ekf, ekf+comp and robust under random and adversarial inputs (NaN,
// Inf, 1e30, zeros, saturation, zero/negative/huge dt, magnetometer parallel to gravity, long
// gaps). The output is always a finite unit quaternion, the condition is flagged, and once the
// inputs are good again the filter has a level attitude within kRecoveryS.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/estimator.hpp"
#include "ahrs/core/estimator_params.hpp"
#include "ahrs/core/estimator_registry.hpp"

using namespace ahrs::core;

namespace {

constexpr float kDt = 0.01f;
constexpr float kRecoveryS = 1.0f;   // level (tilt < kTiltDeg) and not initialising within this
constexpr float kTiltDeg = 2.0f;
const float kNaN = std::numeric_limits<float>::quiet_NaN();
const float kInf = std::numeric_limits<float>::infinity();

Sample good() {
  Sample s;
  s.dt_s = kDt;
  s.gyr_rads = {0.0f, 0.0f, 0.0f};
  s.acc_ms2 = {0.0f, 0.0f, 9.81f};
  s.mag_uT = {0.0f, 20.0f, -40.0f};
  return s;
}

// The measured vertical turned to the earth frame: (0, 0, 1) for a level attitude.
float tilt_deg(const Quatf& q) {
  const float x = q[1], y = q[2];
  const float r22 = 1.0f - 2.0f * (x * x + y * y);  // R(q) e_z . e_z, the body z axis up component
  return std::acos(std::fmin(1.0f, std::fmax(-1.0f, r22))) * 57.2957795f;
}

void expect_valid(const Output& o, const std::string& what) {
  const float n2 = o.q[0] * o.q[0] + o.q[1] * o.q[1] + o.q[2] * o.q[2] + o.q[3] * o.q[3];
  ASSERT_TRUE(std::isfinite(n2)) << what;
  ASSERT_NEAR(n2, 1.0f, 1e-4f) << what;
  for (float v : o.euler_deg) ASSERT_TRUE(std::isfinite(v)) << what;
  for (float v : o.euler_comp_deg) ASSERT_TRUE(std::isfinite(v)) << what;
  for (float v : o.gyro_bias_rads) ASSERT_TRUE(std::isfinite(v)) << what;
  ASSERT_TRUE(std::isfinite(o.mag_age_s)) << what;
}

struct Case {
  const char* name;
  void (*make)(Sample&);
  std::uint32_t flags;  // one of these must be set on every bad sample (0: no flag required)
  int samples;          // bad samples in a row
};

const Case kCases[] = {
    {"gyro NaN", [](Sample& s) { s.gyr_rads[0] = kNaN; }, kFlagGyroInvalid, 50},
    {"gyro Inf", [](Sample& s) { s.gyr_rads[1] = -kInf; }, kFlagGyroInvalid, 50},
    {"gyro 1e30", [](Sample& s) { s.gyr_rads[2] = 1e30f; }, kFlagGyroInvalid, 1},
    {"gyro 1e20", [](Sample& s) { s.gyr_rads[0] = 1e20f; }, kFlagGyroInvalid, 50},
    {"gyro 100 rad/s", [](Sample& s) { s.gyr_rads = {100.0f, 0.0f, 0.0f}; }, kFlagGyroInvalid, 50},
    {"acc NaN", [](Sample& s) { s.acc_ms2[0] = kNaN; }, kFlagAccRejected, 50},
    {"acc Inf", [](Sample& s) { s.acc_ms2[2] = kInf; }, kFlagAccRejected, 50},
    {"acc 1e30", [](Sample& s) { s.acc_ms2 = {1e30f, 1e30f, 1e30f}; }, kFlagAccRejected, 50},
    {"acc zero", [](Sample& s) { s.acc_ms2 = {0.0f, 0.0f, 0.0f}; }, kFlagAccRejected, 50},
    {"acc 200 m/s^2", [](Sample& s) { s.acc_ms2 = {0.0f, 0.0f, 200.0f}; }, kFlagAccRejected, 50},
    {"acc saturated 16 g", [](Sample& s) { s.acc_ms2 = {156.9f, 156.9f, 156.9f}; }, 0, 20},
    {"mag NaN", [](Sample& s) { s.mag_uT[1] = kNaN; }, kFlagMagRejected, 50},
    {"mag 1e30", [](Sample& s) { s.mag_uT = {1e30f, 0.0f, 0.0f}; }, kFlagMagRejected, 50},
    {"mag zero", [](Sample& s) { s.mag_uT = {0.0f, 0.0f, 0.0f}; }, kFlagMagRejected, 50},
    {"mag parallel to gravity", [](Sample& s) { s.mag_uT = {0.0f, 0.0f, -45.0f}; },
     kFlagMagRejected | kFlagMagDisturbed, 50},
    {"dt zero", [](Sample& s) { s.dt_s = 0.0f; }, kFlagDtClamped, 50},
    {"dt negative", [](Sample& s) { s.dt_s = -0.01f; }, kFlagDtClamped, 50},
    {"dt huge", [](Sample& s) { s.dt_s = 1e30f; }, kFlagDtClamped, 5},
    {"dt NaN", [](Sample& s) { s.dt_s = kNaN; }, kFlagDtClamped | kFlagGyroInvalid, 5},
    {"long gap (1 h)", [](Sample& s) { s.dt_s = 3600.0f; }, kFlagDtClamped, 1},
    {"everything NaN", [](Sample& s) {
       s.dt_s = kNaN;
       s.gyr_rads = {kNaN, kNaN, kNaN};
       s.acc_ms2 = {kNaN, kNaN, kNaN};
       s.mag_uT = {kNaN, kNaN, kNaN};
     }, kFlagAccRejected, 50},
};

const EstimatorKind kKinds[] = {EstimatorKind::Ekf, EstimatorKind::EkfComp, EstimatorKind::Robust};

EstimatorParams params_of(EstimatorKind k) {
  EstimatorParams p;
  p.kind = k;
  return p;
}

}  // namespace

TEST(EstimatorProperty, AdversarialInputsAreFlaggedOutputStaysFiniteAndRecovers) {
  for (EstimatorKind kind : kKinds) {
    for (const Case& c : kCases) {
      const std::string what = std::string(to_string(kind)) + ", " + c.name;
      AnyEstimator est(params_of(kind));
      for (int i = 0; i < 200; ++i) expect_valid(est.step(good()), what + " (before)");
      for (int i = 0; i < c.samples; ++i) {
        Sample s = good();
        c.make(s);
        const Output o = est.step(s);
        expect_valid(o, what);
        if (c.flags != 0) {
          EXPECT_NE(o.flags & c.flags, 0u) << what << ": flags 0x" << std::hex << o.flags;
        }
      }
      int recovered_at = -1;
      const int n = static_cast<int>(kRecoveryS / kDt);
      for (int i = 0; i < n; ++i) {
        const Output o = est.step(good());
        expect_valid(o, what + " (after)");
        const bool ok = (o.flags & kFlagInitialising) == 0 && tilt_deg(o.q) < kTiltDeg;
        if (ok && recovered_at < 0) recovered_at = i;
        if (!ok) recovered_at = -1;  // must stay recovered
      }
      EXPECT_GE(recovered_at, 0) << what << ": not level within " << kRecoveryS << " s of good data";
    }
  }
}

TEST(EstimatorProperty, RandomInputsNeverGiveANonFiniteOutput) {
  std::mt19937 rng(12345);
  const float kSpecial[] = {0.0f, -0.0f, kNaN, kInf, -kInf, 1e30f, -1e30f, 1e-30f, 40.0f, 180.0f, 5650.0f};
  std::uniform_real_distribution<float> uni(-1.0f, 1.0f);
  std::uniform_int_distribution<int> pick(0, 20), exp10(-6, 6);
  auto value = [&]() {
    const int k = pick(rng);
    if (k < 11) return kSpecial[k];
    return uni(rng) * std::pow(10.0f, static_cast<float>(exp10(rng)));
  };
  for (EstimatorKind kind : kKinds) {
    AnyEstimator est(params_of(kind));
    for (int i = 0; i < 20000; ++i) {
      Sample s = good();
      // mostly good data with random faults, so that the filters initialise and run in between
      if (pick(rng) < 6) {
        s.dt_s = value();
        for (float& v : s.gyr_rads) v = value();
        for (float& v : s.acc_ms2) v = value();
        for (float& v : s.mag_uT) v = value();
        s.mag_fresh = pick(rng) < 15;
      }
      expect_valid(est.step(s), std::string(to_string(kind)) + " random step " + std::to_string(i));
    }
  }
}

// Parameters that bypass validate_params (sigma_g 1e30: the covariance overflows) must not give a
// NaN either: the state check starts the filter again, flags it and counts it.
TEST(EstimatorProperty, EkfStateCheckResetsABrokenStateAndCountsIt) {
  for (EstimatorKind kind : {EstimatorKind::Ekf, EstimatorKind::EkfComp}) {
    EstimatorParams p = params_of(kind);
    p.ekf.sigma_g_rads = 1e30f;
    ASSERT_FALSE(validate_params(p).empty());
    AttitudeEstimator est(p);
    std::uint32_t reset_flags = 0;
    for (int i = 0; i < 100; ++i) {
      Sample s = good();
      s.gyr_rads = {0.1f, 0.0f, 0.0f};
      const Output o = est.step(s);
      expect_valid(o, "sigma_g 1e30");
      reset_flags |= o.flags & kFlagStateReset;
    }
    EXPECT_NE(reset_flags, 0u);
    EXPECT_GT(est.state_resets(), 0u);
    // the same estimator on valid parameters: no reset
    est.configure(params_of(kind));
    for (int i = 0; i < 1000; ++i) EXPECT_EQ(est.step(good()).flags & kFlagStateReset, 0u);
    EXPECT_EQ(est.state_resets(), 0u);
  }
}

// The acceptance ranges are the tables' (kEkfFields, ...) that validate_params applies.
TEST(EstimatorProperty, ValidateParamsAppliesTheSharedRanges) {
  EstimatorParams p;
  EXPECT_TRUE(validate_params(p).empty());
  p.ekf.sigma_g_rads = 1e10f;
  EXPECT_NE(validate_params(p).message().find("ekf.sigma_g_rads must be in (0, 10]"), std::string_view::npos);
  p = EstimatorParams{};
  p.ekf.sigma0_rad = 1e30f;
  EXPECT_NE(validate_params(p).message().find("ekf.sigma0_rad"), std::string_view::npos);
  p = EstimatorParams{};
  p.ekf.sigma_g_rads = static_cast<float>(kEkfFields[0].range.hi);  // sigma_g_rads: (0, 10]
  EXPECT_TRUE(validate_params(p).empty());
}
