// Calibration fits with known injected errors: the recovered parameters match within stated
// tolerances, and poor data (motion, partial rotation, too few or similar poses) is refused.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Dense>

#include "ahrs/core/calibration_fit.hpp"
#include "ahrs/drivers/synthetic_motion.hpp"

using namespace ahrs::core;

namespace {

Eigen::Vector3d random_direction(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Vector3d v(n(rng), n(rng), n(rng));
  return v.normalized();
}

// A soft-iron distortion with 5-15 % scale and off-diagonal terms (symmetric positive definite).
Eigen::Matrix3d soft_iron() {
  Eigen::Matrix3d a;
  a << 1.12, 0.04, -0.03,  //
      0.04, 0.93, 0.05,    //
      -0.03, 0.05, 1.06;
  return a;
}

std::vector<Vec3d> rotation_points(const Eigen::Matrix3d& a, const Eigen::Vector3d& o, double field, std::size_t n,
                                   double noise, double min_z = -2.0) {
  std::mt19937 rng(7);
  std::normal_distribution<double> e(0.0, noise);
  std::vector<Vec3d> pts;
  while (pts.size() < n) {
    const Eigen::Vector3d d = random_direction(rng);
    if (d.z() < min_z) continue;
    const Eigen::Vector3d raw = a * (field * d) + o + Eigen::Vector3d(e(rng), e(rng), e(rng));
    pts.push_back({raw.x(), raw.y(), raw.z()});
  }
  return pts;
}

}  // namespace

TEST(GyroBiasFit, RecoversTheBiasOfARestPeriod) {
  std::mt19937 rng(3);
  std::normal_distribution<float> g(0.0f, 0.003f), a(0.0f, 0.02f);
  RestAccumulator r;
  for (int i = 0; i < 2000; ++i) r.add({0.010f + g(rng), -0.020f + g(rng), 0.005f + g(rng)}, {a(rng), a(rng), 9.81f + a(rng)});
  const GyroBiasFit f = r.fit();
  ASSERT_TRUE(f.ok) << f.reason;
  EXPECT_NEAR(f.bias_rads[0], 0.010f, 3e-4f);
  EXPECT_NEAR(f.bias_rads[1], -0.020f, 3e-4f);
  EXPECT_NEAR(f.bias_rads[2], 0.005f, 3e-4f);
  EXPECT_NEAR(f.acc_norm_ms2, 9.81, 0.01);
}

TEST(GyroBiasFit, RefusesMotionAndShortPeriods) {
  RestAccumulator moving;
  for (int i = 0; i < 1000; ++i) moving.add({0.3f * std::sin(0.01f * static_cast<float>(i)), 0.0f, 0.0f}, {0, 0, 9.81f});
  const GyroBiasFit f = moving.fit();
  EXPECT_FALSE(f.ok);
  EXPECT_NE(f.reason.find("not at rest"), std::string::npos) << f.reason;
  RestAccumulator shaken;
  for (int i = 0; i < 1000; ++i) shaken.add({0, 0, 0}, {0, 0, 9.81f + ((i % 2) != 0 ? 1.0f : -1.0f)});
  EXPECT_NE(shaken.fit().reason.find("accelerometer"), std::string::npos) << shaken.fit().reason;
  RestAccumulator brief;
  for (int i = 0; i < 50; ++i) brief.add({0, 0, 0}, {0, 0, 9.81f});
  EXPECT_FALSE(brief.fit().ok);
  EXPECT_NE(brief.fit().reason.find("only 50 samples"), std::string::npos) << brief.fit().reason;
}

TEST(MagnetometerFit, RecoversHardAndSoftIronFromAFreeRotation) {
  const Eigen::Matrix3d a = soft_iron();
  const Eigen::Vector3d o(25.0, -15.0, 40.0);
  const auto pts = rotation_points(a, o, 48.0, 3000, 0.3);
  const EllipsoidFit f = fit_magnetometer(pts);
  ASSERT_TRUE(f.ok) << f.reason;
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(f.offset[static_cast<std::size_t>(i)], o[i], 0.3) << i;
  // the symmetric fit of a symmetric distortion is its inverse, scaled to determinant 1
  const double c = std::cbrt(a.determinant());
  const Eigen::Matrix3d expect = a.inverse() * c;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      EXPECT_NEAR(f.matrix[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)], expect(i, j), 5e-3) << i << j;
  EXPECT_NEAR(f.radius, 48.0 * c, 0.3);
  EXPECT_LT(f.residual_rms, 0.6);
  EXPECT_GT(f.coverage, 0.95);
}

TEST(MagnetometerFit, RefusesAPartialRotation) {
  const auto cap = rotation_points(soft_iron(), {25.0, -15.0, 40.0}, 48.0, 2000, 0.3, 0.3);  // the upper third
  const EllipsoidFit f = fit_magnetometer(cap);
  EXPECT_FALSE(f.ok);
  EXPECT_NE(f.reason.find("of the sphere of directions"), std::string::npos) << f.reason;
  EXPECT_LT(f.coverage, 0.5);
  const EllipsoidFit few = fit_magnetometer(rotation_points(soft_iron(), Eigen::Vector3d::Zero(), 48.0, 20, 0.3));
  EXPECT_FALSE(few.ok);
  EXPECT_NE(few.reason.find("only 20"), std::string::npos) << few.reason;
}

