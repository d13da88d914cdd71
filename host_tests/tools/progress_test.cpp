// The progress line of ahrs eval / ahrs tune (issue #26): [what i/n], elapsed and time left; a range
// when only a bound of the steps is known; plain lines when the output is not a terminal.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "ahrs/firmware/tools/progress.hpp"

namespace ahrs::firmware::tools {
namespace {

TEST(Progress, DurationsReadAsAPersonWouldSayThem) {
  EXPECT_EQ(duration_text(0.4), "0 s");
  EXPECT_EQ(duration_text(42.0), "42 s");
  EXPECT_EQ(duration_text(185.0), "3 min 05 s");
  EXPECT_EQ(duration_text(3720.0), "1 h 02 min");
  EXPECT_EQ(duration_text(-1.0), "?");
}

TEST(Progress, AKnownTotalGivesCountElapsedAndTimeLeft) {
  // 3 of 12 steps in 30 s: 10 s a step, 9 left
  EXPECT_EQ(Progress::line("ekf", 3, 12, 0, 0, 30.0, "07_mag"),
            "[ekf 3/12] 07_mag · 30 s elapsed, ~1 min 30 s left");
  EXPECT_EQ(Progress::line("ekf", 12, 12, 0, 0, 120.0, "27_x"), "[ekf 12/12] 27_x · 2 min 00 s elapsed");
}

TEST(Progress, ABoundGivesARangeOfTimeLeft) {
  // 10 passes in 20 s (2 s each); at least 30 and at most 100 passes in all
  EXPECT_EQ(Progress::line("robust search", 10, 0, 20, 100, 20.0, "tau_acc_s x 2"),
            "[robust search 10/<=100] tau_acc_s x 2 · 20 s elapsed, 40 s to 3 min 00 s left");
}

TEST(Progress, PipedOutputIsOneLinePerStepWithoutTerminalCodes) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    Progress p("load", 2, false, f);
    p.step("a.csv: 10 rows");
    p.step("b.csv: 20 rows");
  }
  std::rewind(f);
  char buf[512] = {};
  const std::size_t n = std::fread(buf, 1, sizeof buf - 1, f);
  std::fclose(f);
  const std::string out(buf, n);
  EXPECT_NE(out.find("[load 1/2] a.csv: 10 rows · 0 s elapsed, ~0 s left\n"), std::string::npos) << out;
  EXPECT_NE(out.find("[load 2/2] b.csv: 20 rows · 0 s elapsed\n"), std::string::npos) << out;
  EXPECT_EQ(out.find('\r'), std::string::npos);
  EXPECT_EQ(out.find('\033'), std::string::npos);
}

TEST(Progress, QuietPrintsNothing) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    Progress p("load", 2, true, f);
    p.step("a.csv");
  }
  EXPECT_EQ(std::ftell(f), 0);
  std::fclose(f);
}

}  // namespace
}  // namespace ahrs::firmware::tools
