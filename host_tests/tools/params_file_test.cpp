// Params files (TOML): round trip, the built-in defaults, errors with file:line:column.
#include <gtest/gtest.h>

#include <string>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/estimator_params.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/tools/report.hpp"

using namespace ahrs::firmware::io;
using ahrs::core::EstimatorParams;

namespace {
std::string error_of(const std::string& text) {
  EstimatorParams p;
  std::string err;
  EXPECT_FALSE(parse_params_text("p.toml", text, p, err)) << "accepted:\n" << text;
  return err;
}
}  // namespace

TEST(ParamsFile, RoundTripIsExact) {
  EstimatorParams p;
  p.kind = ahrs::core::EstimatorKind::Ekf;
  p.ekf.sigma_g_rads = 0.0123456789f;
  p.ekf.kc = 7.5e-7f;
  p.ekf.c_mag = 42.4264069f;
  p.ekf.frame = ahrs::core::NavFrame::Ned;
  p.ekf.vertical = ahrs::core::Vertical::Predicted;
  p.ekf.init_window_s = 0.5f;
  p.comp.kp = {-0.16f, 1e-3f, 0.487f};
  p.comp.ki = {0.0122f, -0.0143f, 0.026f};
  p.comp.eps_deg = {0.578f, 1.58f, -4.14f};
  p.comp.psi0_deg = {1.0f, 2.0f, 3.0f};
  p.comp.regulator = ahrs::core::Regulator::Running;
  const std::string text = format_params(p, "a comment\nsecond line");
  EXPECT_EQ(text.rfind("# a comment\n# second line\n", 0), 0u) << text;
  EstimatorParams q;
  std::string err;
  ASSERT_TRUE(parse_params_text("p.toml", text, q, err)) << err << "\n" << text;
  EXPECT_EQ(q.kind, p.kind);
  EXPECT_EQ(q.ekf.sigma_g_rads, p.ekf.sigma_g_rads);
  EXPECT_EQ(q.ekf.kc, p.ekf.kc);
  EXPECT_EQ(q.ekf.c_mag, p.ekf.c_mag);
  EXPECT_EQ(q.ekf.frame, p.ekf.frame);
  EXPECT_EQ(q.ekf.vertical, p.ekf.vertical);
  EXPECT_EQ(q.ekf.init_window_s, p.ekf.init_window_s);
  EXPECT_EQ(q.comp.kp, p.comp.kp);
  EXPECT_EQ(q.comp.ki, p.comp.ki);
  EXPECT_EQ(q.comp.eps_deg, p.comp.eps_deg);
  EXPECT_EQ(q.comp.psi0_deg, p.comp.psi0_deg);
  EXPECT_EQ(q.comp.regulator, p.comp.regulator);
}

TEST(ParamsFile, AbsentKeysKeepDefaultsIntegersAccepted) {
  EstimatorParams q;
  std::string err;
  ASSERT_TRUE(parse_params_text("p.toml", "[ekf]\nc_mag = 20\n", q, err)) << err;
  EXPECT_EQ(q.ekf.c_mag, 20.0f);
  EXPECT_EQ(q.ekf.kc, EstimatorParams{}.ekf.kc);
}

TEST(ParamsFile, RobustSectionRoundTripsAndErrorsNameTheKey) {
  EstimatorParams p;
  p.kind = ahrs::core::EstimatorKind::Robust;
  p.robust.tau_acc_s = 2.25f;
  p.robust.mag_dip_th_deg = 7.5f;
  p.robust.heading_only = false;
  p.robust.bias_seed_rads = {0.001f, -0.002f, 0.003f};
  EstimatorParams q;
  std::string err;
  ASSERT_TRUE(parse_params_text("r.toml", format_params(p, "test"), q, err)) << err;
  EXPECT_EQ(q.kind, p.kind);
  EXPECT_EQ(q.robust.tau_acc_s, 2.25f);
  EXPECT_EQ(q.robust.mag_dip_th_deg, 7.5f);
  EXPECT_FALSE(q.robust.heading_only);
  EXPECT_TRUE(q.robust.mag_gating);
  EXPECT_EQ(q.robust.bias_seed_rads, p.robust.bias_seed_rads);
  std::string e = error_of("estimator = \"robust\"\n[robust]\ntau_acc = 1\n");
  EXPECT_NE(e.find("p.toml:3:1: unknown key 'robust.tau_acc'"), std::string::npos) << e;
  e = error_of("[robust]\nmag_gating = 1\n");
  EXPECT_NE(e.find("p.toml:2:14: robust.mag_gating: expected true or false"), std::string::npos) << e;
  e = error_of("[robust]\nmag_norm_th = 2\n");
  EXPECT_NE(e.find("p.toml:2:15: robust.mag_norm_th: 2 is out of range (0, 1)"), std::string::npos) << e;
}

TEST(ParamsFile, BuiltInDefaultsParse) {
  EstimatorParams d = default_params();
  EXPECT_TRUE(ahrs::core::validate_params(d).empty());
  EXPECT_GT(d.ekf.sigma_g_rads, 0.0f);
}