TEST(AccelerometerFit, SixPosesGiveOffsetAndScale) {
  const Eigen::Vector3d o(0.2, -0.1, 0.3), d(1.02, 0.98, 1.01);
  std::vector<Vec3d> poses;
  for (int axis = 0; axis < 3; ++axis)
    for (const double s : {1.0, -1.0}) {
      Eigen::Vector3d g = Eigen::Vector3d::Zero();
      g[axis] = s * 9.80665;
      const Eigen::Vector3d raw = d.cwiseProduct(g) + o;
      poses.push_back({raw.x(), raw.y(), raw.z()});
    }
  const EllipsoidFit f = fit_accelerometer(poses);
  ASSERT_TRUE(f.ok) << f.reason;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(f.offset[static_cast<std::size_t>(i)], o[i], 1e-3) << i;
    EXPECT_NEAR(f.matrix[static_cast<std::size_t>(i)][static_cast<std::size_t>(i)], 1.0 / d[i], 1e-4) << i;
  }
  EXPECT_LT(f.residual_rms, 1e-3);
}

TEST(AccelerometerFit, ManyPosesAlsoGiveCrossAxisTerms) {
  Eigen::Matrix3d a;
  a << 1.02, 0.01, -0.015, 0.01, 0.98, 0.02, -0.015, 0.02, 1.01;
  const Eigen::Vector3d o(0.2, -0.1, 0.3);
  std::vector<Vec3d> poses;
  for (const auto& p : rotation_points(a, o, 9.80665, 200, 0.0)) {
    bool far = true;
    for (const auto& q : poses) {
      const Eigen::Vector3d u(p[0] - o[0], p[1] - o[1], p[2] - o[2]), v(q[0] - o[0], q[1] - o[1], q[2] - o[2]);
      far = far && u.normalized().dot(v.normalized()) < std::cos(25.0 * 3.14159265 / 180.0);
    }
    if (far) poses.push_back(p);
  }
  ASSERT_GE(poses.size(), 12u);
  const EllipsoidFit f = fit_accelerometer(poses);
  ASSERT_TRUE(f.ok) << f.reason;
  const Eigen::Matrix3d expect = a.inverse();
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(f.offset[static_cast<std::size_t>(i)], o[i], 1e-3) << i;
    for (int j = 0; j < 3; ++j)
      EXPECT_NEAR(f.matrix[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)], expect(i, j), 1e-4) << i << j;
  }
}

TEST(AccelerometerFit, RefusesPosesThatAreNotDistinctEnough) {
  std::vector<Vec3d> up_only;
  for (int k = 0; k < 8; ++k) {  // 60 deg from up, 45 deg apart in azimuth: distinct, z never down
    const double t = 0.785 * k;
    up_only.push_back({8.5 * std::cos(t), 8.5 * std::sin(t), 4.9});
  }
  const EllipsoidFit f = fit_accelerometer(up_only);
  EXPECT_FALSE(f.ok);
  EXPECT_NE(f.reason.find("never pointed"), std::string::npos) << f.reason;
  const std::vector<Vec3d> same(6, Vec3d{0.0, 0.0, 9.8});
  const EllipsoidFit g = fit_accelerometer(same);
  EXPECT_FALSE(g.ok);
  EXPECT_NE(g.reason.find("1 distinct poses"), std::string::npos) << g.reason;
}

TEST(PoseCollector, FindsEachStillPoseOnceBetweenMotions) {
  PoseCollector c;
  int made = 0;
  const Vec3f dirs[6] = {{9.8f, 0, 0}, {-9.8f, 0, 0}, {0, 9.8f, 0}, {0, -9.8f, 0}, {0, 0, 9.8f}, {0, 0, -9.8f}};
  for (int rep = 0; rep < 2; ++rep)  // the second round repeats the poses: nothing new
    for (const Vec3f& d : dirs) {
      for (int i = 0; i < 400; ++i) made += c.add({0.001f, 0, 0}, d) ? 1 : 0;
      for (int i = 0; i < 100; ++i) made += c.add({1.0f, 0.5f, 0}, {3, 3, 3}) ? 1 : 0;
    }
  made += c.finish() ? 1 : 0;
  EXPECT_EQ(made, 6);
  ASSERT_EQ(c.poses().size(), 6u);
  EXPECT_NEAR(c.poses()[3][1], -9.8, 1e-4);
}

// The simulated sensor learns the same distortions (drivers::SyntheticMotionParams), and a free
// synthetic rotation of 60 s calibrates them back.
TEST(MagnetometerFit, RecoversTheSyntheticSensorsInjectedHardAndSoftIron) {
  ahrs::drivers::SyntheticMotionParams p;
  p.duration_s = 60.0;
  p.hard_iron_uT = {30.0, -20.0, 15.0};
  p.soft_iron = {1.10, 0.05, -0.02, 0.05, 0.92, 0.04, -0.02, 0.04, 1.05};
  ahrs::drivers::SyntheticMotion m(p);
  ahrs::drivers::TruthSample t;
  std::vector<Vec3d> pts;
  while (m.next(t) == ahrs::hal::Status::Ok)
    pts.push_back({static_cast<double>(t.mag_uT[0]), static_cast<double>(t.mag_uT[1]), static_cast<double>(t.mag_uT[2])});
  const EllipsoidFit f = fit_magnetometer(pts);
  ASSERT_TRUE(f.ok) << f.reason;
  Eigen::Matrix3d a;
  a << 1.10, 0.05, -0.02, 0.05, 0.92, 0.04, -0.02, 0.04, 1.05;
  const Eigen::Matrix3d expect = a.inverse() * std::cbrt(a.determinant());
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(f.offset[static_cast<std::size_t>(i)], p.hard_iron_uT[static_cast<std::size_t>(i)], 0.5) << i;
    for (int j = 0; j < 3; ++j)
      EXPECT_NEAR(f.matrix[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)], expect(i, j), 0.01) << i << j;
  }
  EXPECT_NEAR(f.radius, 50.0 * std::cbrt(a.determinant()), 0.5);
}
