// Golden replay ("change indication", as PX4 ECL does): 10,000 samples of BROAD 07 through the
// estimator with host_tests/tools/golden/params.toml, compared with the committed outputs
// golden/replay_07_10000.{csv,json}. Fails when results change; after an intended change,
// regenerate with host_tests/tools/golden/regenerate.sh and review the diff.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "ahrs/core/metrics.hpp"
#include "ahrs/firmware/tools/evaluation.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/csv_writers.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "test_support.hpp"

using namespace ahrs::firmware::tools;
using namespace ahrs::firmware::io;

namespace {

std::string golden_dir() { return AHRS_TOOLS_GOLDEN_DIR; }

struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
};

bool read_table(const std::string& path, Table& t, std::string& err) {
  std::ifstream in(path);
  if (!in) {
    err = path + ": cannot open";
    return false;
  }
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    if (t.header.empty()) {
      t.header = f;
      continue;
    }
    std::vector<double> v;
    for (const auto& x : f) v.push_back(std::strtod(x.c_str(), nullptr));
    t.rows.push_back(v);
  }
  return true;
}

double json_number(const std::string& js, const std::string& object, const std::string& key) {
  const std::size_t o = js.find("\"" + object + "\":");
  if (o == std::string::npos) return std::nan("");
  const std::size_t k = js.find("\"" + key + "\":", o);
  if (k == std::string::npos) return std::nan("");
  return std::strtod(js.c_str() + k + key.size() + 3, nullptr);
}

void check_golden(const std::string& params_file, const std::string& golden, std::size_t max_rows,
                  std::size_t every) {
  const std::string src = ahrs::test::broad_file("07");
  ASSERT_FALSE(src.empty()) << "BROAD file 07 not found in " << ahrs::test::broad_dir();
  ahrs::core::EstimatorParams p;
  std::string err;
  ASSERT_TRUE(load_params_file(golden_dir() + "/" + params_file, p, err)) << err;
  ReplayData d;
  ReadOptions ro;
  ro.max_rows = max_rows;
  ASSERT_TRUE(read_replay_csv(src, d, err, ro)) << err;
  ASSERT_EQ(d.rows.size(), max_rows);

  const std::string out = (std::filesystem::temp_directory_path() /
                           ("ahrs_golden_" + std::to_string(::getpid()) + ".csv"))
                              .string();
  EstimateCsvWriter w;
  ASSERT_TRUE(w.open(out, err)) << err;
  RunOptions opt;
  opt.estimates = &w;
  opt.estimates_every = every;
  RunResult r;
  ASSERT_TRUE(run_estimator(d, p, opt, r, err)) << err;
  ASSERT_TRUE(w.close());

  Table got, want;
  ASSERT_TRUE(read_table(out, got, err)) << err;
  ASSERT_TRUE(read_table(golden_dir() + "/" + golden + ".csv", want, err)) << err;
  ASSERT_EQ(got.header, want.header);
  ASSERT_EQ(got.rows.size(), want.rows.size());
  ASSERT_EQ(got.rows.size(), max_rows / every);
  ASSERT_EQ(got.header.size(), 16u);
  std::size_t bad = 0;
  for (std::size_t i = 0; i < got.rows.size() && bad < 10; ++i) {
    const auto& g = got.rows[i];
    const auto& e = want.rows[i];
    ASSERT_EQ(g.size(), e.size());
    EXPECT_NEAR(g[0], e[0], 1e-9) << "row " << i;
    // quaternion: 2e-6 ~ 1e-4 deg; w >= 0 makes the sign unique
    for (std::size_t c = 1; c <= 4; ++c)
      if (std::fabs(g[c] - e[c]) > 2e-6) {
        ++bad;
        ADD_FAILURE() << "row " << i << " (t_s " << e[0] << ") " << want.header[c] << ": " << g[c] << " vs golden "
                      << e[c];
      }
    for (std::size_t c = 5; c <= 10; ++c)
      if (std::fabs(ahrs::core::wrap_deg(g[c] - e[c])) > 1e-4) {
        ++bad;
        ADD_FAILURE() << "row " << i << " (t_s " << e[0] << ") " << want.header[c] << ": " << g[c] << " vs golden "
                      << e[c];
      }
    EXPECT_EQ(g[11], e[11]) << "flags, row " << i;
    // gyro bias [rad/s]: 1e-6 rad/s ~ 6e-5 deg/s; time since the last accepted field sample
    for (std::size_t c = 12; c <= 14; ++c) EXPECT_NEAR(g[c], e[c], 1e-6) << want.header[c] << ", row " << i;
    EXPECT_NEAR(g[15], e[15], 1e-3) << "mag_age_s, row " << i;
  }
  std::filesystem::remove(out);

  std::ifstream js_in(golden_dir() + "/" + golden + ".json");
  ASSERT_TRUE(js_in.good());
  std::stringstream js;
  js << js_in.rdbuf();
  const auto b0 = r.raw.broad(), b1 = r.comp.broad();
  EXPECT_NEAR(b0.total_deg, json_number(js.str(), "broad_raw", "total_deg"), 1e-4);
  EXPECT_NEAR(b0.heading_deg, json_number(js.str(), "broad_raw", "heading_deg"), 1e-4);
  EXPECT_NEAR(b0.inclination_deg, json_number(js.str(), "broad_raw", "inclination_deg"), 1e-4);
  const auto e0 = r.raw.euler(), e1 = r.comp.euler();
  EXPECT_NEAR(e0.rpy_deg[2], json_number(js.str(), "euler_raw", "yaw_deg"), 1e-4);
  EXPECT_EQ(static_cast<double>(b0.n), json_number(js.str(), "broad_raw", "n"));
  // after the compensator: only for an estimator that has one (the robust golden has no *_comp)
  const bool comp = p.kind == ahrs::core::EstimatorKind::EkfComp;
  EXPECT_EQ(js.str().find("\"broad_comp\":") != std::string::npos, comp) << golden;
  if (comp) {
    EXPECT_NEAR(b1.total_deg, json_number(js.str(), "broad_comp", "total_deg"), 1e-4);
    EXPECT_NEAR(e1.rpy_deg[0], json_number(js.str(), "euler_comp", "roll_deg"), 1e-4);
  }
}

}  // namespace

