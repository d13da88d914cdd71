// The frame / rotation module (core/include/ahrs/core/rotation.hpp): round trips quaternion <->
// matrix <-> Euler in float and double, ENU/NED of known attitudes, a 90 degree mount, heading wrap,
// is_rotation's rejections.
#include "ahrs/core/rotation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstddef>
#include <random>

namespace {

using namespace ahrs::core;

constexpr double kPi = 3.14159265358979323846;

template <class T>
Quat<T> random_unit(std::mt19937& rng) {
  std::normal_distribution<T> n(T(0), T(1));
  Quat<T> q{n(rng), n(rng), n(rng), n(rng)};
  EXPECT_TRUE(quat_normalise(q));
  return q;
}

template <class T>
T quat_dist(const Quat<T>& a, const Quat<T>& b) {  // same rotation: |a -+ b| small
  T dp = 0, dm = 0;
  for (std::size_t i = 0; i < 4; ++i) {
    dp += (a[i] - b[i]) * (a[i] - b[i]);
    dm += (a[i] + b[i]) * (a[i] + b[i]);
  }
  return std::sqrt(std::fmin(dp, dm));
}

template <class T>
void expect_vec_near(const Vec3<T>& a, const Vec3<T>& b, double tol) {
  for (std::size_t i = 0; i < 3; ++i)
    EXPECT_NEAR(static_cast<double>(a[i]), static_cast<double>(b[i]), tol) << "component " << i;
}

TEST(Frames, QuatMulConjPositive) {
  const Quatf qz90 = quat_from_euler_zyx_deg({0.0f, 0.0f, 90.0f});
  const Quatf q180 = quat_mul(qz90, qz90);
  EXPECT_LT(quat_dist(q180, Quatf{0.0f, 0.0f, 0.0f, 1.0f}), 1e-6f);
  const Quatf id = quat_mul(qz90, quat_conj(qz90));
  EXPECT_LT(quat_dist(id, Quatf{1.0f, 0.0f, 0.0f, 0.0f}), 1e-7f);
  const Quatf p = quat_positive(Quatf{-0.5f, 0.5f, -0.5f, 0.5f});
  EXPECT_EQ(p[0], 0.5f);
  EXPECT_EQ(p[1], -0.5f);
  const Quatf z = quat_positive(Quatf{-0.0f, 1.0f, 0.0f, 0.0f});  // w = -0 counts as negative
  EXPECT_FALSE(std::signbit(z[0]));
  EXPECT_EQ(z[1], -1.0f);
  Quatf zero{0.0f, 0.0f, 0.0f, 0.0f};
  EXPECT_FALSE(quat_normalise(zero));
}

TEST(Frames, QuatMatrixRoundTrip) {
  std::mt19937 rng(7);
  for (int k = 0; k < 2000; ++k) {
    const Quatf q = random_unit<float>(rng);
    const Mat3f r = matrix_from_quat(q);
    EXPECT_TRUE(is_rotation(r, 1e-5f));
    const Quatf back = quat_from_matrix(r);
    EXPECT_GE(back[0], 0.0f);
    EXPECT_LT(quat_dist(back, q), 2e-6f);
    // rotate() is R v, and the transpose is the inverse rotation
    const Vec3f v{0.3f, -1.2f, 2.0f};
    expect_vec_near(rotate(q, v), mat_vec(r, v), 1e-5);
    expect_vec_near(mat_vec(transpose(r), mat_vec(r, v)), v, 1e-5);
    // R(a (x) b) = R(a) R(b)
    const Quatf b = random_unit<float>(rng);
    const Mat3f ab = mat_mul(r, matrix_from_quat(b));
    const Mat3f rab = matrix_from_quat(quat_mul(q, b));
    for (std::size_t i = 0; i < 3; ++i)
      for (std::size_t j = 0; j < 3; ++j) EXPECT_NEAR(ab[i][j], rab[i][j], 1e-5f);
  }
  // Shepperd near 180 degrees about each axis and a diagonal (the trace branch would divide by ~0)
  for (const Quatd q : {Quatd{0, 1, 0, 0}, Quatd{0, 0, 1, 0}, Quatd{0, 0, 0, 1}, Quatd{1e-9, 0.6, 0.8, 0},
                        Quatd{0, 0.48, 0.6, 0.64}}) {
    Quatd qn = q;
    ASSERT_TRUE(quat_normalise(qn));
    EXPECT_LT(quat_dist(quat_from_matrix(matrix_from_quat(qn)), qn), 1e-12);
  }
}

TEST(Frames, EulerRoundTrip) {
  for (const Vec3d e : {Vec3d{10, 20, 30}, Vec3d{-170, 80, 179}, Vec3d{0.1, -45, -120}, Vec3d{0, 0, 0},
                        Vec3d{179.9, -89.0, 0.5}}) {
    const Vec3d r = euler_zyx_deg(quat_from_euler_zyx_deg(e));
    expect_vec_near(r, e, 1e-9);
    const Vec3f ef{static_cast<float>(e[0]), static_cast<float>(e[1]), static_cast<float>(e[2])};
    expect_vec_near(euler_zyx_deg(quat_from_euler_zyx_deg(ef)), ef, 2e-3);
    // radians and degrees agree; q <-> matrix <-> Euler closes
    const Quatd q = quat_from_euler_zyx_deg(e);
    EXPECT_GE(q[0], 0.0);
    expect_vec_near(euler_zyx_deg(quat_from_matrix(matrix_from_quat(q))), e, 1e-9);
    const Vec3d rad = euler_zyx_rad(q);
    EXPECT_NEAR(rad[2], e[2] * kPi / 180.0, 1e-12);
    EXPECT_LT(quat_dist(quat_from_euler_zyx_rad(rad), q), 1e-15);
  }
  // The ZYX convention: R = Rz(yaw) Ry(pitch) Rx(roll); yaw 90 turns body x to nav y.
  const Vec3f x_nav = rotate(quat_from_euler_zyx_deg({0.0f, 0.0f, 90.0f}), Vec3f{1.0f, 0.0f, 0.0f});
  expect_vec_near(x_nav, Vec3f{0.0f, 1.0f, 0.0f}, 1e-6);
  // pitch +30 tilts body x down toward -z (nose up is negative z in a z-up frame: R31 = -sin(pitch))
  const Vec3f x_p = rotate(quat_from_euler_zyx_deg({0.0f, 30.0f, 0.0f}), Vec3f{1.0f, 0.0f, 0.0f});
  EXPECT_NEAR(x_p[2], -0.5f, 1e-6f);
  // yaw is in (-pi, pi]: atan2's -pi comes back as +pi
  const Vec3d y180 = euler_zyx_deg(Quatd{0.0, 0.0, 0.0, 1.0});
  EXPECT_EQ(y180[2], 180.0);
  const Vec3f y180f = euler_zyx_rad(Quatf{0.0f, -0.0f, 0.0f, -1.0f});
  EXPECT_GT(y180f[2], 3.14f);
}

TEST(Frames, LevelFacingNorthEnuAndNed) {
  // Body x forward = north, y left = west, z up: in ENU that is yaw +90 (x east = yaw 0).
  const Quatf q_enu = quat_from_euler_zyx_deg({0.0f, 0.0f, 90.0f});
  expect_vec_near(rotate(q_enu, Vec3f{1.0f, 0.0f, 0.0f}), Vec3f{0.0f, 1.0f, 0.0f}, 1e-6);  // north
  // The same body relative to NED, with a NED body frame (x forward, y right, z down) it would be
  // yaw 0; with this body frame (z up) it is roll 180, yaw 0.
  const Vec3f e_ned = euler_zyx_deg(ned_from_enu(q_enu));
  EXPECT_NEAR(std::fabs(e_ned[0]), 180.0f, 1e-4f);
  EXPECT_NEAR(e_ned[1], 0.0f, 1e-4f);
  EXPECT_NEAR(e_ned[2], 0.0f, 1e-4f);
  // A NED body (forward, right, down) level facing north: NED identity, ENU yaw 90 with roll 180.
  const Quatf q_b_enu = quat_positive(enu_from_ned(Quatf{1.0f, 0.0f, 0.0f, 0.0f}));
  expect_vec_near(rotate(q_b_enu, Vec3f{1.0f, 0.0f, 0.0f}), Vec3f{0.0f, 1.0f, 0.0f}, 1e-6);   // fwd = north
  expect_vec_near(rotate(q_b_enu, Vec3f{0.0f, 1.0f, 0.0f}), Vec3f{1.0f, 0.0f, 0.0f}, 1e-6);   // right = east
  expect_vec_near(rotate(q_b_enu, Vec3f{0.0f, 0.0f, 1.0f}), Vec3f{0.0f, 0.0f, -1.0f}, 1e-6);  // down
  // facing east in NED: yaw 90; in ENU the forward axis maps to x
  const Quatf east_ned = quat_from_euler_zyx_deg({0.0f, 0.0f, 90.0f});
  expect_vec_near(rotate(enu_from_ned(east_ned), Vec3f{1.0f, 0.0f, 0.0f}), Vec3f{1.0f, 0.0f, 0.0f}, 1e-6);
  // An ENU-aligned sensor seen from NED: roll 180, yaw 90 (metrics' convention).
  const Vec3d e = euler_zyx_deg(enu_to_nav(Quatd{1, 0, 0, 0}, NavFrame::Ned));
  EXPECT_NEAR(std::fabs(e[0]), 180.0, 1e-9);
  EXPECT_NEAR(e[1], 0.0, 1e-9);
  EXPECT_NEAR(e[2], 90.0, 1e-9);
}

TEST(Frames, EnuNedRoundTripsAndMatrix) {
  std::mt19937 rng(11);
  // NED <- ENU as a matrix: (x, y, z) -> (y, x, -z)
  const Mat3d n_from_e{{{0, 1, 0}, {1, 0, 0}, {0, 0, -1}}};
  EXPECT_TRUE(is_rotation(n_from_e, 1e-12));
  for (int k = 0; k < 500; ++k) {
    const Quatd q = random_unit<double>(rng);
    const Quatd qn = ned_from_enu(q);
    // the product form, q_EN* (x) q
    const Quatd ref = quat_mul(quat_conj(Quatd{0, std::sqrt(0.5), std::sqrt(0.5), 0}), q);
    for (std::size_t i = 0; i < 4; ++i) EXPECT_NEAR(qn[i], ref[i], 1e-15);
    const Mat3d r = matrix_from_quat(qn), want = mat_mul(n_from_e, matrix_from_quat(q));
    for (std::size_t i = 0; i < 3; ++i)
      for (std::size_t j = 0; j < 3; ++j) EXPECT_NEAR(r[i][j], want[i][j], 1e-14);
    const Quatd back = enu_from_ned(qn);
    for (std::size_t i = 0; i < 4; ++i) EXPECT_NEAR(back[i], q[i], 1e-15);  // same sign, not -q
    EXPECT_EQ(nav_to_enu(q, NavFrame::Enu), q);
    EXPECT_EQ(enu_to_nav(q, NavFrame::Enu), q);
    EXPECT_EQ(nav_to_enu(q, NavFrame::Ned), enu_from_ned(q));
    EXPECT_EQ(enu_to_nav(q, NavFrame::Ned), ned_from_enu(q));
    const Quatf qf = random_unit<float>(rng);
    const Quatf bf = nav_to_enu(enu_to_nav(qf, NavFrame::Ned), NavFrame::Ned);
    for (std::size_t i = 0; i < 4; ++i) EXPECT_NEAR(bf[i], qf[i], 1e-6f);
  }
}

TEST(Frames, NinetyDegreeMount) {
  // Sensor mounted turned +90 deg about body z: sensor x = body y, sensor y = -body x.
  // v_body = M v_sensor with M the columns of the sensor axes in the body frame.
  const Mat3f m{{{0.0f, -1.0f, 0.0f}, {1.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}};
  ASSERT_TRUE(is_rotation(m, 1e-6f));
  const Quatf q_bs = quat_from_matrix(m);
  const Vec3f e = euler_zyx_deg(q_bs);
  expect_vec_near(e, Vec3f{0.0f, 0.0f, 90.0f}, 1e-4);
  expect_vec_near(mat_vec(m, Vec3f{1.0f, 0.0f, 0.0f}), Vec3f{0.0f, 1.0f, 0.0f}, 0.0);
  // The body attitude from the sensor's: q_nb = q_ns (x) q_bs*; a sensor that reads yaw 90 on this
  // mount means the body faces yaw 0.
  const Quatf q_ns = quat_from_euler_zyx_deg({0.0f, 0.0f, 90.0f});
  const Quatf q_nb = quat_mul(q_ns, quat_conj(q_bs));
  expect_vec_near(euler_zyx_deg(q_nb), Vec3f{0.0f, 0.0f, 0.0f}, 1e-4);
  // a sensor vector rotated into the body frame and then to nav equals the sensor's own rotation
  const Vec3f v_s{0.2f, 0.7f, -0.4f};
  expect_vec_near(rotate(q_nb, mat_vec(m, v_s)), rotate(q_ns, v_s), 1e-6);
  // upside-down mount (180 deg about x): Shepperd's x branch
  const Mat3f flip{{{1.0f, 0.0f, 0.0f}, {0.0f, -1.0f, 0.0f}, {0.0f, 0.0f, -1.0f}}};
  const Quatf qf = quat_from_matrix(flip);
  EXPECT_LT(quat_dist(qf, Quatf{0.0f, 1.0f, 0.0f, 0.0f}), 1e-7f);
}

TEST(Frames, HeadingWrap) {
  const float pi = static_cast<float>(kPi);
  EXPECT_FLOAT_EQ(heading_deg(0.0f), 0.0f);
  EXPECT_NEAR(heading_deg(pi / 2.0f), 90.0f, 1e-4f);
  EXPECT_NEAR(heading_deg(-pi / 2.0f), 270.0f, 1e-4f);
  EXPECT_NEAR(heading_deg(pi), 180.0f, 1e-4f);
  EXPECT_NEAR(heading_deg(-pi), 180.0f, 1e-4f);
  EXPECT_NEAR(heading_deg(3.0f * pi), 180.0f, 1e-3f);
  EXPECT_NEAR(heading_deg(-5.0f * pi / 2.0f), 270.0f, 1e-3f);
  const float tiny = heading_deg(-1e-9f);  // -tiny + 360 rounds to 360: must come back as 0
  EXPECT_GE(tiny, 0.0f);
  EXPECT_LT(tiny, 360.0f);
  for (float y = -20.0f; y < 20.0f; y += 0.01f) {
    const float h = heading_deg(y);
    EXPECT_GE(h, 0.0f);
    EXPECT_LT(h, 360.0f);
  }
  EXPECT_TRUE(std::isnan(heading_deg(std::nanf(""))));
  EXPECT_NEAR(heading_deg(-0.5), 360.0 - 0.5 * 180.0 / kPi, 1e-12);  // double
}

TEST(Frames, IsRotationRejects) {
  const Mat3f id{{{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}};
  EXPECT_TRUE(is_rotation(id, 1e-6f));
  // a reflection: orthonormal, det -1
  EXPECT_FALSE(is_rotation(Mat3f{{{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, -1.0f}}}, 1e-3f));
  EXPECT_FALSE(is_rotation(Mat3f{{{0.0f, 1.0f, 0.0f}, {1.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}}, 1e-3f));
  // scaled, sheared, zero, non-finite
  EXPECT_FALSE(is_rotation(Mat3f{{{1.01f, 0.0f, 0.0f}, {0.0f, 1.01f, 0.0f}, {0.0f, 0.0f, 1.01f}}}, 1e-3f));
  EXPECT_FALSE(is_rotation(Mat3f{{{1.0f, 0.1f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}}, 1e-3f));
  EXPECT_FALSE(is_rotation(Mat3f{}, 1e-3f));
  EXPECT_FALSE(is_rotation(Mat3f{{{std::nanf(""), 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}}, 1e-3f));
  EXPECT_FALSE(is_rotation(Mat3f{{{INFINITY, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}}, 1e-3f));
  // within tolerance
  EXPECT_TRUE(is_rotation(Mat3f{{{1.0f, 1e-5f, 0.0f}, {-1e-5f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}}, 1e-4f));
}

}  // namespace
