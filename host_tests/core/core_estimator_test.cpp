// AttitudeEstimator: equivalence with a plain double transcription of METHOD.md, covariance and
// norm properties over long runs, frames, the compensator, bad input, and no heap in the loop.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>
#include <string_view>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/estimator_params.hpp"
#include "ahrs/core/synthetic.hpp"
#include "reference_ekf.hpp"
#include "test_support.hpp"

namespace {

using namespace ahrs::core;
using ahrs::test::ReferenceEkf;

Eigen::Vector4d to_d(const Quatf& q) { return Eigen::Vector4d(q[0], q[1], q[2], q[3]); }
Eigen::Vector3d to_d(const Vec3f& v) { return Eigen::Vector3d(v[0], v[1], v[2]); }

bool all_finite(const Output& o) {
  for (float x : o.q)
    if (!std::isfinite(x)) return false;
  for (const Vec3f* v : {&o.euler_deg, &o.euler_comp_deg, &o.psi_deg, &o.psi_int_degs})
    for (float x : *v)
      if (!std::isfinite(x)) return false;
  return true;
}

struct Case {
  NavFrame frame;
  Vertical vertical;
  float rate_scale;
};

// The float estimator against the double reference (6-row batch Joseph update), sample by sample.
void check_against_reference(const Case& c, int n, double tol_deg) {
  EstimatorParams p;
  p.kind = EstimatorKind::Ekf;
  p.ekf.frame = c.frame;
  p.ekf.vertical = c.vertical;
  AttitudeEstimator est(p);
  ReferenceEkf ref(p.ekf);
  SyntheticParams sp;
  sp.rate_scale = c.rate_scale;
  SyntheticImu imu(sp);
  double worst = 0;
  for (int i = 0; i < n; ++i) {
    Sample s = imu.next();
    if (i == 0) s.acc_ms2[0] += 2.0f;  // start about 12 deg off so the update has work to do
    const Output o = est.step(s);
    if (i == 0) {
      ref.triad(to_d(s.acc_ms2), to_d(s.mag_uT));
    } else {
      ref.step(s.dt_s, to_d(s.gyr_rads), to_d(s.acc_ms2), to_d(s.mag_uT));
    }
    const double e = ahrs::test::quat_angle(to_d(o.q), ref.q_enu()) * 180 / M_PI;
    worst = std::max(worst, e);
    ASSERT_LT(e, tol_deg) << "sample " << i;
  }
  // Not trivially equal: the estimator moved far from where it started.
  ::testing::Test::RecordProperty("worst_deg", std::to_string(worst));
}

TEST(CoreEstimator, MatchesPlainDoubleReferenceEnuMeasured) {
  check_against_reference({NavFrame::Enu, Vertical::Measured, 1.0f}, 8000, 0.01);
}
TEST(CoreEstimator, MatchesPlainDoubleReferenceNedMeasured) {
  check_against_reference({NavFrame::Ned, Vertical::Measured, 1.0f}, 8000, 0.01);
}
TEST(CoreEstimator, MatchesPlainDoubleReferencePredictedVerticalFast) {
  check_against_reference({NavFrame::Enu, Vertical::Predicted, 3.0f}, 8000, 0.01);
  check_against_reference({NavFrame::Ned, Vertical::Predicted, 3.0f}, 8000, 0.01);
}

TEST(CoreEstimator, FirstStepsMatchReferenceClosely) {
  EstimatorParams p;
  p.kind = EstimatorKind::Ekf;
  AttitudeEstimator est(p);
  ReferenceEkf ref(p.ekf);
  SyntheticImu imu;
  for (int i = 0; i < 5; ++i) {
    Sample s = imu.next();
    if (i == 0) s.acc_ms2[1] += 3.0f;
    const Output o = est.step(s);
    if (i == 0) {
      ref.triad(to_d(s.acc_ms2), to_d(s.mag_uT));
    } else {
      ref.step(s.dt_s, to_d(s.gyr_rads), to_d(s.acc_ms2), to_d(s.mag_uT));
      // the covariance too (relative to its size)
      const Eigen::Matrix4d pd = est.covariance().cast<double>();
      EXPECT_LT((pd - ref.P).cwiseAbs().maxCoeff(), 2e-3 * ref.P.cwiseAbs().maxCoeff()) << i;
    }
    EXPECT_LT(ahrs::test::quat_angle(to_d(o.q), ref.q_enu()), 2e-6) << i;
  }
}

TEST(CoreEstimator, NedAndEnuGiveTheSameEnuQuaternion) {
  EstimatorParams pe, pn;
  pn.ekf.frame = NavFrame::Ned;
  AttitudeEstimator ee(pe), en(pn);
  SyntheticParams sp;
  sp.rate_scale = 2.0f;
  SyntheticImu imu(sp);
  for (int i = 0; i < 20000; ++i) {
    const Sample s = imu.next();
    const Output a = ee.step(s), b = en.step(s);
    ASSERT_LT(ahrs::test::quat_angle(to_d(a.q), to_d(b.q)) * 180 / M_PI, 1e-3) << i;
    ASSERT_GE(a.q[0], 0.0f);
    ASSERT_GE(b.q[0], 0.0f);
  }
}

TEST(CoreEstimator, CovarianceSymmetricPsdAndQuaternionUnitOverLongRandomRuns) {
  for (std::uint32_t seed : {1u, 2u, 3u}) {
    EstimatorParams p;
    p.ekf.frame = seed == 2 ? NavFrame::Ned : NavFrame::Enu;
    AttitudeEstimator est(p);
    SyntheticParams sp;
    sp.seed = seed;
    sp.rate_scale = 1.0f + static_cast<float>(seed);
    sp.acc_noise_ms2 = 0.3f;
    sp.mag_noise_uT = 2.0f;
    SyntheticImu imu(sp);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> jump(-1.0f, 1.0f);
    for (int i = 0; i < 60000; ++i) {
      Sample s = imu.next();
      if (i % 997 == 0) s.acc_ms2 = {jump(rng) * 20.0f, jump(rng) * 20.0f, jump(rng) * 20.0f};  // a kick
      const Output o = est.step(s);
      ASSERT_TRUE(all_finite(o));
      const Quat4& q = est.nav_quaternion();
      ASSERT_NEAR(q.norm(), 1.0f, 1e-6f);
      if (i % 50 == 0) {
        const M4 P = est.covariance();
        ASSERT_EQ((P - P.transpose()).cwiseAbs().maxCoeff(), 0.0f) << i;
        const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> es(P.cast<double>());
        const double lmax = es.eigenvalues().maxCoeff();
        ASSERT_GE(es.eigenvalues().minCoeff(), -1e-5 * lmax) << i;
        // P lives in the tangent space: the projection leaves (almost) nothing along q.
        ASSERT_LT(std::abs((q.cast<double>().transpose() * P.cast<double>() * q.cast<double>())(0)), 1e-5 * lmax);
      }
    }
  }
}

TEST(CoreEstimator, PsiNormInvariantUnderThePredictionFilter) {
  EstimatorParams p;
  p.kind = EstimatorKind::EkfComp;  // the compensator runs (the default kind is robust)
  p.comp.psi0_deg = {1.0f, -2.0f, 0.5f};
  AttitudeEstimator est(p);
  SyntheticParams sp;
  sp.rate_scale = 2.0f;
  SyntheticImu imu(sp);
  const double n0 = std::sqrt(1.0 + 4.0 + 0.25);
  double worst = 0, moved = 0;
  for (int i = 0; i < 100000; ++i) {
    const Output o = est.step(imu.next());
    const double n = to_d(o.psi_deg).norm();
    worst = std::max(worst, std::abs(n - n0) / n0);
    moved = std::max(moved, (to_d(o.psi_deg) - Eigen::Vector3d(1, -2, 0.5)).norm());
  }
  EXPECT_LT(worst, 1e-4);
  EXPECT_GT(moved, 1.0);  // Psi did rotate
}

TEST(CoreEstimator, PsiFirstStepUsesZeroInitialDerivative) {
  EstimatorParams p;
  p.kind = EstimatorKind::EkfComp;
  AttitudeEstimator est(p);
  SyntheticImu imu;
  const Sample s0 = imu.next();
  (void)est.step(s0);
  const Sample s1 = imu.next();
  const Output o = est.step(s1);
  // (I + dt/2 [w^n_1 x]) Psi_1 = Psi_0
  const Eigen::Vector4d q = est.nav_quaternion().cast<double>();
  const Eigen::Matrix3d c = ReferenceEkf::dcm(q);
  const Eigen::Vector3d a = 0.5 * double(s1.dt_s) * c * to_d(s1.gyr_rads);
  Eigen::Matrix3d ax;
  ax << 0, -a[2], a[1], a[2], 0, -a[0], -a[1], a[0], 0;
  const Eigen::Vector3d lhs = (Eigen::Matrix3d::Identity() + ax) * to_d(o.psi_deg);
  EXPECT_LT((lhs - Eigen::Vector3d(1, 1, 1)).norm(), 1e-6);
  // integral: trapezoid of Psi_0 and Psi_1
  EXPECT_LT((to_d(o.psi_int_degs) - 0.5 * double(s1.dt_s) * (to_d(o.psi_deg) + Eigen::Vector3d(1, 1, 1))).norm(), 1e-7);
}

TEST(CoreEstimator, CompensatorAppliesGainsAndRegulators) {
  EstimatorParams p;
  p.kind = EstimatorKind::EkfComp;
  p.comp.kp = {2.0f, -3.0f, 0.5f};
  p.comp.ki = {0.1f, 0.2f, -0.3f};
  p.comp.eps_deg = {1.0f, 2.0f, 3.0f};
  for (Regulator reg : {Regulator::Fixed, Regulator::Running}) {
    p.comp.regulator = reg;
    AttitudeEstimator est(p);
    SyntheticImu imu;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int k = 1; k <= 2000; ++k) {
      const Output o = est.step(imu.next());
      const Vec3f pk = compensator_p(p.comp, o.psi_deg, o.psi_int_degs);
      mean += (to_d(pk) - mean) / k;
      const Vec3f eps = reg == Regulator::Fixed
                            ? p.comp.eps_deg
                            : Vec3f{static_cast<float>(-mean[0]), static_cast<float>(-mean[1]), static_cast<float>(-mean[2])};
      const Vec3f want = compensate_euler(o.euler_deg, pk, eps);
      for (int i = 0; i < 3; ++i) ASSERT_NEAR(o.euler_comp_deg[i], want[i], 2e-3) << k;
    }
  }
  // EstimatorKind::Ekf: no compensation, Psi not run.
  p.kind = EstimatorKind::Ekf;
  AttitudeEstimator est(p);
  SyntheticImu imu;
  for (int k = 0; k < 10; ++k) {
    const Output o = est.step(imu.next());
    EXPECT_EQ(o.euler_comp_deg, o.euler_deg);
  }
}

