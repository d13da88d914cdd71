// Property tests of the quaternion / EKF building blocks (core/include/ahrs/core/rotation_eigen.hpp) and
// of TRIAD (METHOD.md sections 0-4, 6).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/rotation.hpp"
#include "ahrs/core/rotation_eigen.hpp"
#include "reference_ekf.hpp"

namespace {

using namespace ahrs::core;

Quat4 random_unit_quat(std::mt19937& rng) {
  std::normal_distribution<float> n(0.0f, 1.0f);
  Quat4 q(n(rng), n(rng), n(rng), n(rng));
  return q / q.norm();
}

// Rotation by angle about a unit axis.
Quat4 axis_angle(const V3& axis, double angle) {
  const V3 u = axis.normalized();
  const double s = std::sin(angle / 2);
  return Quat4(static_cast<float>(std::cos(angle / 2)), static_cast<float>(s * double(u[0])),
               static_cast<float>(s * double(u[1])), static_cast<float>(s * double(u[2])));
}

double angle_between(const Quat4& a, const Quat4& b) {
  return ahrs::test::quat_angle(a.cast<double>().normalized(), b.cast<double>().normalized());
}

TEST(CoreMath, ShepperdRoundTripIncludingNear180Degrees) {
  std::mt19937 rng(7);
  for (int i = 0; i < 2000; ++i) {
    Quat4 q = random_unit_quat(rng);
    if (i % 4 == 1) q = axis_angle(random_unit_quat(rng).tail<3>(), M_PI - 1e-6 * i);  // near 180 deg
    if (i % 4 == 2) q = axis_angle(random_unit_quat(rng).tail<3>(), M_PI);             // exactly 180 deg
    const Quat4 back = quat_from_dcm(dcm_from_quat(q));
    ASSERT_GE(back[0], 0.0f);
    ASSERT_NEAR(back.norm(), 1.0f, 1e-6f);
    ASSERT_LT(angle_between(back, q), 2e-3 * M_PI / 180.0) << "i=" << i;  // < 0.002 deg
  }
  // The 180-degree rotations about the axes, exactly.
  const Quat4 axes[3] = {Quat4(0, 1, 0, 0), Quat4(0, 0, 1, 0), Quat4(0, 0, 0, 1)};
  for (const Quat4& q : axes) EXPECT_LT((quat_from_dcm(dcm_from_quat(q)) - q).norm(), 1e-7f);
}

TEST(CoreMath, TriadRecoversKnownOrientations) {
  std::mt19937 rng(11);
  for (NavFrame frame : {NavFrame::Enu, NavFrame::Ned}) {
    const bool ned = frame == NavFrame::Ned;
    const V3 up = ned ? V3(0, 0, -1) : V3(0, 0, 1);
    const V3 north = ned ? V3(1, 0, 0) : V3(0, 1, 0);
    // Earth field with a dip: north and downward parts.
    const V3 m_n = 20.0f * north - 40.0f * up;
    for (int i = 0; i < 1000; ++i) {
      Quat4 q = random_unit_quat(rng);
      if (i % 3 == 0) q = axis_angle(random_unit_quat(rng).tail<3>(), M_PI - 1e-5 * i);
      const M3 cnb = dcm_from_quat(q).transpose();
      const V3 f = 9.81f * (cnb * up);
      const V3 m = cnb * m_n;
      Quat4 est;
      ASSERT_TRUE(triad(f, m, up, north, est));
      if (q[0] < 0) q = -q;
      ASSERT_LT(angle_between(est, q), 5e-3 * M_PI / 180.0) << "i=" << i << " ned=" << ned;
    }
  }
}

TEST(CoreMath, TriadZUpFlatSensorInNedIsRoll180) {
  // A z-up sensor lying flat with x to magnetic north: f reads +g on z, the field points north and
  // down (down = -z of the sensor). In NED this is roll = 180 deg: q = [0, 1, 0, 0] exactly.
  Quat4 q;
  ASSERT_TRUE(triad(V3(0, 0, 9.81f), V3(20, 0, -40), V3(0, 0, -1), V3(1, 0, 0), q));
  EXPECT_NEAR(q[0], 0.0f, 1e-7f);
  EXPECT_NEAR(q[1], 1.0f, 1e-7f);
  EXPECT_NEAR(q[2], 0.0f, 1e-7f);
  EXPECT_NEAR(q[3], 0.0f, 1e-7f);
  // And in ENU the same sensor (x north, z up) is a yaw of +90 deg: q = [cos45, 0, 0, sin45].
  ASSERT_TRUE(triad(V3(0, 0, 9.81f), V3(20, 0, -40), V3(0, 0, 1), V3(0, 1, 0), q));
  EXPECT_NEAR(q[0], std::sqrt(0.5f), 1e-6f);
  EXPECT_NEAR(q[3], std::sqrt(0.5f), 1e-6f);
}

TEST(CoreMath, TriadRejectsDegenerateInput) {
  Quat4 q(1, 0, 0, 0);
  EXPECT_FALSE(triad(V3(0, 0, 0), V3(1, 0, 0), V3(0, 0, 1), V3(0, 1, 0), q));        // zero f
  EXPECT_FALSE(triad(V3(0, 0, 9.8f), V3(0, 0, 30), V3(0, 0, 1), V3(0, 1, 0), q));    // m parallel to f
  EXPECT_FALSE(triad(V3(NAN, 0, 9.8f), V3(1, 0, 0), V3(0, 0, 1), V3(0, 1, 0), q));   // non-finite
  EXPECT_EQ(q, Quat4(1, 0, 0, 0));
}

TEST(CoreMath, JacobianMatchesFiniteDifferences) {
  std::mt19937 rng(3);
  const V3 rs[4] = {V3(0, 0, 1), V3(0, 1, 0), V3(0, 0, -1), V3(1, 0, 0)};
  for (int i = 0; i < 500; ++i) {
    const Quat4 qf = random_unit_quat(rng);
    const Eigen::Vector4d q = qf.cast<double>();
    for (const V3& r : rs) {
      const Eigen::Matrix<float, 3, 4> j = nav_vector_jacobian(qf, r);
      // h(q) = C_n^b(q) r written out as a homogeneous quadratic (no unit-norm assumption), in double.
      auto h = [&](const Eigen::Vector4d& x) {
        return Eigen::Vector3d(ahrs::test::ReferenceEkf::dcm(x).transpose() * r.cast<double>());
      };
      for (int k = 0; k < 4; ++k) {
        Eigen::Vector4d d = Eigen::Vector4d::Zero();
        d[k] = 1e-6;
        const Eigen::Vector3d fd = (h(q + d) - h(q - d)) / 2e-6;
        for (int row = 0; row < 3; ++row) ASSERT_NEAR(j(row, k), fd[row], 2e-5) << "i=" << i << " k=" << k;
      }
      // h itself, and h = (1/2) J q (homogeneous quadratic).
      const V3 hv = predict_nav_vector(qf, r);
      EXPECT_LT((hv.cast<double>() - h(q)).norm(), 1e-6);
      EXPECT_LT((0.5f * j * qf - hv).norm(), 1e-6f);
    }
  }
}

TEST(CoreMath, JacobianIsTwiceEq9InNed) {
  const Quat4 q = Quat4(0.3f, -0.5f, 0.7f, 0.2f).normalized();
  const float q1 = q[0], q2 = q[1], q3 = q[2], q4 = q[3];
  Eigen::Matrix<float, 6, 4> h9;
  h9 << q3, -q4, q1, -q2, -q2, -q1, -q4, -q3, -q1, q2, q3, -q4, q1, q2, -q3, -q4, -q4, q3, q2, -q1, q3, q4, q1,
      q2;
  Eigen::Matrix<float, 6, 4> j;
  j << nav_vector_jacobian(q, V3(0, 0, -1)), nav_vector_jacobian(q, V3(1, 0, 0));
  EXPECT_LT((j - 2.0f * h9).cwiseAbs().maxCoeff(), 1e-6f);
}

TEST(CoreMath, TransitionIsNormPreservingAndExact) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-8.0f, 8.0f);
  for (int i = 0; i < 1000; ++i) {
    const V3 w(u(rng), u(rng), u(rng));
    const float dt = (i % 2) ? 0.0025f : 0.05f;
    const M4 f = transition_matrix(w, dt);
    EXPECT_LT((f.transpose() * f - M4::Identity()).cwiseAbs().maxCoeff(), 2e-6f);
    // F q = q (x) exp(w dt / 2): the exact rotation for a constant rate.
    const Quat4 q = random_unit_quat(rng);
    const double ang = w.cast<double>().norm() * double(dt);
    const Quat4 dq = axis_angle(w, ang);
    const Quat4 ref = quat_mul(q, dq);
    EXPECT_LT((f * q - ref).norm(), 2e-6f) << "i=" << i;
  }
  // Zero rate: identity.
  EXPECT_EQ(transition_matrix(V3::Zero(), 0.01f), M4::Identity());
}

