// core::MagLearner (the magnetometer calibration learned in place) on generated motion with a known
// field and hard / soft iron: what it learns, what it refuses to learn, its model choice, no heap.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <random>

#include "ahrs/core/mag_learner.hpp"
#include "test_support.hpp"

namespace ahrs::core {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

using M = std::array<std::array<double, 3>, 3>;
M mul(const M& a, const M& b) {
  M r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) r[i][j] += a[i][k] * b[k][j];
  return r;
}
M rx(double a) { return {{{1, 0, 0}, {0, std::cos(a), -std::sin(a)}, {0, std::sin(a), std::cos(a)}}}; }
M ry(double a) { return {{{std::cos(a), 0, std::sin(a)}, {0, 1, 0}, {-std::sin(a), 0, std::cos(a)}}}; }
M rz(double a) { return {{{std::cos(a), -std::sin(a), 0}, {std::sin(a), std::cos(a), 0}, {0, 0, 1}}}; }
// v_sensor = R^T v_earth
std::array<double, 3> to_sensor(const M& r, const std::array<double, 3>& v) {
  std::array<double, 3> o{};
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) o[i] += r[k][i] * v[k];
  return o;
}

struct Motion {
  double heel_deg = 15.0;                     // roll amplitude, 8 s period; pitch a third of it, 11 s
  double turn_s = 80.0;                       // one full yaw turn per this time (0: no turning)
  bool tumble = false;                        // all orientations (an ellipsoid's coverage) instead
  Vec3f hard_iron{};                          // sensor-frame offset [uT]
  M soft{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};  // raw = soft (B_sensor) + hard_iron
  double magnet_on = -1, magnet_off = -1;     // a board magnet (extra offset) in [on, off)
  Vec3f magnet{};
};

// Runs `seconds` of 100 Hz samples through `l` (every sample fresh, the estimator accepting all).
void run(MagLearner& l, const Motion& m, double seconds, double t0 = 0.0, std::uint32_t seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 0.3);
  const std::array<double, 3> field{0.0, 25.0, -43.30127};  // ENU, 50 uT, dip 60 deg
  const double dt = 0.01;
  for (double t = t0; t < t0 + seconds; t += dt) {
    M r = m.tumble ? mul(rz(0.31 * t), mul(rx(0.23 * t + 0.5 * std::sin(0.05 * t)), ry(0.17 * t)))
                   : mul(rz(m.turn_s > 0 ? 2 * kPi * t / m.turn_s : 0.0),
                         mul(rx(m.heel_deg * kDeg * std::sin(2 * kPi * t / 8.0)),
                             ry(m.heel_deg / 3.0 * kDeg * std::sin(2 * kPi * t / 11.0))));
    const std::array<double, 3> b = to_sensor(r, field), g = to_sensor(r, {0.0, 0.0, 9.80665});
    Vec3f mag{}, acc{};
    const bool magnet = t >= m.magnet_on && t < m.magnet_off;
    for (int i = 0; i < 3; ++i) {
      double v = static_cast<double>(m.hard_iron[i] + (magnet ? m.magnet[i] : 0.0f)) + noise(rng);
      for (int k = 0; k < 3; ++k) v += m.soft[i][k] * b[k];
      mag[i] = static_cast<float>(v);
      acc[i] = static_cast<float>(g[i]);
    }
    const Vec3f gyr{0.0f, 0.0f, m.turn_s > 0 ? static_cast<float>(2 * kPi / m.turn_s) : 0.0f};
    l.step(t, static_cast<float>(dt), mag, true, acc, m.tumble ? Vec3f{0.2f, 0.3f, 0.3f} : gyr, 0u);
  }
}

float dist(const Vec3f& a, const Vec3f& b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                   (a[2] - b[2]) * (a[2] - b[2]));
}

std::unique_ptr<MagLearner> make(const Calibration& applied = {}, float field = 0.0f,
                                 MagLearnerParams p = {}) {
  auto l = std::make_unique<MagLearner>();
  EXPECT_STREQ(l->configure(p, applied, field), "");
  return l;
}

TEST(MagLearner, LearnsAHardIronFromBoatMotionWithinHalfAMicrotesla) {
  auto l = make();
  Motion m;
  m.hard_iron = {25.0f, -15.0f, 10.0f};
  run(*l, m, 600.0);
  const MagLearnerStatus& s = l->status();
  EXPECT_EQ(s.accepted, 1u);
  EXPECT_EQ(s.fit.model, MagModel::Sphere)
      << "the boat heels: a sphere, too little coverage for an ellipsoid";
  EXPECT_LT(dist(l->applied_offset(), m.hard_iron), 0.5f)
      << l->applied_offset()[0] << " " << l->applied_offset()[1] << " " << l->applied_offset()[2];
  EXPECT_NEAR(l->applied_field_uT(), 50.0f, 1.0f);
  EXPECT_NEAR(s.fit.dip_deg, 60.0f, 1.0f);
  EXPECT_GE(s.age_s, 0.0f);
  Vec3f off{};
  Mat3f mat{};
  EXPECT_TRUE(l->take_update(off, mat));
  EXPECT_FALSE(l->take_update(off, mat)) << "once per change";
}

