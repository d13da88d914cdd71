// io::same_file / io::check_distinct_paths: two names of one file (the same string, ./ and ..,
// hard links, symlinks, a dangling symlink and the file it would create, the standard output) are
// found; distinct files, and the memory devices (/dev/null), are not.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "ahrs/firmware/io/csv_writers.hpp"

namespace fs = std::filesystem;
using ahrs::firmware::io::check_distinct_paths;
using ahrs::firmware::io::NamedPath;
using ahrs::firmware::io::same_file;

namespace {
class SameFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(::testing::TempDir()) / ("same_file_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "sub");
    std::ofstream(p("a.csv")) << "a\n";
    std::ofstream(p("b.csv")) << "b\n";
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string p(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};
}  // namespace

TEST_F(SameFile, OneNameIsOneFileExistingOrNot) {
  EXPECT_TRUE(same_file(p("a.csv"), p("a.csv")));
  EXPECT_TRUE(same_file(p("new.csv"), p("new.csv")));
  EXPECT_FALSE(same_file(p("a.csv"), p("b.csv")));
  EXPECT_FALSE(same_file(p("new.csv"), p("other.csv")));
  EXPECT_FALSE(same_file(p("a.csv"), p("new.csv")));
}

TEST_F(SameFile, DotsAndRelativePathsAreNormalised) {
  EXPECT_TRUE(same_file(p("a.csv"), p("sub/../a.csv")));
  EXPECT_TRUE(same_file(p("new.csv"), p("sub/.././new.csv")));
  const fs::path cwd = fs::current_path();
  fs::current_path(dir_);
  const bool rel_existing = same_file("a.csv", p("a.csv"));
  const bool rel_new = same_file("./new.csv", p("new.csv"));
  fs::current_path(cwd);
  EXPECT_TRUE(rel_existing);
  EXPECT_TRUE(rel_new);
}

TEST_F(SameFile, AHardLinkIsTheSameFile) {
  fs::create_hard_link(p("a.csv"), p("hard.csv"));
  EXPECT_TRUE(same_file(p("hard.csv"), p("a.csv")));
  EXPECT_FALSE(same_file(p("hard.csv"), p("b.csv")));
}

TEST_F(SameFile, SymlinksAreFollowedAlsoWhenTheTargetDoesNotExistYet) {
  fs::create_symlink("a.csv", p("link.csv"));
  fs::create_symlink("link.csv", p("link2.csv"));
  EXPECT_TRUE(same_file(p("link.csv"), p("a.csv")));
  EXPECT_TRUE(same_file(p("link2.csv"), p("a.csv")));
  // dangling: opening it for writing creates sub/target.csv
  fs::create_symlink("sub/target.csv", p("dangling.csv"));
  EXPECT_TRUE(same_file(p("dangling.csv"), p("sub/target.csv")));
  EXPECT_FALSE(same_file(p("dangling.csv"), p("target.csv")));
  // a symlinked folder
  fs::create_directory_symlink("sub", p("subl"));
  EXPECT_TRUE(same_file(p("subl/x.csv"), p("sub/x.csv")));
}

TEST_F(SameFile, TheStandardOutputAndTheMemoryDevices) {
  EXPECT_TRUE(same_file("-", "-"));
  EXPECT_FALSE(same_file("-", p("new.csv")));
  if (fs::exists("/dev/null")) {
    EXPECT_FALSE(same_file("/dev/null", "/dev/null")) << "nothing kept, nothing lost";
  }
}

TEST_F(SameFile, TheCheckNamesBothOptionsAndPathsAndLetsInputsShareAFile) {
  fs::create_symlink("a.csv", p("link.csv"));
  std::string e = check_distinct_paths(
      {{"--record", p("link.csv"), true}, {"--estimates", p("b.csv"), true}, {"--serial", p("a.csv"), true}});
  EXPECT_EQ(e, "--record '" + p("link.csv") + "' and --serial '" + p("a.csv") +
                   "' are the same file: two outputs would overwrite or interleave with each other; give each its "
                   "own path");
  e = check_distinct_paths({{"FILE", p("a.csv"), false}, {"--out", p("a.csv"), true}});
  EXPECT_NE(e.find("FILE '" + p("a.csv") + "' and --out '" + p("a.csv") + "' are the same file: the output would "
                   "overwrite the input"), std::string::npos) << e;
  // two inputs may be one file; empty paths are not given
  EXPECT_EQ(check_distinct_paths({{"--config", p("a.csv"), false}, {"--params", p("a.csv"), false},
                                  {"--record", "", true}, {"--estimates", "", true}, {"--out", p("b.csv"), true}}),
            "");
}