TEST(CoreMath, CosSincSeriesMatchesLibm) {
  for (double a = 0.0; a < 0.6; a += 1e-4) {
    float c = 0, s = 0;
    cos_sinc(static_cast<float>(a), c, s);
    const double af = static_cast<float>(a);
    ASSERT_NEAR(c, std::cos(af), 1.5e-7) << a;
    ASSERT_NEAR(s, af == 0 ? 1.0 : std::sin(af) / af, 1.5e-7) << a;
  }
}

TEST(CoreMath, XiStructure) {
  std::mt19937 rng(9);
  for (int i = 0; i < 100; ++i) {
    const Quat4 q = random_unit_quat(rng);
    const Eigen::Matrix<float, 4, 3> xi = xi_matrix(q);
    EXPECT_LT((xi.transpose() * q).norm(), 1e-6f);
    EXPECT_LT((xi * xi.transpose() - xi_xi_t(q)).cwiseAbs().maxCoeff(), 1e-6f);
    const V3 v(0.3f, -0.2f, 0.9f);
    EXPECT_LT((xi * v - quat_mul(q, Quat4(0, v[0], v[1], v[2]))).norm(), 1e-6f);
  }
}

TEST(CoreMath, Atan2ViaAtanMatchesAtan2) {
  std::mt19937 rng(13);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  double worst = 0;
  for (int i = 0; i < 200000; ++i) {
    float y = u(rng), x = u(rng);
    if (i % 10 == 0) x = 0.0f;
    if (i % 10 == 1) y = 0.0f;
    if (i % 10 == 2) x = 1e-30f * x;
    const double ref = std::atan2(static_cast<double>(y), static_cast<double>(x));
    const double got = atan2_via_atan(y, x);
    double err = std::abs(got - ref);
    if (err > M_PI) err = std::abs(err - 2 * M_PI);  // +-pi on the negative x axis
    worst = std::max(worst, err);
  }
  EXPECT_LT(worst, 4e-7);  // a few float ulps of pi
  EXPECT_EQ(atan2_via_atan(0.0f, 0.0f), 0.0f);
  EXPECT_FLOAT_EQ(atan2_via_atan(0.0f, -1.0f), static_cast<float>(M_PI));
  EXPECT_TRUE(std::isnan(atan2_via_atan(NAN, 1.0f)));
}