TEST(CoreEstimator, CompensateEulerWrapsRollAndYaw) {
  const Vec3f out = compensate_euler({179.0f, 10.0f, -179.0f}, {-3.0f, 1.0f, 2.0f}, {0.0f, 0.0f, 0.0f});
  EXPECT_FLOAT_EQ(out[0], -178.0f);
  EXPECT_FLOAT_EQ(out[1], 9.0f);
  EXPECT_FLOAT_EQ(out[2], 179.0f);
}

TEST(CoreEstimator, BadInputRaisesFlagsAndNeverNan) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  EstimatorParams p;
  AttitudeEstimator est(p);
  SyntheticImu imu;
  for (int i = 0; i < 100; ++i) (void)est.step(imu.next());
  struct Bad {
    const char* what;
    void (*spoil)(Sample&);
    std::uint32_t expect;
  };
  static float g_nan, g_inf;
  g_nan = nan;
  g_inf = inf;
  const Bad bads[] = {
      {"nan accel", [](Sample& s) { s.acc_ms2[1] = g_nan; }, kFlagAccRejected},
      {"inf accel", [](Sample& s) { s.acc_ms2[2] = g_inf; }, kFlagAccRejected},
      {"zero accel",
       [](Sample& s) {
         s.acc_ms2 = {0, 0, 0};
       },
       kFlagAccRejected},
      {"nan mag", [](Sample& s) { s.mag_uT[0] = g_nan; }, kFlagMagRejected},
      {"zero mag (dead: no heading)",
       [](Sample& s) {
         s.mag_uT = {0, 0, 0};
       },
       kFlagMagRejected | kFlagNoHeading},
      {"mag parallel to f",
       [](Sample& s) {
         s.mag_uT = {s.acc_ms2[0] * 3, s.acc_ms2[1] * 3, s.acc_ms2[2] * 3};
       },
       kFlagMagRejected},
      {"mag stale", [](Sample& s) { s.mag_fresh = false; }, kFlagMagStale},
      {"nan gyro", [](Sample& s) { s.gyr_rads[0] = g_nan; }, kFlagGyroInvalid},
      {"nan dt", [](Sample& s) { s.dt_s = g_nan; }, kFlagGyroInvalid},
      {"zero dt", [](Sample& s) { s.dt_s = 0; }, kFlagDtClamped},
      {"negative dt", [](Sample& s) { s.dt_s = -0.01f; }, kFlagDtClamped},
      {"gap (a stall: re-initialised)", [](Sample& s) { s.dt_s = 0.5f; }, kFlagDtClamped | kFlagStall},
  };
  for (const Bad& b : bads) {
    Sample s = imu.next();
    b.spoil(s);
    const Quat4 before = est.nav_quaternion();
    const Output o = est.step(s);
    EXPECT_EQ(o.flags & b.expect, b.expect) << b.what;
    EXPECT_EQ(o.flags & ~b.expect, 0u) << b.what << " flags=" << o.flags;
    EXPECT_TRUE(all_finite(o)) << b.what;
    if (b.expect == kFlagAccRejected && s.dt_s > 0) {
      // prediction only: q moved by the gyro
      EXPECT_GT((est.nav_quaternion() - before).norm(), 0.0f) << b.what;
    }
    // a good sample afterwards is fine again
    const Output good = est.step(imu.next());
    EXPECT_EQ(good.flags, 0u) << "after " << b.what;
    EXPECT_TRUE(all_finite(good));
  }
  // Everything bad at once: nothing happens, nothing breaks.
  Sample s = imu.next();
  s.acc_ms2 = {nan, nan, nan};
  s.gyr_rads = {inf, 0, 0};
  s.mag_uT = {nan, 0, 0};
  const Quat4 before = est.nav_quaternion();
  const Output o = est.step(s);
  EXPECT_TRUE(all_finite(o));
  EXPECT_EQ(est.nav_quaternion(), before);
  EXPECT_EQ(o.flags, kFlagAccRejected | kFlagMagRejected | kFlagGyroInvalid);
}

