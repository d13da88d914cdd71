// BROAD's metric and the paper's Euler RMSE: known cases, frames, and a cross-check against the
// independent scorer ../shared/tools/broad_score.py (python3 + numpy).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/metrics.hpp"
#include "ahrs/firmware/tools/evaluation.hpp"
#include "ahrs/firmware/io/csv_writers.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "test_support.hpp"

using namespace ahrs::core;
using namespace ahrs::firmware::tools;
using namespace ahrs::firmware::io;

namespace {
constexpr double kPi = 3.14159265358979323846;

Quatd mul(const Quatd& a, const Quatd& b) {
  return {a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3], a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
          a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1], a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]};
}
Quatd axis_angle(double x, double y, double z, double deg) {
  const double n = std::sqrt(x * x + y * y + z * z), h = 0.5 * deg * kPi / 180.0;
  return {std::cos(h), std::sin(h) * x / n, std::sin(h) * y / n, std::sin(h) * z / n};
}
Quatf f(const Quatd& q) {
  return {static_cast<float>(q[0]), static_cast<float>(q[1]), static_cast<float>(q[2]), static_cast<float>(q[3])};
}
double deg(double rad) { return rad * 180.0 / kPi; }

std::string python() {
  return std::filesystem::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
}
// The scorer next to the BROAD data (<broad>/../../tools), else the one beside the source tree.
std::string scorer() {
  const std::string near_data = ahrs::test::broad_dir() + "/../../tools/broad_score.py";
  return std::filesystem::exists(near_data) ? near_data : std::string(AHRS_TOOLS_BROAD_SCORE);
}

// Runs broad_score.py and returns its JSON line.
std::string run_scorer(const std::string& replay, const std::string& est) {
  const std::string cmd = python() + " " + scorer() + " " + replay + " " + est + " 2>&1";
  std::FILE* p = popen(cmd.c_str(), "r");
  if (p == nullptr) return {};
  std::string out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  pclose(p);
  return out;
}
double json_number(const std::string& js, const std::string& key) {
  const std::size_t k = js.find("\"" + key + "\":");
  if (k == std::string::npos) return std::nan("");
  return std::strtod(js.c_str() + k + key.size() + 3, nullptr);
}
std::string tmp(const std::string& n) {
  return (std::filesystem::temp_directory_path() / ("ahrs_metrics_" + std::to_string(::getpid()) + "_" + n)).string();
}
}  // namespace

TEST(BroadMetric, KnownHeadingAndTiltErrors) {
  const Quatd ref = mul(axis_angle(0.3, -0.2, 0.9, 73.0), axis_angle(1, 0, 0, 20.0));
  BroadError e;
  // Error about the earth's vertical: pure heading.
  ASSERT_TRUE(broad_error(f(mul(axis_angle(0, 0, 1, 10.0), ref)), f(ref), e));
  EXPECT_NEAR(deg(e.total_rad), 10.0, 1e-4);
  EXPECT_NEAR(deg(e.heading_rad), 10.0, 1e-4);
  EXPECT_NEAR(deg(e.inclination_rad), 0.0, 2e-3);
  // Error about a horizontal earth axis: pure inclination.
  ASSERT_TRUE(broad_error(f(mul(axis_angle(1, 1, 0, 5.0), ref)), f(ref), e));
  EXPECT_NEAR(deg(e.total_rad), 5.0, 1e-4);
  EXPECT_NEAR(deg(e.heading_rad), 0.0, 2e-3);
  EXPECT_NEAR(deg(e.inclination_rad), 5.0, 1e-4);
  // Sign of the quaternion does not matter; non-finite input is refused.
  const Quatd neg{-ref[0], -ref[1], -ref[2], -ref[3]};
  ASSERT_TRUE(broad_error(f(neg), f(ref), e));
  EXPECT_NEAR(e.total_rad, 0.0, 1e-3);
  EXPECT_FALSE(broad_error({NAN, 0, 0, 0}, f(ref), e));
  EXPECT_FALSE(broad_error({0, 0, 0, 0}, f(ref), e));
}