// The polynomial atan2 of the per-sample path (alpha, Euler angles) against the double atan2, over
// the whole plane: random points (also tiny and huge magnitudes), the unit circle at every
// 1e-6 rad, and the axes, diagonals and octant edges (tan(pi/8)) with their neighbouring floats.
// atan2_fast4 must give bit-identical results to atan2_fast lane by lane.
double atan2_err(float got, float y, float x) {
  double e = std::abs(static_cast<double>(got) - std::atan2(static_cast<double>(y), static_cast<double>(x)));
  return e > M_PI ? std::abs(e - 2 * M_PI) : e;  // +-pi on the negative x axis
}
TEST(CoreMath, Atan2FastMatchesAtan2OverTheWholePlane) {
  std::vector<std::pair<float, float>> pts;  // (y, x)
  std::mt19937 rng(29);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int i = 0; i < 2000000; ++i) {
    const float scale = (i % 3 == 0) ? 1e-20f : ((i % 3 == 1) ? 1.0f : 1e20f);
    pts.emplace_back(u(rng) * scale, u(rng) * scale);
  }
  for (int i = 0; i <= 6283186; ++i) {
    const double a = -M_PI + 1e-6 * i;
    pts.emplace_back(static_cast<float>(std::sin(a)), static_cast<float>(std::cos(a)));
  }
  const float t8 = 0.414213562373095f;
  for (float base : {0.0f, 1.0f, t8, 1.0f / t8})
    for (float sy : {1.0f, -1.0f})
      for (float sx : {1.0f, -1.0f})
        for (int k = -3; k <= 3; ++k) {
          float yv = base;
          for (int j = 0; j < std::abs(k); ++j) yv = std::nextafter(yv, k > 0 ? 2.0f : -2.0f);
          pts.emplace_back(sy * yv, sx * 1.0f);
          pts.emplace_back(sy * 1.0f, sx * yv);
        }
  for (float a : {0.0f, -0.0f, 1.0f, -1.0f, 1e-30f, -1e-30f})
    for (float b : {0.0f, -0.0f, 1.0f, -1.0f, 1e-30f, -1e-30f}) pts.emplace_back(a, b);
  double worst = 0, worst4 = 0;
  std::size_t mismatch = 0;
  for (std::size_t i = 0; i + 4 <= pts.size(); i += 4) {
    const v4::f4 y4{pts[i].first, pts[i + 1].first, pts[i + 2].first, pts[i + 3].first};
    const v4::f4 x4{pts[i].second, pts[i + 1].second, pts[i + 2].second, pts[i + 3].second};
    const v4::f4 r4 = v4::atan2_fast4(y4, x4);
    for (std::size_t j = 0; j < 4; ++j) {
      const auto [y, x] = pts[i + j];
      if (y == 0.0f && x == 0.0f) continue;  // checked below
      const float r = atan2_fast(y, x);
      worst = std::max(worst, atan2_err(r, y, x));
      worst4 = std::max(worst4, atan2_err(r4[j], y, x));
      if (r4[j] != r) ++mismatch;
      ASSERT_LE(std::abs(r), static_cast<float>(M_PI)) << y << " " << x;
    }
  }
  EXPECT_LT(worst, 3e-7);
  EXPECT_LT(worst4, 3e-7);
  EXPECT_EQ(mismatch, 0u);
  EXPECT_EQ(atan2_fast(0.0f, 0.0f), 0.0f);
  EXPECT_EQ(atan2_fast(-0.0f, 0.0f), 0.0f);
  EXPECT_FLOAT_EQ(atan2_fast(0.0f, -1.0f), static_cast<float>(M_PI));
  EXPECT_FLOAT_EQ(atan2_fast(-0.0f, -1.0f), static_cast<float>(M_PI));
  EXPECT_FLOAT_EQ(atan2_fast(1.0f, 0.0f), static_cast<float>(M_PI / 2));
  EXPECT_FLOAT_EQ(atan2_fast(-1.0f, -0.0f), static_cast<float>(-M_PI / 2));
  EXPECT_TRUE(std::isnan(atan2_fast(NAN, 1.0f)));
  EXPECT_TRUE(std::isnan(atan2_fast(1.0f, NAN)));
  const v4::f4 z4 = v4::atan2_fast4(v4::f4{0.0f, -0.0f, 0.0f, -0.0f}, v4::f4{0.0f, 0.0f, -1.0f, -1.0f});
  EXPECT_EQ(z4[0], 0.0f);
  EXPECT_EQ(z4[1], 0.0f);
  EXPECT_FLOAT_EQ(z4[2], static_cast<float>(M_PI));
  EXPECT_FLOAT_EQ(z4[3], static_cast<float>(M_PI));
}