TEST(MagLearner, NothingAcceptedBeforeTheStabilityWindow) {
  auto l = make();
  Motion m;
  m.hard_iron = {25.0f, -15.0f, 10.0f};
  run(*l, m, 140.0);  // valid fits from the first turns on, but not stable_s (150 s) of them yet
  EXPECT_EQ(l->status().accepted, 0u);
  EXPECT_EQ(l->status().state, MagLearnState::Candidate);
}

TEST(MagLearner, ABoardMagnetForAMinuteIsNotLearned) {
  auto l = make();
  Motion m;  // no hard iron: the identity is right
  m.magnet_on = 200.0;
  m.magnet_off = 260.0;
  m.magnet = {25.0f, -15.0f, 10.0f};
  run(*l, m, 600.0);
  const MagLearnerStatus& s = l->status();
  EXPECT_EQ(s.accepted, 0u);
  EXPECT_LT(dist(l->applied_offset(), {0.0f, 0.0f, 0.0f}), 1e-6f);
  EXPECT_EQ(s.state, MagLearnState::Consistent) << "the magnet's points aged out: the identity fits again";
}

TEST(MagLearner, AMagnetThatStaysIsLearned) {
  auto l = make();
  Motion m;
  m.magnet_on = 100.0;
  m.magnet_off = 1e9;
  m.magnet = {25.0f, -15.0f, 10.0f};
  run(*l, m, 700.0);
  EXPECT_EQ(l->status().accepted, 1u) << "a permanent change is a new calibration";
  EXPECT_LT(dist(l->applied_offset(), m.magnet), 1.0f);
}

TEST(MagLearner, LevelMotionFitsTheHeadingCircleAndKeepsTheVerticalOffset) {
  Calibration applied;
  applied.mag_offset_uT = {0.0f, 0.0f, 4.0f};  // the vertical offset, from an earlier calibration
  auto l = make(applied);
  Motion m;
  m.heel_deg = 0.0;
  m.hard_iron = {12.0f, -8.0f, 4.0f};
  run(*l, m, 600.0);
  const MagLearnerStatus& s = l->status();
  EXPECT_EQ(s.fit.model, MagModel::Circle);
  EXPECT_LT(s.tilt_deg, 1.0f);
  ASSERT_EQ(s.accepted, 1u);
  EXPECT_NEAR(l->applied_offset()[0], 12.0f, 0.3f);
  EXPECT_NEAR(l->applied_offset()[1], -8.0f, 0.3f);
  EXPECT_NEAR(l->applied_offset()[2], 4.0f, 1e-4f) << "the circle does not move the vertical offset";
}

TEST(MagLearner, FullRotationFitsTheEllipsoid) {
  auto l = make();
  Motion m;
  m.tumble = true;
  m.hard_iron = {-20.0f, 30.0f, 5.0f};
  m.soft = {{{1.1, 0.05, 0.0}, {0.05, 0.95, 0.02}, {0.0, 0.02, 0.96}}};
  run(*l, m, 900.0);
  const MagLearnerStatus& s = l->status();
  EXPECT_EQ(s.fit.model, MagModel::Ellipsoid);
  EXPECT_GE(s.fit.coverage, 0.5f);
  ASSERT_GE(s.accepted, 1u);
  EXPECT_LT(dist(l->applied_offset(), m.hard_iron), 1.0f);
  EXPECT_LT(s.applied.residual_uT, 0.5f) << "the shape corrected: the norm is steady to the noise";
}

TEST(MagLearner, NoHeapWhileStepping) {
  auto l = make();
  Motion m;
  m.hard_iron = {25.0f, -15.0f, 10.0f};
  const test::HeapGuard guard;
  run(*l, m, 400.0);
  EXPECT_EQ(guard.allocations(), 0u);
  EXPECT_EQ(l->status().accepted, 1u) << "the fits ran";
}

TEST(MagLearner, ParametersAndTheAppliedCalibrationAreChecked) {
  MagLearner l;
  MagLearnerParams p;
  p.margin = 0.0f;
  EXPECT_STRNE(l.configure(p, {}, 0.0f), "");
  p = {};
  p.min_points = 5;
  EXPECT_STRNE(l.configure(p, {}, 0.0f), "");
  Calibration c;
  c.mag_matrix = {};
  EXPECT_STRNE(l.configure({}, c, 0.0f), "") << "a singular applied matrix";
  EXPECT_STREQ(l.configure({}, {}, 0.0f), "");
}

TEST(QuadricNormals, DegeneratePointsAreRefusedNotNonFinite) {
  QuadricNormals plane, one;
  for (int i = 0; i < 200; ++i) {
    plane.add({std::cos(i * 0.1), std::sin(i * 0.1), 0.0});
    one.add({0.3, 0.3, 0.3});
  }
  Vec3d uo{};
  Mat3d m{};
  EXPECT_NE(solve_quadric(plane, QuadricModel::Ellipsoid, uo, m), nullptr);
  EXPECT_NE(solve_quadric(one, QuadricModel::Sphere, uo, m), nullptr);
  EXPECT_EQ(solve_quadric(plane, QuadricModel::Circle, uo, m), nullptr) << "a circle is what the plane holds";
  EXPECT_NEAR(m[0][0], 1.0, 1e-9);
}

}  // namespace
}  // namespace ahrs::core