// One source of defaults: the blocks' member initialisers are the shipped default_params.toml (a key
// the file leaves out keeps its initialiser), and a default-constructed estimator runs them.
TEST(ParamsFile, DefaultConstructedIsTheShippedSet) {
  std::string differing, same;
  compare_params(EstimatorParams{}, default_params(), differing, same);
  EXPECT_EQ(differing, "") << "the initialisers in core/include/ahrs/core/estimator.hpp differ from "
                              "firmware/tools/default_params.toml in these keys";
  EXPECT_EQ(format_params(EstimatorParams{}, ""), format_params(default_params(), ""));
  EXPECT_EQ(format_params(ahrs::core::RobustEstimator{}.params(), ""), format_params(default_params(), ""));
  EXPECT_EQ(format_params(ahrs::core::AttitudeEstimator{}.params(), ""), format_params(default_params(), ""));
}

TEST(ParamsFile, ErrorsNameFileLineAndColumn) {
  std::string e = error_of("estimator = \"ekf\"\n[ekf]\nsigma_g = 0.01\n");
  EXPECT_NE(e.find("p.toml:3:1: unknown key 'ekf.sigma_g'"), std::string::npos) << e;
  e = error_of("bogus = 1\n");
  EXPECT_NE(e.find("p.toml:1:1: unknown key 'bogus'"), std::string::npos) << e;
  e = error_of("[ekf]\nkc = -1e-6\n");
  EXPECT_NE(e.find("p.toml:2:6: ekf.kc: -1e-06 is out of range (0, 1]"), std::string::npos) << e;
  e = error_of("[ekf]\nsigma_g_rads = 0\n");
  EXPECT_NE(e.find("p.toml:2:16: ekf.sigma_g_rads: 0 is out of range (0, 10]"), std::string::npos) << e;
  e = error_of("[ekf]\nsigma_g_rads = 1e30\n");
  EXPECT_NE(e.find("p.toml:2:16: ekf.sigma_g_rads: 1e+30 is out of range (0, 10]"), std::string::npos) << e;
  e = error_of("[ekf]\nsigma0_rad = 1e30\n");
  EXPECT_NE(e.find("p.toml:2:14: ekf.sigma0_rad: 1e+30 is out of range (0, 3.2]"), std::string::npos) << e;
  e = error_of("[compensator]\nkp = [0, 1000, 0]\n");
  EXPECT_NE(e.find("compensator.kp[1]: 1000 is out of range [-100, 100]"), std::string::npos) << e;
  e = error_of("[robust]\ntau_acc_s = 1e10\n");
  EXPECT_NE(e.find("p.toml:2:13: robust.tau_acc_s: 1e+10 is out of range (0, 1e+09]"), std::string::npos)
      << e;
  e = error_of("[ekf]\nframe = \"nwu\"\n");
  EXPECT_NE(e.find("p.toml:2:9: ekf.frame: expected \"enu\" or \"ned\", found 'nwu'"), std::string::npos) << e;
  e = error_of("[compensator]\nkp = [1, 2]\n");
  EXPECT_NE(e.find("p.toml:2:6: compensator.kp: expected an array of 3 numbers"), std::string::npos) << e;
  e = error_of("[compensator]\nki = [1, \"x\", 2]\n");
  EXPECT_NE(e.find("p.toml:2:10: compensator.ki[1]: expected a number"), std::string::npos) << e;
  e = error_of("[compensator]\nregulator = \"sometimes\"\n");
  EXPECT_NE(e.find("p.toml:2:13: compensator.regulator: expected \"fixed\", \"running\" or \"offline\""),
            std::string::npos)
      << e;
  e = error_of("estimator = \"kalman\"\n");
  EXPECT_NE(e.find("p.toml:1:13: estimator: expected one of ekf|ekf+comp|robust, found 'kalman'"), std::string::npos) << e;
  e = error_of("[ekf\nkc = 1\n");  // TOML syntax error
  EXPECT_EQ(e.rfind("p.toml:1:", 0), 0u) << e;
  e = error_of("[ekf]\nc_mag = 1e300\n");
  EXPECT_NE(e.find("ekf.c_mag: 1e+300 is out of range (0, 1e+06]"), std::string::npos) << e;
}

TEST(ParamsFile, MissingFileNamesIt) {
  EstimatorParams p;
  std::string err;
  EXPECT_FALSE(load_params_file("/nonexistent/p.toml", p, err));
  EXPECT_NE(err.find("/nonexistent/p.toml: cannot open"), std::string::npos) << err;
}

// An empty or partial file read on top of default_params() (as run/replay/eval/tune do) keeps the
// built-in values for the absent keys; compare_params names the keys that differ.
TEST(ParamsFile, PartialFileOnTheBuiltInDefaultsKeepsThemAndSaysWhichKeysDiffer) {
  const EstimatorParams d = default_params();
  EstimatorParams p = d;
  std::string err;
  ASSERT_TRUE(parse_params_text("e.toml", "", p, err)) << err;
  std::string differing, same;
  compare_params(p, d, differing, same);
  EXPECT_EQ(differing, "");
  EXPECT_EQ(p.kind, d.kind);
  ASSERT_TRUE(parse_params_text("p.toml", "estimator = \"ekf\"\n[ekf]\nkc = 2e-5\n", p, err)) << err;
  EXPECT_EQ(p.ekf.sigma_g_rads, d.ekf.sigma_g_rads);
  EXPECT_EQ(p.gyro_bias.window_s, d.gyro_bias.window_s);
  compare_params(p, d, differing, same);
  EXPECT_EQ(differing, "estimator ekf.kc");
  EXPECT_NE(same.find("ekf.sigma_g_rads"), std::string::npos) << same;
}