TEST(CoreMath, WrapDeg) {
  EXPECT_FLOAT_EQ(wrap_deg(180.0f), 180.0f);
  EXPECT_FLOAT_EQ(wrap_deg(-180.0f), 180.0f);
  EXPECT_FLOAT_EQ(wrap_deg(190.0f), -170.0f);
  EXPECT_FLOAT_EQ(wrap_deg(-190.0f), 170.0f);
  EXPECT_FLOAT_EQ(wrap_deg(725.0f), 5.0f);
  EXPECT_FLOAT_EQ(wrap_deg(-0.5f), -0.5f);
}

TEST(CoreMath, EulerZyxMatchesDefinition) {
  // q from roll/pitch/yaw, C = Rz Ry Rx, back to the angles.
  for (double roll : {-170.0, -30.0, 0.0, 45.0, 179.0})
    for (double pitch : {-80.0, -10.0, 0.0, 60.0})
      for (double yaw : {-179.0, -90.0, 0.0, 135.0}) {
        const double r = roll * M_PI / 180, p = pitch * M_PI / 180, y = yaw * M_PI / 180;
        const Quat4 q = quat_mul(quat_mul(axis_angle(V3(0, 0, 1), y), axis_angle(V3(0, 1, 0), p)),
                                 axis_angle(V3(1, 0, 0), r));
        const V3 e = euler_zyx(q) * kRadToDeg;
        EXPECT_NEAR(e[0], roll, 2e-3);
        EXPECT_NEAR(e[1], pitch, 2e-3);
        EXPECT_NEAR(e[2], yaw, 2e-3);
      }
}

}  // namespace