TEST(EulerMetric, WrapAndRoundTrip) {
  EXPECT_DOUBLE_EQ(wrap_deg(190.0), -170.0);
  EXPECT_DOUBLE_EQ(wrap_deg(-180.0), 180.0);
  EXPECT_DOUBLE_EQ(wrap_deg(180.0), 180.0);
  EXPECT_DOUBLE_EQ(wrap_deg(-190.0), 170.0);
  EXPECT_DOUBLE_EQ(wrap_deg(720.5), 0.5);
  for (const Vec3d e : {Vec3d{10, 20, 30}, Vec3d{-170, 80, 179}, Vec3d{0.1, -45, -120}}) {
    const Vec3d r = euler_zyx_deg(quat_from_euler_zyx_deg(e));
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(r[static_cast<std::size_t>(i)], e[static_cast<std::size_t>(i)], 1e-9);
  }
}

TEST(EulerMetric, NedEnuConversion) {
  // A sensor aligned with ENU, seen from NED: x -> east = NED y, z up = -NED z (roll 180, yaw 90).
  const Quatd q_ned = enu_to_nav({1, 0, 0, 0}, NavFrame::Ned);
  const Vec3d e = euler_zyx_deg(q_ned);
  EXPECT_NEAR(std::fabs(e[0]), 180.0, 1e-9);
  EXPECT_NEAR(e[1], 0.0, 1e-9);
  EXPECT_NEAR(e[2], 90.0, 1e-9);
  const Quatd back = nav_to_enu(q_ned, NavFrame::Ned);
  EXPECT_NEAR(std::fabs(back[0]), 1.0, 1e-12);
  // An estimate whose NED Euler angles equal those of the reference has zero Euler error.
  const Quatd ref = axis_angle(0.2, 0.5, -0.7, 40.0);
  const Vec3d en = euler_zyx_deg(enu_to_nav(ref, NavFrame::Ned));
  Vec3d err{};
  ASSERT_TRUE(euler_error_deg({static_cast<float>(en[0]), static_cast<float>(en[1]), static_cast<float>(en[2])}, f(ref),
                              NavFrame::Ned, err));
  for (double v : err) EXPECT_NEAR(v, 0.0, 1e-4);
  // And its quaternion made from the Euler angles is the reference in ENU.
  BroadError be;
  ASSERT_TRUE(broad_error(enu_quat_from_euler_deg({static_cast<float>(en[0]), static_cast<float>(en[1]),
                                                   static_cast<float>(en[2])},
                                                  NavFrame::Ned),
                          f(ref), be));
  EXPECT_NEAR(deg(be.total_rad), 0.0, 1e-3);
}

// metrics.hpp's double names are rotation.hpp's templates (one code): bit for bit, and a braced list
// still means double where metrics.hpp is included.
TEST(EulerMetric, DoubleNamesAreTheFramesModule) {
  const Quatd q = axis_angle(0.3, -0.4, 0.8, 123.0);
  for (NavFrame fr : {NavFrame::Enu, NavFrame::Ned}) {
    EXPECT_EQ(nav_to_enu(q, fr), nav_to_enu<double>(q, fr));
    EXPECT_EQ(enu_to_nav(q, fr), enu_to_nav<double>(q, fr));
  }
  EXPECT_EQ(euler_zyx_deg(q), euler_zyx_deg<double>(q));
  const Vec3d e{12.5, -33.0, 171.0};
  EXPECT_EQ(quat_from_euler_zyx_deg(e), quat_from_euler_zyx_deg<double>(e));
  const Quatd braced = enu_to_nav({1, 0, 0, 0}, NavFrame::Ned);
  EXPECT_EQ(braced, ned_from_enu(Quatd{1, 0, 0, 0}));
  // enu_quat_from_euler_deg: the double chain, w >= 0, then float
  const Vec3f ef{10.0f, -20.0f, 130.0f};
  const Quatf qf = enu_quat_from_euler_deg(ef, NavFrame::Ned);
  const Quatd qd = quat_positive(enu_from_ned(quat_from_euler_zyx_deg(Vec3d{10.0, -20.0, 130.0})));
  for (std::size_t i = 0; i < 4; ++i) EXPECT_EQ(qf[i], static_cast<float>(qd[i]));
  EXPECT_GE(qf[0], 0.0f);
}

