// The evaluation engine: determinism over threads, the offline regulator (Eq. 28), leave-one-out.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/firmware/tools/evaluation.hpp"
#include "ahrs/firmware/tools/report.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "test_support.hpp"

using namespace ahrs::firmware::tools;
using namespace ahrs::firmware::io;

namespace {
// The first 14,000 samples (49 s: rest, then movement) of three BROAD files.
const std::vector<ReplayData>& short_set() {
  static std::vector<ReplayData> data;
  if (data.empty()) {
    std::vector<std::string> files;
    for (const char* k : {"02", "07", "11"}) {
      const std::string f = ahrs::test::broad_file(k);
      if (f.empty()) return data;
      files.push_back(f);
    }
    ReadOptions ro;
    ro.max_rows = 14000;
    std::string err;
    if (!load_all(files, data, ro, 1, true, err)) data.clear();
  }
  return data;
}
}  // namespace

TEST(Evaluation, SameResultsForAnyThreadCount) {
#ifdef AHRS_TEST_UNDER_EMULATOR
  GTEST_SKIP() << "threads under qemu-user: pthread_create hangs (qemu 7.2 aarch64) or crashes (arm) here";
#endif
  const auto& d = short_set();
  ASSERT_EQ(d.size(), 3u) << "BROAD files not found in " << ahrs::test::broad_dir();
  SetEvalOptions a, b;
  a.threads = 1;
  b.threads = 2;
  a.quiet = b.quiet = true;
  a.placebo = b.placebo = true;
  std::vector<FileEval> ea, eb;
  ahrs::core::CompensatorParams pa, pb;
  std::string err;
  auto base = default_params();
  base.kind = ahrs::core::EstimatorKind::Ekf;  // the EKF with the start-up bias stage: the compensator path
  ASSERT_TRUE(evaluate_set(d, base, a, ea, pa, err)) << err;
  ASSERT_TRUE(evaluate_set(d, base, b, eb, pb, err)) << err;
  EXPECT_EQ(pa.kp, pb.kp);
  EXPECT_EQ(pa.ki, pb.ki);
  EXPECT_EQ(pa.eps_deg, pb.eps_deg);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(ea[i].cv.comp.broad().total_deg, eb[i].cv.comp.broad().total_deg);
    EXPECT_EQ(ea[i].in_sample.comp.broad().total_deg, eb[i].in_sample.comp.broad().total_deg);
    EXPECT_EQ(ea[i].placebo_cv.comp.broad().total_deg, eb[i].placebo_cv.comp.broad().total_deg);
    // In-sample least squares cannot be worse than no compensation in the fitted (Euler) metric.
    for (std::size_t c = 0; c < 3; ++c)
      EXPECT_LE(ea[i].in_sample.comp.euler().rpy_deg[c], ea[i].ekf.raw.euler().rpy_deg[c] + 1e-3) << i << " " << c;
    EXPECT_GT(ea[i].ekf.raw.broad().n, 1000u);
  }
}

TEST(Evaluation, OfflineRegulatorMakesTheMeanCorrectionZero) {
  const auto& d = short_set();
  ASSERT_EQ(d.size(), 3u) << "BROAD files not found in " << ahrs::test::broad_dir();
  ahrs::core::EstimatorParams p = default_params();
  p.kind = ahrs::core::EstimatorKind::EkfComp;
  p.comp.kp = {-2.0f, 1.5f, 3.0f};
  p.comp.ki = {0.01f, -0.02f, 0.03f};
  p.comp.regulator = ahrs::core::Regulator::Offline;
  RunResult r;
  std::string err;
  ASSERT_TRUE(run_estimator(d[0], p, RunOptions{}, r, err)) << err;
  // Eq. 28: eps = -mean(p) over the record, applied in a second pass as a fixed eps.
  EXPECT_EQ(r.params.comp.regulator, ahrs::core::Regulator::Fixed);
  for (std::size_t c = 0; c < 3; ++c) {
    EXPECT_NEAR(r.p_mean[c] + static_cast<double>(r.params.comp.eps_deg[c]), 0.0, 1e-4) << c;
    EXPECT_GT(std::fabs(r.p_mean[c]), 1e-3) << c;  // the gains do act
  }
}

TEST(Evaluation, ExpandInputsListsAFolderSortedAndRejectsMissingPaths) {
  std::vector<std::string> files;
  std::string err;
  ASSERT_TRUE(expand_inputs({ahrs::test::broad_dir()}, files, err)) << err;
  ASSERT_GE(files.size(), 3u);
  for (std::size_t i = 1; i < files.size(); ++i) EXPECT_LT(files[i - 1], files[i]);
  EXPECT_FALSE(expand_inputs({"/nonexistent/dir"}, files, err));
  EXPECT_NE(err.find("/nonexistent/dir: no such file or folder"), std::string::npos) << err;
}