// The EKF kernel reads Sample through v4::load_sample: the wide-load path (fields adjacent) and the
// element-wise path (any layout) give the same vectors, so Sample's field order is no contract.
namespace {
TEST(Vec4, LoadSampleByNameMatchesWideLoads) {
  using namespace ahrs::core;
  Sample s;
  s.dt_s = 0.0025f;
  s.gyr_rads = {0.1f, -0.2f, 0.3f};
  s.acc_ms2 = {1.0f, -2.0f, 9.81f};
  s.mag_uT = {20.0f, -5.0f, -40.0f};
  const v4::SampleVectors a = v4::load_sample(s), b = v4::load_sample_by_element(s);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(a.dw[i], b.dw[i]) << i;
    EXPECT_EQ(a.f[i], b.f[i]) << i;
    EXPECT_EQ(a.m[i], b.m[i]) << i;
    EXPECT_EQ(a.zero_if_finite[i], 0.0f) << i;
    EXPECT_EQ(b.zero_if_finite[i], 0.0f) << i;
  }
  EXPECT_EQ(a.dw[0], s.dt_s);
  EXPECT_EQ(a.f[3], s.acc_ms2[2]);
  EXPECT_EQ(a.m[0], 0.0f);
  EXPECT_EQ(a.m[1], s.mag_uT[0]);
  for (float* bad : {&s.dt_s, &s.gyr_rads[2], &s.acc_ms2[0], &s.mag_uT[2]}) {
    const float keep = *bad;
    *bad = std::numeric_limits<float>::infinity();
    const v4::SampleVectors x = v4::load_sample(s), y = v4::load_sample_by_element(s);
    float sx = 0.0f, sy = 0.0f;
    for (int i = 0; i < 4; ++i) {
      sx += x.zero_if_finite[i];
      sy += y.zero_if_finite[i];
    }
    EXPECT_TRUE(std::isnan(sx));
    EXPECT_TRUE(std::isnan(sy));
    *bad = keep;
  }
}
}  // namespace
