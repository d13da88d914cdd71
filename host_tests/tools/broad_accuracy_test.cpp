// Accuracy on the BROAD developer files (label "slow"): thresholds slightly above the figures
// measured with `ahrs eval ../shared/data/broad` (README), so that a regression fails. The paper's
// method and the previous default are guarded on the 8 files they were measured on; the default
// (robust) estimator on all 13.
#include <gtest/gtest.h>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "ahrs/firmware/tools/evaluation.hpp"
#include "ahrs/firmware/tools/report.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "test_support.hpp"

using namespace ahrs::firmware::tools;
using namespace ahrs::firmware::io;

namespace {

// Measured BROAD total RMSE [deg] of the paper's EKF alone (METHOD.md section 4 parameters: the
// METHOD.md section 4's values, no gyro bias stage), per file; METHOD.md section 10's numpy
// prototype: 1.85 4.59 3.92 7.44 3.85 9.65 4.04 4.89.
const std::map<std::string, double> kEkfTotal = {
    {"02", 1.851}, {"07", 4.591}, {"11", 3.920}, {"16", 7.438},
    {"25", 3.851}, {"27", 9.648}, {"31", 4.037}, {"33", 4.894},
};
constexpr double kMargin = 1.02;  // 2 % above measured
// The built-in default (firmware/tools/default_params.toml): the EKF with the start-up gyro bias
// stage and the EKF parameters searched on these 8 files (so in-sample; the README has the
// leave-one-file-out figure), per file and mean.
const std::map<std::string, double> kDefaultTotal = {
    {"02", 1.195}, {"07", 1.900}, {"11", 1.524}, {"16", 1.819},
    {"25", 1.927}, {"27", 5.983}, {"31", 2.774}, {"33", 2.626},
};
constexpr double kDefaultMeanTotal = 2.469;
// The built-in default since issue 9: the robust estimator with the parameters `ahrs tune --robust
// --register-path` searched on all 13 files and their register-path twins (in-sample; the README
// leads with the leave-one-file-out figure). Replayed here, as `ahrs eval` does.
const std::map<std::string, double> kRobustTotal = {
    {"02", 1.275}, {"04", 0.860}, {"07", 0.985}, {"08", 2.597}, {"11", 0.919}, {"15", 1.784}, {"16", 0.483},
    {"25", 1.639}, {"27", 6.778}, {"28", 1.893}, {"31", 1.389}, {"33", 1.280}, {"34", 1.047},
};
constexpr double kRobustMeanTotal = 1.764;
constexpr double kRobustMeanInclination = 0.550;

const std::vector<ReplayData>& broad() {
  static std::vector<ReplayData> data;
  static bool loaded = false;
  if (!loaded) {
    loaded = true;
    std::vector<std::string> files;
    for (const auto& [k, v] : kEkfTotal) {
      const std::string f = ahrs::test::broad_file(k);
      if (f.empty()) return data;
      files.push_back(f);
    }
    std::string err;
    ReadOptions ro;
    ro.require_reference = true;
    if (!load_all(files, data, ro, 0, true, err)) data.clear();
  }
  return data;
}

}  // namespace

TEST(BroadAccuracy, EkfAndCompensatorOnAllDeveloperFiles) {
  const auto& data = broad();
  ASSERT_EQ(data.size(), 8u) << "BROAD files not found in " << ahrs::test::broad_dir();
  // the paper's method (firmware/tools/paper_params.toml): METHOD.md section 4, no bias stage; the
  // compensator gains are fitted below
  ahrs::core::EstimatorParams base{};
  base.kind = ahrs::core::EstimatorKind::EkfComp;
  base.ekf = {0.005f, 3e-6f, 1e-3f, 30.0f, 0.1f, 0.0f, 0.1f};
  base.comp.kp = base.comp.ki = base.comp.eps_deg = {0.0f, 0.0f, 0.0f};
  base.gyro_bias.window_s = 0.0f;
  SetEvalOptions so;
  so.quiet = true;
  std::vector<FileEval> ev;
  ahrs::core::CompensatorParams pooled;
  std::string err;
  ASSERT_TRUE(evaluate_set(data, base, so, ev, pooled, err)) << err;
  double m0 = 0.0, m1 = 0.0, m2 = 0.0;
  for (const auto& f : ev) {
    const double t = f.ekf.raw.broad().total_deg;
    const double want = kEkfTotal.at(f.trial.substr(0, 2));
    EXPECT_LE(t, want * kMargin) << f.trial;
    EXPECT_GT(f.ekf.raw.broad().n, 20000u) << f.trial;
    m0 += t / 8.0;
    m1 += f.in_sample.comp.broad().total_deg / 8.0;
    m2 += f.cv.comp.broad().total_deg / 8.0;
  }
  // Issue #3 target: the paper-faithful EKF at most 5.1 deg mean total. Measured 5.029.
  EXPECT_LE(m0, 5.1);
  EXPECT_LE(m0, 5.029 * kMargin);
  // Compensator fitted in-sample (the paper's way): measured 2.177 (-57 %).
  EXPECT_LE(m1, 2.177 * kMargin);
  // Fitted on the other files (leave-one-file-out): measured 4.153 (-17 %).
  EXPECT_LE(m2, 4.153 * kMargin);
}