TEST(CoreEstimator, DtGapAboveDtMaxReinitialisesFromTriadAndKeepsTheBias) {
  EstimatorParams p;
  p.kind = EstimatorKind::Ekf;
  AttitudeEstimator a(p), fresh(p);
  const Vec3f seed{0.01f, -0.02f, 0.005f};
  a.seed_gyro_bias(seed);
  fresh.seed_gyro_bias(seed);
  SyntheticImu imu;
  for (int i = 0; i < 50; ++i) (void)a.step(imu.next());
  Sample s = imu.next();
  s.dt_s = 1.0f;  // > dt_max_s: a stall
  const Output o = a.step(s);
  EXPECT_EQ(o.flags, kFlagDtClamped | kFlagStall);
  EXPECT_EQ(a.state_resets(), 0u);  // not a broken state
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(o.gyro_bias_rads[i], seed[i]);
  // the attitude is TRIAD of this sample, as a fresh estimator's first output
  Sample s0 = s;
  s0.dt_s = 0.0f;
  const Output o0 = fresh.step(s0);
  EXPECT_LT(ahrs::test::quat_angle(to_d(o.q), to_d(o0.q)), 1e-6);
  // then it runs on without the flag; a gap of exactly dt_max_s is not a stall
  EXPECT_EQ(a.step(imu.next()).flags, 0u);
  Sample at_max = imu.next();
  at_max.dt_s = p.ekf.dt_max_s;
  EXPECT_EQ(a.step(at_max).flags, 0u);
}