TEST(BroadMetric, MatchesBroadScorePyOnSyntheticData) {
  ASSERT_TRUE(std::filesystem::exists(scorer())) << scorer();
  // Random references (some nan), random moving mask, estimates = reference rotated by up to 30 deg.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const std::string rp = tmp("syn_replay.csv"), ep = tmp("syn_est.csv");
  ReplayCsvWriter rw;
  EstimateCsvWriter ew;
  std::string err;
  ASSERT_TRUE(rw.open(rp, true, err)) << err;
  ASSERT_TRUE(ew.open(ep, err)) << err;
  ASSERT_TRUE(rw.metadata("rate_hz", "100"));
  AccuracyMetric m;
  for (int k = 0; k < 3000; ++k) {
    Quatd ref = axis_angle(u(rng), u(rng), u(rng), 180.0 * u(rng));
    const Quatd est = mul(axis_angle(u(rng), u(rng), u(rng), 30.0 * u(rng)), ref);
    ReplayRow row;
    row.t_s = 0.01 * k;
    row.acc_ms2 = {0.0f, 0.0f, 9.81f};
    row.mag_uT = {0.0f, 20.0f, -40.0f};
    row.moving = (k % 5 != 0) ? 1 : 0;
    row.ref_q = (k % 97 == 3) ? Quatf{NAN, NAN, NAN, NAN} : f(ref);
    ASSERT_TRUE(rw.write_row(row));
    Output o;
    o.q = f(est);
    const Vec3d e = euler_zyx_deg(est);
    o.euler_deg = o.euler_comp_deg = {static_cast<float>(e[0]), static_cast<float>(e[1]), static_cast<float>(e[2])};
    ASSERT_TRUE(ew.write_row(row.t_s, o));
    m.add(o.q, o.euler_deg, row.ref_q, row.moving == 1, NavFrame::Enu);
  }
  ASSERT_TRUE(rw.close());
  ASSERT_TRUE(ew.close());
  const std::string js = run_scorer(rp, ep);
  ASSERT_NE(js.find("total_rmse_deg"), std::string::npos) << js;
  const BroadRmse b = m.broad();
  EXPECT_NEAR(b.total_deg, json_number(js, "total_rmse_deg"), 1e-4) << js;
  EXPECT_NEAR(b.heading_deg, json_number(js, "heading_rmse_deg"), 1e-4) << js;
  EXPECT_NEAR(b.inclination_deg, json_number(js, "inclination_rmse_deg"), 1e-4) << js;
  EXPECT_EQ(static_cast<double>(b.n), json_number(js, "n_scored")) << js;
  EXPECT_GT(b.total_deg, 5.0);  // not trivially zero
  std::filesystem::remove(rp);
  std::filesystem::remove(ep);
}

TEST(BroadMetric, MatchesBroadScorePyOnTheEstimatorOverBroad07) {
  const std::string src = ahrs::test::broad_file("07");
  ASSERT_FALSE(src.empty()) << "BROAD file 07 not found in " << ahrs::test::broad_dir();
  ReplayData d;
  std::string err;
  ReadOptions ro;
  ro.max_rows = 12000;  // 42 s: rest and the first 15 s of movement
  ASSERT_TRUE(read_replay_csv(src, d, err, ro)) << err;
  const std::string rp = tmp("07_replay.csv"), ep = tmp("07_est.csv");
  ReplayCsvWriter rw;
  ASSERT_TRUE(rw.open(rp, true, err)) << err;
  char rate[64];
  std::snprintf(rate, sizeof rate, "%.17g", d.rate_hz);
  ASSERT_TRUE(rw.metadata("rate_hz", rate));
  for (const auto& r : d.rows) ASSERT_TRUE(rw.write_row(r));
  ASSERT_TRUE(rw.close());
  EstimateCsvWriter ew;
  ASSERT_TRUE(ew.open(ep, err)) << err;
  RunOptions opt;
  opt.estimates = &ew;
  RunResult res;
  EstimatorParams p;
  p.kind = EstimatorKind::Ekf;
  ASSERT_TRUE(run_estimator(d, p, opt, res, err)) << err;
  ASSERT_TRUE(ew.close());
  const std::string js = run_scorer(rp, ep);
  ASSERT_NE(js.find("total_rmse_deg"), std::string::npos) << js;
  const BroadRmse b = res.raw.broad();
  EXPECT_GT(b.n, 2000u);
  EXPECT_NEAR(b.total_deg, json_number(js, "total_rmse_deg"), 1e-4) << js;
  EXPECT_NEAR(b.heading_deg, json_number(js, "heading_rmse_deg"), 1e-4) << js;
  EXPECT_NEAR(b.inclination_deg, json_number(js, "inclination_rmse_deg"), 1e-4) << js;
  std::filesystem::remove(rp);
  std::filesystem::remove(ep);
}