TEST(BroadAccuracy, BuiltInDefaultIsTheRobustEstimatorOnAll13Files) {
  std::vector<std::string> files;
  for (const auto& [k, v] : kRobustTotal) {
    const std::string f = ahrs::test::broad_file(k);
    ASSERT_FALSE(f.empty()) << "BROAD file " << k << " not found in " << ahrs::test::broad_dir();
    files.push_back(f);
  }
  std::vector<ReplayData> data;
  std::string err;
  ReadOptions ro;
  ro.require_reference = true;
  ASSERT_TRUE(load_all(files, data, ro, 0, true, err)) << err;
  const ahrs::core::EstimatorParams p = default_params();
  ASSERT_EQ(p.kind, ahrs::core::EstimatorKind::Robust);
  const std::size_t n = data.size();
  std::vector<double> total(n, 0.0), incl(n, 0.0);
  std::vector<std::string> errs(n);
  parallel_for(n, 0, [&](std::size_t i) {
    RunResult r;
    RunOptions o;
    if (run_estimator(data[i], p, o, r, errs[i])) {
      total[i] = r.raw.broad().total_deg;
      incl[i] = r.raw.broad().inclination_deg;
    }
  });
  double mt = 0.0, mi = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_TRUE(errs[i].empty()) << errs[i];
    const std::string id = std::filesystem::path(data[i].path).filename().string().substr(0, 2);
    EXPECT_LE(total[i], kRobustTotal.at(id) * kMargin) << data[i].path;
    mt += total[i] / static_cast<double>(n);
    mi += incl[i] / static_cast<double>(n);
  }
  EXPECT_LE(mt, kRobustMeanTotal * kMargin);
  EXPECT_LE(mi, kRobustMeanInclination * kMargin);
}

TEST(BroadAccuracy, PreviousDefaultEkfWithStartUpBias) {
  // `--estimator ekf` with the built-in parameters: the paper's EKF with the start-up gyro bias
  // stage and the EKF parameters searched on the first 8 files. Thresholds 2 % above.
  const auto& data = broad();
  ASSERT_EQ(data.size(), 8u) << "BROAD files not found in " << ahrs::test::broad_dir();
  ahrs::core::EstimatorParams p = default_params();
  p.kind = ahrs::core::EstimatorKind::Ekf;
  ASSERT_GT(p.gyro_bias.window_s, 0.0f);
  std::vector<double> total(8, 0.0);
  std::vector<std::string> errs(8);
  parallel_for(8, 0, [&](std::size_t i) {
    RunResult r;
    RunOptions ro;
    if (run_estimator(data[i], p, ro, r, errs[i])) total[i] = r.comp.broad().total_deg;
  });
  double m = 0.0;
  for (std::size_t i = 0; i < 8; ++i) {
    EXPECT_TRUE(errs[i].empty()) << errs[i];
    const std::string id = std::filesystem::path(data[i].path).filename().string().substr(0, 2);
    EXPECT_LE(total[i], kDefaultTotal.at(id) * kMargin) << data[i].path;
    m += total[i] / 8.0;
  }
  EXPECT_LE(m, kDefaultMeanTotal * kMargin);
}