TEST(CoreEstimator, InitWindowAveragesBeforeTriad) {
  EstimatorParams p;
  p.ekf.init_window_s = 0.5f;
  AttitudeEstimator est(p);
  SyntheticParams sp;
  sp.rate_scale = 0.0f;
  sp.gyro_bias_rads = 0.0f;
  SyntheticImu imu(sp);
  int initialising = 0;
  for (int i = 0; i < 400; ++i) {
    const Output o = est.step(imu.next());
    if (o.flags & kFlagInitialising) {
      ++initialising;
      EXPECT_FALSE(est.initialised());
    }
  }
  // 0.5 s at 400 Hz: samples 0..199 wait, sample 200 (or 201: dt summed in float) initialises
  EXPECT_GE(initialising, 200);
  EXPECT_LE(initialising, 201);
  EXPECT_TRUE(est.initialised());
  EXPECT_LT(ahrs::test::quat_angle(est.nav_quaternion().cast<double>(), Eigen::Vector4d(1, 0, 0, 0)), 0.2 * M_PI / 180);
  est.reset();
  EXPECT_FALSE(est.initialised());
  EXPECT_EQ(est.step(imu.next()).flags, static_cast<std::uint32_t>(kFlagInitialising));
}

TEST(CoreEstimator, NoHeapAllocationOver100000Steps) {
  EstimatorParams p;
  p.comp.regulator = Regulator::Running;
  p.comp.kp = {1.0f, 1.0f, 1.0f};
  AttitudeEstimator est(p);
  SyntheticImu imu;
  Sample buf[400];
  for (Sample& s : buf) s = imu.next();
  Eigen::internal::set_is_malloc_allowed(false);
  const ahrs::test::HeapGuard guard;
  float sink = 0;
  for (int i = 0; i < 100000; ++i) {
    Sample s = buf[i % 400];
    if (i % 1000 == 7) s.acc_ms2[0] = std::numeric_limits<float>::quiet_NaN();  // the rejection paths too
    if (i % 1000 == 9) s.mag_fresh = false;
    sink += est.step(s).euler_comp_deg[2];
  }
  const std::size_t n = guard.allocations();
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_EQ(n, 0u);
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(CoreEstimator, HeapGuardWouldSeeAnAllocation) {
  // The counter the previous test relies on does count (so that test can fail).
  const ahrs::test::HeapGuard guard;
  auto* v = new std::vector<int>(100);
  const std::size_t n = guard.allocations();
  delete v;
  EXPECT_GE(n, 1u);
}

TEST(CoreEstimator, EstimatorNamesRoundTrip) {
  for (EstimatorKind k : {EstimatorKind::Ekf, EstimatorKind::EkfComp}) {
    EstimatorKind back = k == EstimatorKind::Ekf ? EstimatorKind::EkfComp : EstimatorKind::Ekf;
    ASSERT_TRUE(parse_estimator_kind(to_string(k), back));
    EXPECT_EQ(back, k);
  }
  EstimatorKind k = EstimatorKind::Ekf;
  EXPECT_FALSE(parse_estimator_kind("EKF", k));
  EXPECT_FALSE(parse_estimator_kind("", k));
  EXPECT_EQ(to_string(EstimatorKind::EkfComp), std::string_view("ekf+comp"));
  EXPECT_EQ(k, EstimatorKind::Ekf);
}

TEST(CoreEstimator, ValidateParams) {
  EstimatorParams p;
  EXPECT_TRUE(validate_params(p).empty()) << validate_params(p).message();
  p.ekf.sigma_g_rads = 0;
  EXPECT_NE(validate_params(p).message().find("sigma_g_rads"), std::string_view::npos);
  p = {};
  p.ekf.kc = -1;
  EXPECT_NE(validate_params(p).message().find("kc"), std::string_view::npos);
  p = {};
  p.comp.kp[1] = NAN;
  EXPECT_NE(validate_params(p).message().find("compensator.kp"), std::string_view::npos);
  p = {};
  p.ekf.init_window_s = -1;
  EXPECT_NE(validate_params(p).message().find("init_window_s"), std::string_view::npos);
}

}  // namespace
