// Calibration fits on a real recording with known injected errors: BROAD 02 (a slow rotation over
// most directions, starting at rest) with a hard-iron offset of tens of uT, a soft-iron matrix with
// 5-15 % scale and off-diagonal terms, and a gyro bias added. The fits find what was injected (on
// top of the recording's own small residual errors, measured by fitting the undistorted file).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include <Eigen/Dense>

#include "ahrs/core/calibration_fit.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "test_support.hpp"

using namespace ahrs;

namespace {

const Eigen::Matrix3d kSoftIron = (Eigen::Matrix3d() << 1.12, 0.04, -0.03, 0.04, 0.93, 0.05, -0.03, 0.05, 1.06).finished();
const Eigen::Vector3d kHardIron(30.0, -20.0, 15.0);

std::vector<core::Vec3d> mag_points(const firmware::io::ReplayData& d, bool distort) {
  std::vector<core::Vec3d> pts;
  for (const auto& r : d.rows) {
    if (!r.mag_fresh) continue;
    Eigen::Vector3d m(r.mag_uT[0], r.mag_uT[1], r.mag_uT[2]);
    if (distort) m = kSoftIron * m + kHardIron;
    pts.push_back({m.x(), m.y(), m.z()});
  }
  return pts;
}

}  // namespace

TEST(CalibrationOnBroad, HardAndSoftIronInjectedIntoARealRotationAreRecovered) {
  const std::string f = test::broad_file("02");
  ASSERT_FALSE(f.empty()) << "BROAD 02 not found in " << test::broad_dir();
  firmware::io::ReplayData d;
  std::string err;
  ASSERT_TRUE(firmware::io::read_replay_csv(f, d, err)) << err;
  const core::EllipsoidFit clean = core::fit_magnetometer(mag_points(d, false));
  const core::EllipsoidFit dist = core::fit_magnetometer(mag_points(d, true));
  ASSERT_TRUE(clean.ok) << clean.reason;
  ASSERT_TRUE(dist.ok) << dist.reason;
  // distorted = A m + o and the clean fit is M0 (m - o0): the distorted fit is M0 A^-1 (scaled to det 1)
  // about A o0 + o.
  Eigen::Matrix3d m0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m0(i, j) = clean.matrix[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)];
  const Eigen::Vector3d o0(clean.offset[0], clean.offset[1], clean.offset[2]);
  const Eigen::Vector3d o_expect = kSoftIron * o0 + kHardIron;
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(dist.offset[static_cast<std::size_t>(i)], o_expect[i], 0.5) << i;
  // Compare shapes by what they do: the distorted fit applied to distorted points vs the clean fit
  // on clean points, for the same underlying field (up to a rotation the symmetric fit cannot see).
  Eigen::Matrix3d md;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) md(i, j) = dist.matrix[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)];
  const Eigen::Matrix3d total = md * kSoftIron;  // maps the true field onto the corrected one
  const Eigen::Matrix3d gram = total.transpose() * total / std::pow(total.determinant(), 2.0 / 3.0);
  const Eigen::Matrix3d gram0 = m0.transpose() * m0 / std::pow(m0.determinant(), 2.0 / 3.0);
  EXPECT_LT((gram - gram0).cwiseAbs().maxCoeff(), 0.02) << "the corrected shape is the clean file's";
  EXPECT_LT(dist.residual_rms, 1.5 * clean.residual_rms * std::cbrt(kSoftIron.determinant()) + 0.2);
  EXPECT_GT(dist.coverage, 0.8);
}

TEST(CalibrationOnBroad, AGyroBiasAddedToTheInitialRestIsRecovered) {
  const std::string f = test::broad_file("02");
  ASSERT_FALSE(f.empty()) << "BROAD 02 not found in " << test::broad_dir();
  firmware::io::ReplayData d;
  std::string err;
  ASSERT_TRUE(firmware::io::read_replay_csv(f, d, err)) << err;
  const core::Vec3f add{0.02f, -0.015f, 0.01f};
  core::RestAccumulator clean, biased;
  const double t0 = d.rows.front().t_s;
  for (const auto& r : d.rows) {
    if (r.t_s - t0 > 3.0) break;  // the recording starts at rest
    clean.add(r.gyr_rads, r.acc_ms2);
    biased.add({r.gyr_rads[0] + add[0], r.gyr_rads[1] + add[1], r.gyr_rads[2] + add[2]}, r.acc_ms2);
  }
  const core::GyroBiasFit a = clean.fit(), b = biased.fit();
  ASSERT_TRUE(a.ok) << a.reason;
  ASSERT_TRUE(b.ok) << b.reason;
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(b.bias_rads[i] - a.bias_rads[i], add[i], 1e-5f) << i;
  EXPECT_LT(std::fabs(a.bias_rads[0]), 0.01f) << "the recording's own bias is small";
}