// regenerate.sh makes the goldens with `ahrs replay --params FILE`, which reads FILE on top of the
// built-in parameters (io::default_params()); check_golden reads it on top of the core defaults. A key
// the file leaves out and the two bases differ in would make the script write goldens this test
// disagrees with: each params file sets every such key.
TEST(GoldenReplay, ParamsFilesMeanTheSameOnTheBuiltInAndTheCoreDefaults) {
  for (const char* file : {"params.toml", "params_robust.toml"}) {
    ahrs::core::EstimatorParams on_core, on_builtin = default_params();
    std::string err;
    ASSERT_TRUE(load_params_file(golden_dir() + "/" + file, on_core, err)) << err;
    ASSERT_TRUE(load_params_file(golden_dir() + "/" + file, on_builtin, err)) << err;
    std::string differing, same;
    compare_params(on_core, on_builtin, differing, same);
    EXPECT_EQ(differing, "") << file << ": keys to set (at the core default) so that regenerate.sh and this test agree";
    EXPECT_NE(same, "") << file;
  }
}

// The paper's EKF + compensator (fixed parameters of golden/params.toml).
TEST(GoldenReplay, Broad07First10000SamplesMatchCommittedOutput) {
  check_golden("params.toml", "replay_07_10000", 10000, 10);
}

// The robust estimator (its core defaults): the same on every architecture the suite runs on
// (x86-64, and aarch64 / armhf under qemu-user in CI) to the tolerances above.
TEST(GoldenReplay, RobustBroad07First30000SamplesMatchCommittedOutput) {
  check_golden("params_robust.toml", "replay_07_robust_30000", 30000, 30);
}
