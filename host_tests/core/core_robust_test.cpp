// RobustEstimator on synthetic stress cases with known truth (issue 9): the simulated chip's motion
// generator (drivers::SyntheticMotion) makes a gyro bias step during motion, a rest, a magnet on the
// board, an external field and sustained linear acceleration; each mechanism of the estimator is
// checked against the truth, and against the same run with that mechanism switched off
// (RobustParams bools). The estimator's default tuning may change: the assertions compare
// mechanism on / off and truth with wide margins, never exact default values. Where a scenario
// needs a parameter to have a definite value (the bias limit, the gyro-only time limit), the test
// sets it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "ahrs/core/estimator_params.hpp"
#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/metrics.hpp"
#include "ahrs/core/robust_estimator.hpp"
#include "ahrs/drivers/synthetic_motion.hpp"

namespace {

using namespace ahrs::core;
using ahrs::drivers::SyntheticMotion;
using ahrs::drivers::SyntheticMotionParams;
using ahrs::drivers::TruthSample;

constexpr double kPi = 3.14159265358979323846;
constexpr double kRad2Deg = 180.0 / kPi;
constexpr double kDeg2Rad = kPi / 180.0;

// One sample of a run: time, BROAD errors [deg], flags, bias estimate and truth [rad/s].
struct Rec {
  double t = 0.0;
  double total_deg = 0.0, heading_deg = 0.0, incl_deg = 0.0;
  std::uint32_t flags = 0;
  std::array<double, 3> bias_est{}, bias_true{};
  float mag_age_s = 0.0f;
};

Sample to_sample(const TruthSample& ts, double rate_hz) {
  Sample s;
  s.dt_s = static_cast<float>(1.0 / rate_hz);
  s.gyr_rads = ts.gyr_rads;
  s.acc_ms2 = ts.acc_ms2;
  s.mag_uT = ts.mag_uT;
  s.mag_fresh = true;
  return s;
}

EstimatorParams robust(const RobustParams& rp = {}) {
  EstimatorParams p;
  p.kind = EstimatorKind::Robust;
  p.robust = rp;
  return p;
}

// Runs the whole source through a RobustEstimator; one Rec per sample. `hook` (optional) sees the
// estimator after each step.
using Hook = std::function<void(const RobustEstimator&, const Rec&)>;
std::vector<Rec> run(const SyntheticMotionParams& sp, const RobustParams& rp, const Hook& hook = {}) {
  EXPECT_TRUE(validate_params(robust(rp)).empty()) << validate_params(robust(rp)).message();
  SyntheticMotion src(sp);
  RobustEstimator est(robust(rp));
  std::vector<Rec> out;
  out.reserve(static_cast<std::size_t>(sp.duration_s * sp.rate_hz) + 2);
  TruthSample ts;
  while (src.next(ts) == ahrs::hal::Status::Ok) {
    const Output o = est.step(to_sample(ts, sp.rate_hz));
    Rec r;
    r.t = static_cast<double>(ts.t_ns) * 1e-9;
    BroadError e;
    if (broad_error(o.q, ts.ref_q, e)) {
      r.total_deg = e.total_rad * kRad2Deg;
      r.heading_deg = e.heading_rad * kRad2Deg;
      r.incl_deg = e.inclination_rad * kRad2Deg;
    } else {
      r.total_deg = r.heading_deg = r.incl_deg = std::numeric_limits<double>::quiet_NaN();
    }
    r.flags = o.flags;
    for (std::size_t i = 0; i < 3; ++i) r.bias_est[i] = static_cast<double>(o.gyro_bias_rads[i]);
    r.bias_true = src.gyro_bias_rads_at(r.t);
    r.mag_age_s = o.mag_age_s;
    if (hook) hook(est, r);
    out.push_back(r);
  }
  return out;
}

// Statistics over [from, to) of a run.
struct Stats {
  double rms_total = 0, rms_heading = 0, rms_incl = 0;
  double max_total = 0, max_heading = 0, max_incl = 0;
  double bias_err_dps = 0;      // |bias estimate - truth| at the end of the window [deg/s]
  double bias_err_max_dps = 0;  // max of it over the window
  double max_mag_age_s = 0;
  std::size_t n = 0;
  std::size_t nonfinite = 0;
  double frac(std::uint32_t flag) const { return n == 0 ? 0.0 : static_cast<double>(count_flag(flag)) / static_cast<double>(n); }
  std::size_t count_flag(std::uint32_t flag) const {
    for (const auto& fc : flag_counts)
      if (fc.first == flag) return fc.second;
    return 0;
  }
  std::vector<std::pair<std::uint32_t, std::size_t>> flag_counts;
};

double norm3(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  const double x = a[0] - b[0], y = a[1] - b[1], z = a[2] - b[2];
  return std::sqrt(x * x + y * y + z * z);
}

Stats stats(const std::vector<Rec>& recs, double from, double to) {
  Stats s;
  double st = 0, sh = 0, si = 0;
  const std::uint32_t flags[] = {kFlagRest, kFlagMagDisturbed, kFlagMagOffset, kFlagInitialising};
  for (auto f : flags) s.flag_counts.emplace_back(f, 0);
  for (const Rec& r : recs) {
    if (r.t < from || r.t >= to) continue;
    ++s.n;
    if (!std::isfinite(r.total_deg)) {
      ++s.nonfinite;
      continue;
    }
    st += r.total_deg * r.total_deg;
    sh += r.heading_deg * r.heading_deg;
    si += r.incl_deg * r.incl_deg;
    s.max_total = std::max(s.max_total, r.total_deg);
    s.max_heading = std::max(s.max_heading, r.heading_deg);
    s.max_incl = std::max(s.max_incl, r.incl_deg);
    s.bias_err_dps = norm3(r.bias_est, r.bias_true) * kRad2Deg;
    s.bias_err_max_dps = std::max(s.bias_err_max_dps, s.bias_err_dps);
    s.max_mag_age_s = std::max(s.max_mag_age_s, static_cast<double>(r.mag_age_s));
    for (auto& fc : s.flag_counts)
      if ((r.flags & fc.first) != 0u) ++fc.second;
  }
  const double n = static_cast<double>(std::max<std::size_t>(s.n - s.nonfinite, 1));
  s.rms_total = std::sqrt(st / n);
  s.rms_heading = std::sqrt(sh / n);
  s.rms_incl = std::sqrt(si / n);
  return s;
}

// The numbers a test saw, in its log and in the XML report.
void report(const std::string& name, const Stats& s) {
  char buf[400];
  std::snprintf(buf, sizeof buf,
                "rms total %.2f heading %.2f incl %.2f | max total %.2f heading %.2f incl %.2f deg | "
                "bias err end %.3f max %.3f deg/s | rest %.2f magdist %.2f magoff %.2f | max mag age %.1f s",
                s.rms_total, s.rms_heading, s.rms_incl, s.max_total, s.max_heading, s.max_incl, s.bias_err_dps,
                s.bias_err_max_dps, s.frac(kFlagRest), s.frac(kFlagMagDisturbed), s.frac(kFlagMagOffset),
                s.max_mag_age_s);
  std::printf("[ numbers  ] %s: %s\n", name.c_str(), buf);
  ::testing::Test::RecordProperty(name, buf);
}

// The common motion: 100 Hz, rotation and translation of the simulated chip (its defaults).
SyntheticMotionParams motion(double duration_s) {
  SyntheticMotionParams sp;
  sp.rate_hz = 100.0;
  sp.duration_s = duration_s;
  sp.seed = 3;
  return sp;
}

// ---------------------------------------------------------------------------------------------
// Gyro bias


TEST(RobustSynthetic, BiasStepDuringMotionIsTracked) {
  SyntheticMotionParams sp = motion(120.0);
  sp.bias_step_at_s = 40.0;
  sp.bias_step_rads = {0.6 * kDeg2Rad, -0.5 * kDeg2Rad, 0.4 * kDeg2Rad};  // |step| 0.88 deg/s
  const double step_dps = std::sqrt(0.36 + 0.25 + 0.16);

  // The design values (firmware/tools/robust_start.toml), which these bounds were set with: the
  // shipped set's in-motion bias update is tuned on BROAD for less noise, and follows a step more
  // slowly (after 40 s: 0.45 deg/s at worst against 0.35 here).
  RobustParams on;
  on.tau_acc_s = 3.0f;
  on.acc_lp_zeta = 0.7071f;
  on.output_lead_s = 0.003f;
  on.rest_gyr_rads = 0.035f;
  on.bias_sigma_rest_rads = 0.0005f;
  on.bias_sigma_motion_rads = 0.002f;
  RobustParams off = on;
  off.bias_motion = false;
  const auto a = run(sp, on);
  const auto b = run(sp, off);

  // no rest anywhere in this run: the motion update is all there is
  const Stats a_all = stats(a, 0.0, 121.0), b_all = stats(b, 0.0, 121.0);
  EXPECT_LT(a_all.frac(kFlagRest), 0.01);
  const Stats a_before = stats(a, 20.0, 40.0), a_just = stats(a, 40.0, 41.0);
  const Stats a_trans = stats(a, 40.0, 80.0), b_trans = stats(b, 40.0, 80.0);
  const Stats a_after = stats(a, 80.0, 121.0), b_after = stats(b, 80.0, 121.0);
  report("on_before_step", a_before);
  report("on_first_second_after_step", a_just);
  report("on_40_80s", a_trans);
  report("on_80_120s", a_after);
  report("bias_motion_off_40_80s", b_trans);
  report("bias_motion_off_80_120s", b_after);

  // just after the step the estimate is off by about the step
  EXPECT_GT(a_just.bias_err_dps, 0.7 * step_dps);
  // 40 s later it has moved most of the way to the new bias, and stays there
  EXPECT_LT(a_after.bias_err_dps, 0.3 * step_dps);
  EXPECT_LT(a_after.bias_err_max_dps, 0.4 * step_dps);
  // without the motion update (and no rest) it cannot: it stays at its start value (0)
  const double true_dps = norm3(b.back().bias_true, {0.0, 0.0, 0.0}) * kRad2Deg;
  EXPECT_NEAR(b_after.bias_err_dps, true_dps, 0.01);
  EXPECT_GT(b_after.bias_err_dps, 3.0 * a_after.bias_err_dps);
  // the attitude stays bounded through the step, and is better than without tracking
  EXPECT_LT(a_trans.max_total, 6.0);
  EXPECT_LT(a_trans.rms_total, 0.7 * b_trans.rms_total);
  EXPECT_LT(a_after.rms_total, 2.0);
  EXPECT_GT(b_after.rms_total, 2.0 * a_after.rms_total);
  EXPECT_EQ(a_all.nonfinite + b_all.nonfinite, 0u);
}

TEST(RobustSynthetic, BiasAtRestConvergesQuickly) {
  SyntheticMotionParams sp = motion(40.0);
  sp.rest_s = 10.0;
  sp.gyro_bias_dps = {0.4f, -0.6f, 0.5f};  // 0.88 deg/s
  const double bias_dps = std::sqrt(0.16 + 0.36 + 0.25);

  RobustParams on;
  RobustParams off;
  off.bias_rest = false;
  const auto a = run(sp, on);
  const auto b = run(sp, off);
  const Stats a_rest = stats(a, 5.0, 10.0), b_rest = stats(b, 5.0, 10.0);
  const Stats a_early = stats(a, 0.0, 1.0), a_move = stats(a, 12.0, 40.0);
  double t_conv = -1.0;  // from when on the estimate stays within 10 % of |bias| (during the rest)
  for (const Rec& r : a)
    if (r.t < 10.0) {
      const bool in = norm3(r.bias_est, r.bias_true) * kRad2Deg < 0.1 * bias_dps;
      if (!in) t_conv = -1.0;
      else if (t_conv < 0.0) t_conv = r.t;
    }
  report("on_rest_5_10s", a_rest);
  report("bias_rest_off_rest_5_10s", b_rest);
  report("on_motion_12_40s", a_move);
  ::testing::Test::RecordProperty("t_within_10pct_s", std::to_string(t_conv));
  std::printf("[ numbers  ] bias within 10 %% of the truth from t = %.2f s of a 10 s rest\n", t_conv);

  // the rest detector: on during the rest (after its minimum time), off in motion
  EXPECT_GT(a_rest.frac(kFlagRest), 0.95);
  EXPECT_LT(a_early.frac(kFlagRest), 0.5);
  EXPECT_LT(a_move.frac(kFlagRest), 0.02);
  // quickly within 10 %, and within 5 % of |bias| at the end of the rest
  EXPECT_GE(t_conv, 0.0);
  EXPECT_LT(t_conv, 8.0);
  EXPECT_LT(a_rest.bias_err_dps, 0.05 * bias_dps);
  // without the rest update it has learned nothing during the rest
  EXPECT_GT(b_rest.bias_err_dps, 0.9 * bias_dps);
  // at rest the attitude holds, better than with the unknown bias
  EXPECT_LT(a_rest.max_total, 2.5);
  EXPECT_LT(a_rest.rms_total, 0.5 * b_rest.rms_total);
}

// ---------------------------------------------------------------------------------------------
// Magnetometer

TEST(RobustSynthetic, MagnetOnTheBoardIsGatedAndHeadingHolds) {
  SyntheticMotionParams sp = motion(100.0);
  sp.magnet_offset_uT = {25.0, -20.0, 30.0};  // |offset| 44 uT next to a 50 uT field
  sp.magnet_on_s = 50.0;
  sp.magnet_off_s = 80.0;
  SyntheticMotionParams clean = sp;
  clean.magnet_offset_uT = {0.0, 0.0, 0.0};
  RobustParams on;
  RobustParams nogate;
  nogate.mag_gating = false;
  RobustParams full = nogate;  // the field corrects the whole attitude
  full.heading_only = false;
  const auto a = run(sp, on);
  const auto b = run(sp, nogate);
  const auto c = run(sp, full);
  const auto z = run(clean, on);
  const Stats a_before = stats(a, 20.0, 50.0), a_on = stats(a, 50.0, 80.0), a_after = stats(a, 85.0, 101.0);
  const Stats b_on = stats(b, 50.0, 80.0);
  const Stats c_before = stats(c, 20.0, 50.0), c_on = stats(c, 50.0, 80.0);
  const Stats z_on = stats(z, 50.0, 80.0);
  report("gating_before", a_before);
  report("gating_magnet", a_on);
  report("gating_after", a_after);
  report("nogating_magnet", b_on);
  report("nogating_whole_attitude_before", c_before);
  report("nogating_whole_attitude_magnet", c_on);
  report("no_magnet_same_window", z_on);

  // the disturbance is seen while the magnet is there, not before or after
  EXPECT_LT(a_before.frac(kFlagMagDisturbed), 0.02);
  EXPECT_GT(a_on.frac(kFlagMagDisturbed), 0.8);
  EXPECT_LT(a_after.frac(kFlagMagDisturbed), 0.02);
  // the heading holds with gating (a few degrees), and is far off without
  EXPECT_LT(a_on.max_heading, 5.0);
  EXPECT_LT(a_on.rms_heading, 3.0);
  EXPECT_LT(a_after.max_heading, 5.0);
  EXPECT_GT(b_on.max_heading, 20.0);
  EXPECT_GT(b_on.rms_heading, 4.0 * a_on.rms_heading);
  // heading only: the disturbed field does not tilt the attitude, gated or not (the inclination
  // is what it is without any magnet)
  EXPECT_LT(a_on.rms_incl, z_on.rms_incl + 0.3);
  EXPECT_LT(b_on.rms_incl, z_on.rms_incl + 0.3);
  EXPECT_LT(b_on.max_incl, 2.0);
  // ... whereas with the whole field direction correcting the attitude it does
  EXPECT_GT(c_on.rms_incl, 2.0 * b_on.rms_incl);
  EXPECT_GT(c_on.max_incl, 2.0 * b_on.max_incl);
}

// A magnet on the board for two minutes, longer than gyro-only dead reckoning holds the heading:
// the sensor-frame offset is estimated (against the truth), the offset-corrected field steers the
// heading (kFlagMagOffset), and the heading is better than without the offset tracking.
TEST(RobustSynthetic, MagnetOffsetIsTrackedAndSteersTheHeading) {
  SyntheticMotionParams sp = motion(160.0);
  sp.magnet_offset_uT = {25.0, -20.0, 30.0};
  sp.magnet_on_s = 30.0;
  sp.magnet_off_s = 150.0;
  RobustParams on;
  RobustParams off = on;
  off.mag_offset = false;
  Vec3f off_est{};
  const auto a = run(sp, on, [&](const RobustEstimator& e, const Rec& r) {
    if (r.t < 149.0) off_est = e.mag_offset_uT();
  });
  const auto b = run(sp, off);
  const Stats a_on = stats(a, 30.0, 150.0), b_on = stats(b, 30.0, 150.0);
  const Stats a_late = stats(a, 90.0, 150.0), b_late = stats(b, 90.0, 150.0), a_after = stats(a, 155.0, 161.0);
  report("offset_tracking_magnet", a_on);
  report("offset_tracking_magnet_90_150s", a_late);
  report("offset_tracking_after", a_after);
  report("no_offset_tracking_magnet", b_on);
  report("no_offset_tracking_magnet_90_150s", b_late);
  const double ex = static_cast<double>(off_est[0]) - 25.0, ey = static_cast<double>(off_est[1]) + 20.0,
               ez = static_cast<double>(off_est[2]) - 30.0;
  const double oerr = std::sqrt(ex * ex + ey * ey + ez * ez);
  std::printf("[ numbers  ] offset estimate at 149 s: %.1f %.1f %.1f uT (truth 25 -20 30, error %.2f uT)\n",
              static_cast<double>(off_est[0]), static_cast<double>(off_est[1]), static_cast<double>(off_est[2]), oerr);

  EXPECT_LT(oerr, 5.0);
  EXPECT_GT(a_on.frac(kFlagMagOffset), 0.25);
  EXPECT_EQ(b_on.count_flag(kFlagMagOffset), 0u);
  EXPECT_LT(a_on.max_heading, 6.0);
  EXPECT_LT(a_after.max_heading, 5.0);
  EXPECT_GT(b_on.rms_heading, 1.5 * a_on.rms_heading);
  EXPECT_GT(b_on.max_heading, 1.5 * a_on.max_heading);
  // heading only: the inclination is unaffected either way
  EXPECT_LT(a_on.max_incl, 2.5);
}

// A weak magnet on the board (issue 23): a sensor-frame offset of 6.9 uT next to a 50 uT field,
// attached for 60 s of the combined motion and removed again. Its field stays inside the norm/dip
// gate most of the time, so it is not rejected; without the in-gate offset tracking
// (mag_offset_gate = false) the heading follows the wobbling field. With it, the offset is tracked
// while the sensor turns and the corrected field steers the heading (kFlagMagOffset); after the
// magnet is removed the correction stops.
TEST(RobustSynthetic, WeakMagnetInsideTheGateIsTracked) {
  SyntheticMotionParams sp = motion(150.0);
  sp.magnet_offset_uT = {4.0, -4.0, 4.0};
  sp.magnet_on_s = 40.0;
  sp.magnet_off_s = 100.0;
  SyntheticMotionParams clean = sp;
  clean.magnet_offset_uT = {0.0, 0.0, 0.0};
  RobustParams on;
  RobustParams off = on;
  off.mag_offset_gate = false;
  Vec3f off_est{};
  const auto a = run(sp, on, [&](const RobustEstimator& e, const Rec& r) {
    if (r.t < 99.0) off_est = e.mag_offset_uT();
  });
  const auto b = run(sp, off);
  const auto z = run(clean, on);
  const Stats a_on = stats(a, 40.0, 110.0), b_on = stats(b, 40.0, 110.0), z_on = stats(z, 40.0, 110.0);
  const Stats a_before = stats(a, 10.0, 40.0), a_after = stats(a, 115.0, 151.0);
  // from 25 s after the magnet came: the offset found (about 5 s) and the heading back (tau_mag_s)
  const Stats a_late = stats(a, 65.0, 100.0), b_late = stats(b, 65.0, 100.0), z_late = stats(z, 65.0, 100.0);
  report("weak_magnet_in_gate_tracking", a_on);
  report("weak_magnet_in_gate_tracking_65_100s", a_late);
  report("weak_magnet_no_in_gate_tracking_65_100s", b_late);
  report("weak_magnet_no_in_gate_tracking", b_on);
  report("weak_magnet_none_same_window", z_on);
  report("weak_magnet_after", a_after);
  const double ex = static_cast<double>(off_est[0]) - 4.0, ey = static_cast<double>(off_est[1]) + 4.0,
               ez = static_cast<double>(off_est[2]) - 4.0;
  const double oerr = std::sqrt(ex * ex + ey * ey + ez * ez);
  std::printf("[ numbers  ] weak offset estimate at 99 s: %.1f %.1f %.1f uT (truth 4 -4 4, error %.2f uT)\n",
              static_cast<double>(off_est[0]), static_cast<double>(off_est[1]),
              static_cast<double>(off_est[2]), oerr);

  EXPECT_LT(oerr, 2.5);
  // mostly inside the gate: it is not the rejection that handles it
  EXPECT_LT(a_on.frac(kFlagMagDisturbed), 0.3);
  EXPECT_GT(a_on.frac(kFlagMagOffset), 0.4);
  EXPECT_EQ(b_on.count_flag(kFlagMagOffset), 0u);
  // without a magnet the tracker may see an apparent offset of a few uT (the attitude error times
  // the 50 uT field) and correct with it: it must not make the heading worse
  const Stats zoff_on = stats(run(clean, off), 40.0, 110.0);
  report("weak_magnet_none_no_in_gate_tracking", zoff_on);
  EXPECT_LT(z_on.rms_heading, zoff_on.rms_heading + 0.3);
  EXPECT_LT(a_before.rms_heading, stats(b, 10.0, 40.0).rms_heading + 0.3);
  EXPECT_LT(a_after.frac(kFlagMagOffset), 0.1);
  // the first seconds of the magnet are not told apart (the heading follows the field by up to
  // about 8 deg before the offset is found); after that the heading comes back to what it is
  // without the magnet, while without the in-gate tracking it stays several degrees off
  EXPECT_GT(b_on.rms_heading, 1.4 * a_on.rms_heading);
  EXPECT_GT(b_late.rms_heading, 3.0 * a_late.rms_heading);
  EXPECT_LT(a_late.rms_heading, z_late.rms_heading + 1.0);
  EXPECT_LT(a_late.max_heading, 4.0);
}

// A field disturbance fixed in the earth frame (a magnet next to the path), shorter than the
// new-field acceptance time: gated, heading held; without gating it turns the heading.
TEST(RobustSynthetic, ExternalFieldDisturbanceIsGated) {
  SyntheticMotionParams sp = motion(70.0);
  sp.ext_field_uT = {20.0, 5.0, 10.0};
  sp.ext_field_on_s = 40.0;
  sp.ext_field_off_s = 55.0;
  RobustParams on;
  on.mag_new_field_s = 1000.0;  // accepting a steady new field is not what this test is about
  on.mag_reject_max_s = 1000.0;
  RobustParams off = on;
  off.mag_gating = false;
  const auto a = run(sp, on);
  const auto b = run(sp, off);
  const Stats a_on = stats(a, 40.0, 55.0), b_on = stats(b, 40.0, 55.0), a_after = stats(a, 58.0, 71.0);
  report("gating_ext_field", a_on);
  report("gating_after_ext_field", a_after);
  report("nogating_ext_field", b_on);
  EXPECT_GT(a_on.frac(kFlagMagDisturbed), 0.8);
  EXPECT_LT(a_on.max_heading, 5.0);
  EXPECT_LT(a_after.max_heading, 5.0);
  EXPECT_GT(b_on.max_heading, 15.0);
  EXPECT_GT(b_on.rms_heading, 4.0 * a_on.rms_heading);
}

// ---------------------------------------------------------------------------------------------
// Linear acceleration

TEST(RobustSynthetic, SustainedLinearAccelerationIsRejected) {
  SyntheticMotionParams sp = motion(110.0);
  sp.lin_acc_ms2 = 4.0;  // 0.41 g turning at 0.5 Hz: 22 deg of apparent tilt if taken as gravity
  sp.lin_acc_freq_hz = 0.5;
  sp.lin_acc_on_s = 30.0;
  sp.lin_acc_off_s = 110.0;
  SyntheticMotionParams quiet = sp;
  quiet.lin_acc_ms2 = 0.0;
  RobustParams on;
  RobustParams off;
  off.acc_lowpass = false;
  RobustParams fast;
  fast.tau_acc_s = 0.3f;
  const auto a = run(sp, on);
  const auto b = run(sp, off);
  const auto f = run(sp, fast);
  const auto a0 = run(quiet, on);
  const auto b0 = run(quiet, off);
  const Stats a_acc = stats(a, 40.0, 111.0), b_acc = stats(b, 40.0, 111.0), f_acc = stats(f, 40.0, 111.0);
  const Stats a_quiet = stats(a0, 40.0, 111.0), b_quiet = stats(b0, 40.0, 111.0);
  report("lowpass_lin_acc", a_acc);
  report("lowpass_no_lin_acc", a_quiet);
  report("acc_lowpass_off_lin_acc", b_acc);
  report("acc_lowpass_off_no_lin_acc", b_quiet);
  report("tau_acc_0.3s_lin_acc", f_acc);
  // with the low-pass the acceleration costs (almost) nothing
  EXPECT_LT(a_acc.rms_incl, a_quiet.rms_incl + 0.3);
  EXPECT_LT(a_acc.max_incl, a_quiet.max_incl + 1.0);
  EXPECT_LT(a_acc.max_incl, 3.0);
  // without the second stage it costs degrees; with a short time constant the tilt follows it
  EXPECT_GT(b_acc.rms_incl, b_quiet.rms_incl + 1.0);
  EXPECT_GT(b_acc.rms_incl, 2.0 * a_acc.rms_incl);
  EXPECT_GT(f_acc.rms_incl, 4.0 * a_acc.rms_incl);
}

// ---------------------------------------------------------------------------------------------
// Bias bookkeeping and bad input

TEST(RobustSynthetic, ReinitialiseKeepsTheBiasAndSeedSetsIt) {
  SyntheticMotionParams sp = motion(30.0);
  sp.moving = false;  // flat rest: the bias is learned
  sp.gyro_bias_dps = {0.4f, -0.6f, 0.5f};
  SyntheticMotion src(sp);
  RobustEstimator est(robust());
  TruthSample ts;
  while (src.next(ts) == ahrs::hal::Status::Ok) (void)est.step(to_sample(ts, sp.rate_hz));
  const Vec3f learned = est.gyro_bias();
  const std::array<double, 3> truth = src.gyro_bias_rads_at(0.0);
  for (std::size_t i = 0; i < 3; ++i)
    EXPECT_NEAR(static_cast<double>(learned[i]), truth[i], 0.05 * kDeg2Rad) << "axis " << i;

  est.reinitialise();
  EXPECT_FALSE(est.initialised());
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(est.gyro_bias()[i], learned[i]);
  src.restart();
  ASSERT_EQ(src.next(ts), ahrs::hal::Status::Ok);
  const Output o = est.step(to_sample(ts, sp.rate_hz));
  EXPECT_TRUE(est.initialised());
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(o.gyro_bias_rads[i], learned[i]);

  // reset() forgets it
  est.reset();
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(est.gyro_bias()[i], 0.0f);

  // seed_gyro_bias() and RobustParams::bias_seed_rads set it; the next output subtracts it
  const Vec3f seed{0.01f, -0.02f, 0.005f};
  est.seed_gyro_bias(seed);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(est.gyro_bias()[i], seed[i]);
  src.restart();
  ASSERT_EQ(src.next(ts), ahrs::hal::Status::Ok);
  const Output o2 = est.step(to_sample(ts, sp.rate_hz));
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(o2.gyro_bias_rads[i], seed[i]);
  RobustParams rp;
  rp.bias_seed_rads = seed;
  RobustEstimator seeded(robust(rp));
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(seeded.gyro_bias()[i], seed[i]);

  // the same through AnyEstimator (what the loop holds)
  AnyEstimator any(robust());
  any.seed_gyro_bias(seed);
  any.reinitialise();
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(any.gyro_bias()[i], seed[i]);
}

TEST(RobustSynthetic, BiasIsClippedToTheLimit) {
  RobustParams rp;
  rp.bias_limit_rads = 0.02f;  // 1.15 deg/s
  // The rest detector compares the low-passed gyro itself with rest_gyr_rads, so a rest with a
  // gyro bias above that threshold is no rest: raise it above the bias of this test.
  rp.rest_gyr_rads = 0.1f;
  RobustEstimator est(robust(rp));
  est.seed_gyro_bias({0.5f, -0.5f, 0.01f});
  EXPECT_EQ(est.gyro_bias()[0], 0.02f);
  EXPECT_EQ(est.gyro_bias()[1], -0.02f);
  EXPECT_EQ(est.gyro_bias()[2], 0.01f);
  est.seed_gyro_bias({std::numeric_limits<float>::quiet_NaN(), 0.0f, 0.0f});
  for (float b : est.gyro_bias()) EXPECT_EQ(b, 0.0f);

  // a true bias beyond the limit, at rest: the estimate goes to the limit and no further
  SyntheticMotionParams sp = motion(20.0);
  sp.moving = false;
  sp.gyro_bias_dps = {3.0f, -3.0f, 0.5f};  // 0.052, -0.052, 0.0087 rad/s
  SyntheticMotion src(sp);
  est.reset();
  TruthSample ts;
  float worst = 0.0f;
  std::size_t rest = 0;
  while (src.next(ts) == ahrs::hal::Status::Ok) {
    const Output o = est.step(to_sample(ts, sp.rate_hz));
    for (float b : o.gyro_bias_rads) worst = std::max(worst, std::fabs(b));
    rest += (o.flags & kFlagRest) != 0u;
  }
  EXPECT_GT(rest, 1000u);  // of 2000 samples
  EXPECT_LE(worst, 0.02f);
  const Vec3f b = est.gyro_bias();
  EXPECT_FLOAT_EQ(b[0], 0.02f);
  EXPECT_FLOAT_EQ(b[1], -0.02f);
  EXPECT_NEAR(static_cast<double>(b[2]), 0.5 * kDeg2Rad, 0.05 * kDeg2Rad);
}

TEST(RobustSynthetic, NonFiniteInputGivesFlagsNotNaN) {
  constexpr float nan = std::numeric_limits<float>::quiet_NaN();
  constexpr float inf = std::numeric_limits<float>::infinity();
  const SyntheticMotionParams sp = motion(30.0);

  // before initialisation: an unusable accelerometer cannot initialise
  RobustEstimator est(robust());
  Sample bad;
  bad.dt_s = 0.01f;
  bad.acc_ms2 = {nan, 0.0f, 9.8f};
  bad.mag_uT = {20.0f, 0.0f, -40.0f};
  Output o = est.step(bad);
  EXPECT_NE(o.flags & kFlagInitialising, 0u);
  EXPECT_NE(o.flags & kFlagAccRejected, 0u);
  EXPECT_FALSE(est.initialised());

  // bad values in 5 of every 50 samples over the first 10 s, then clean data; the same run clean
  SyntheticMotion src(sp), ref_src(sp);
  RobustEstimator ref(robust());
  TruthSample ts, rs;
  int k = 0;
  std::size_t gyro_flags = 0, acc_flags = 0, mag_flags = 0, dt_flags = 0, nonfinite = 0, injected = 0;
  Rms err, ref_err;
  double worst_bad_phase = 0.0, ref_worst_bad_phase = 0.0;
  while (src.next(ts) == ahrs::hal::Status::Ok && ref_src.next(rs) == ahrs::hal::Status::Ok) {
    Sample s = to_sample(ts, sp.rate_hz);
    const double t = static_cast<double>(ts.t_ns) * 1e-9;
    const int phase = t < 10.0 ? k % 50 : -1;
    switch (phase) {
      case 10: s.gyr_rads[1] = nan; break;
      case 20: s.acc_ms2[2] = inf; break;
      case 30: s.mag_uT[0] = nan; break;
      case 40: s.dt_s = nan; break;
      case 45:
        s.gyr_rads = {inf, -inf, nan};
        s.acc_ms2 = {nan, nan, nan};
        s.mag_uT = {inf, inf, inf};
        s.dt_s = -inf;
        break;
      default: break;
    }
    o = est.step(s);
    const Output ro = ref.step(to_sample(rs, sp.rate_hz));
    if (phase == 10) ++injected;
    gyro_flags += phase == 10 && (o.flags & kFlagGyroInvalid) != 0u;
    acc_flags += phase == 20 && (o.flags & kFlagAccRejected) != 0u;
    mag_flags += phase == 30 && (o.flags & kFlagMagRejected) != 0u;
    dt_flags += phase == 40 && (o.flags & kFlagDtClamped) != 0u;
    if (phase == 45) {
      const std::uint32_t all = kFlagGyroInvalid | kFlagAccRejected | kFlagMagRejected | kFlagDtClamped;
      EXPECT_EQ(o.flags & all, all) << "sample " << k;
    }
    bool finite = true;
    for (float v : o.q) finite = finite && std::isfinite(v);
    for (float v : o.euler_deg) finite = finite && std::isfinite(v);
    for (float v : o.gyro_bias_rads) finite = finite && std::isfinite(v);
    finite = finite && std::isfinite(o.mag_age_s);
    nonfinite += !finite;
    BroadError e, re;
    if (t > 5.0 && t < 10.0 && broad_error(o.q, ts.ref_q, e) && broad_error(ro.q, rs.ref_q, re)) {
      worst_bad_phase = std::max(worst_bad_phase, e.total_rad * kRad2Deg);
      ref_worst_bad_phase = std::max(ref_worst_bad_phase, re.total_rad * kRad2Deg);
    }
    if (t >= 25.0 && broad_error(o.q, ts.ref_q, e) && broad_error(ro.q, rs.ref_q, re)) {
      err.add(e.total_rad * kRad2Deg);
      ref_err.add(re.total_rad * kRad2Deg);
    }
    ++k;
  }
  std::printf("[ numbers  ] worst total error 5-10 s with bad samples %.2f deg (clean run %.2f); 25-30 s rms %.2f "
              "(clean run %.2f deg)\n",
              worst_bad_phase, ref_worst_bad_phase, err.value(), ref_err.value());
  EXPECT_EQ(nonfinite, 0u);
  EXPECT_EQ(injected, 20u);
  EXPECT_EQ(gyro_flags, injected);
  EXPECT_EQ(acc_flags, injected);
  EXPECT_EQ(mag_flags, injected);
  EXPECT_EQ(dt_flags, injected);
  for (float b : est.gyro_bias()) EXPECT_TRUE(std::isfinite(b));
  // the bad samples were skipped, not absorbed: once they stop the estimate is as good as clean
  EXPECT_LT(err.value(), ref_err.value() + 1.0);
}

}  // namespace
