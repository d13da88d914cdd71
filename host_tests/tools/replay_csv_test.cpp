// Replay CSV reader rules (REPLAY_FORMAT.md) and the two writers.
#include <gtest/gtest.h>
#include <zlib.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "ahrs/firmware/io/csv_writers.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "test_support.hpp"

using namespace ahrs::firmware::io;
using ahrs::core::Output;

namespace {

const char* kHeader = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,ref_qw,ref_qx,ref_qy,ref_qz,moving\n";

std::string row(double t, const char* ref = "1,0,0,0", int moving = 0) {
  char b[256];
  std::snprintf(b, sizeof b, "%.4f,0.01,0.02,0.03,0.1,0.2,9.8,20,0,-40,%s,%d\n", t, ref, moving);
  return b;
}

std::string tmp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("ahrs_tools_test_" + std::to_string(::getpid()) + "_" + name)).string();
}

void write_plain(const std::string& path, const std::string& text) {
  std::ofstream o(path, std::ios::binary);
  o << text;
}

void write_gzip(const std::string& path, const std::string& text) {
  gzFile f = gzopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(gzwrite(f, text.data(), static_cast<unsigned>(text.size())), static_cast<int>(text.size()));
  gzclose(f);
}

// Parses text; expects failure and returns the message.
std::string error_of(const std::string& text, const ReadOptions& o = {}) {
  ReplayData d;
  std::string err;
  EXPECT_FALSE(parse_replay_csv("t.csv", text, d, err, o)) << "accepted:\n" << text;
  return err;
}

std::string good_file() {
  return "# source: unit test\n# rate_hz: 100\n" + std::string(kHeader) + row(0.00) + row(0.01, "nan,nan,nan,nan", 1) +
         row(0.02, "0.5,0.5,0.5,0.5", 1);
}

}  // namespace

TEST(ReplayCsvReader, ParsesValuesMetadataAndOptionalColumns) {
  ReplayData d;
  std::string err;
  ASSERT_TRUE(parse_replay_csv("t.csv", good_file(), d, err)) << err;
  ASSERT_EQ(d.rows.size(), 3u);
  ASSERT_NE(d.meta("source"), nullptr);
  EXPECT_EQ(*d.meta("source"), "unit test");
  EXPECT_DOUBLE_EQ(d.rate_hz, 100.0);
  EXPECT_TRUE(d.has_ref);
  EXPECT_TRUE(d.has_moving);
  EXPECT_FALSE(d.has_status);
  EXPECT_FLOAT_EQ(d.rows[1].gyr_rads[2], 0.03f);
  EXPECT_FLOAT_EQ(d.rows[1].acc_ms2[2], 9.8f);
  EXPECT_FLOAT_EQ(d.rows[1].mag_uT[2], -40.0f);
  EXPECT_TRUE(std::isnan(d.rows[1].ref_q[0]));
  EXPECT_FLOAT_EQ(d.rows[2].ref_q[3], 0.5f);
  EXPECT_EQ(d.rows[0].moving, 0);
  EXPECT_EQ(d.rows[2].moving, 1);
  EXPECT_EQ(d.scored_rows(), 1u);  // row 1 has a nan reference
  EXPECT_EQ(d.gap_count, 0u);
  EXPECT_TRUE(d.warnings.empty());
}

TEST(ReplayCsvReader, MissingOptionalColumnsAndColumnOrderFromHeader) {
  // No ref_*, no moving, permuted columns and an unknown extra column.
  const std::string text =
      "extra,mag_z,mag_y,mag_x,acc_z,acc_y,acc_x,gyr_z,gyr_y,gyr_x,t_s\n"
      "hello,-40,0,20,9.8,0.2,0.1,0.03,0.02,0.01,0.5\n"
      "world,-41,1,21,9.7,0.3,0.2,0.04,0.03,0.02,0.6\n";
  ReplayData d;
  std::string err;
  ASSERT_TRUE(parse_replay_csv("t.csv", text, d, err)) << err;
  EXPECT_FALSE(d.has_ref);
  EXPECT_FALSE(d.has_moving);
  ASSERT_EQ(d.rows.size(), 2u);
  EXPECT_DOUBLE_EQ(d.rows[1].t_s, 0.6);
  EXPECT_FLOAT_EQ(d.rows[1].gyr_rads[0], 0.02f);
  EXPECT_FLOAT_EQ(d.rows[1].mag_uT[0], 21.0f);
  EXPECT_FLOAT_EQ(d.rows[1].mag_uT[2], -41.0f);
  EXPECT_EQ(d.rows[0].moving, -1);
  EXPECT_TRUE(std::isnan(d.rows[0].ref_q[0]));
  EXPECT_EQ(d.scored_rows(), 0u);
  EXPECT_NEAR(d.rate_hz, 10.0, 1e-9);  // no rate_hz metadata: 1 / median dt
}

TEST(ReplayCsvReader, ABlankDataLineIsSkippedWithOneWarning) {
  const std::string text = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n"
                           "0.5,0,0,0,0,0,9.8,20,0,-40\n\n0.6,0,0,0,0,0,9.8,20,0,-40\n\n0.7,0,0,0,0,0,9.8,20,0,-40\n";
  ReplayData d;
  std::string err;
  ASSERT_TRUE(parse_replay_csv("t.csv", text, d, err)) << err;
  EXPECT_EQ(d.rows.size(), 3u);
  std::size_t blank = 0;
  for (const auto& w : d.warnings) blank += w.text.find("t.csv:3: a blank line among the data rows") == 0 ? 1 : 0;
  EXPECT_EQ(blank, 1u) << "one warning, at the first blank data line";
}

TEST(ReplayCsvReader, PlainAndGzipGiveTheSameRows) {
  const std::string plain = tmp_path("plain.csv"), gz = tmp_path("gz.csv.gz");
  write_plain(plain, good_file());
  write_gzip(gz, good_file());
  ReplayData a, b;
  std::string err;
  ASSERT_TRUE(read_replay_csv(plain, a, err)) << err;
  ASSERT_TRUE(read_replay_csv(gz, b, err)) << err;
  ASSERT_EQ(a.rows.size(), b.rows.size());
  for (std::size_t i = 0; i < a.rows.size(); ++i) {
    EXPECT_EQ(a.rows[i].t_s, b.rows[i].t_s);
    EXPECT_EQ(a.rows[i].mag_uT, b.rows[i].mag_uT);
  }
  EXPECT_EQ(a.metadata, b.metadata);
  std::filesystem::remove(plain);
  std::filesystem::remove(gz);
}

TEST(ReplayCsvReader, TruncatedGzipIsAnError) {
  std::string big = "# rate_hz: 100\n" + std::string(kHeader);
  for (int i = 0; i < 3000; ++i) big += row(i * 0.01);
  const std::string gz = tmp_path("cut.csv.gz");
  write_gzip(gz, big);
  const auto size = std::filesystem::file_size(gz);
  std::filesystem::resize_file(gz, size / 2);
  ReplayData d;
  std::string err;
  EXPECT_FALSE(read_replay_csv(gz, d, err));
  EXPECT_NE(err.find(gz), std::string::npos) << err;
  EXPECT_NE(err.find("truncated"), std::string::npos) << err;
  std::filesystem::remove(gz);
}

TEST(ReplayCsvReader, MissingFileNamesTheFile) {
  ReplayData d;
  std::string err;
  EXPECT_FALSE(read_replay_csv("/nonexistent/x.csv", d, err));
  EXPECT_NE(err.find("/nonexistent/x.csv: cannot open"), std::string::npos) << err;
}

TEST(ReplayCsvReader, BadNumberIsAnErrorWithLineAndColumn) {
  // Line 3 (after one metadata line and the header); gyr_y starts at column 13.
  std::string text = "# rate_hz: 100\n" + std::string(kHeader) + "0.0000,0.01,1.0abc,0.03,0.1,0.2,9.8,20,0,-40,1,0,0,0,0\n";
  const std::string e = error_of(text);
  EXPECT_NE(e.find("t.csv:3:13: gyr_y: expected a number, found '1.0abc'"), std::string::npos) << e;
  // Empty field.
  text = std::string(kHeader) + "0.0000,0.01,,0.03,0.1,0.2,9.8,20,0,-40,1,0,0,0,0\n";
  EXPECT_NE(error_of(text).find("t.csv:2:13: gyr_y: expected a number, found an empty field"), std::string::npos);
  // Out of float range, inf, hex garbage, spaces.
  for (const char* bad : {"1e99", "inf", "0x1p3", " 1", "1 "}) {
    text = std::string(kHeader) + "0.0000,0.01," + bad + ",0.03,0.1,0.2,9.8,20,0,-40,1,0,0,0,0\n";
    EXPECT_NE(error_of(text).find("t.csv:2:13: gyr_y:"), std::string::npos) << bad;
  }
}

TEST(ReplayCsvReader, NanOnlyInReferenceOrFlaggedDropouts) {
  std::string text = std::string(kHeader) + "0.0000,0.01,0.02,0.03,0.1,0.2,9.8,nan,0,-40,1,0,0,0,0\n";
  std::string e = error_of(text);
  EXPECT_NE(e.find("t.csv:2:35: mag_x: expected a finite number, found 'nan'"), std::string::npos) << e;
  text = std::string(kHeader) + "nan,0.01,0.02,0.03,0.1,0.2,9.8,1,0,-40,1,0,0,0,0\n";
  EXPECT_NE(error_of(text).find("t.csv:2:1: t_s:"), std::string::npos);
  // moving must be 0 or 1.
  text = std::string(kHeader) + "0,0.01,0.02,0.03,0.1,0.2,9.8,1,0,-40,1,0,0,0,nan\n";
  EXPECT_NE(error_of(text).find("moving: expected 0 or 1, found 'nan'"), std::string::npos);
  // With a status column: nan mag allowed when the row flags the magnetometer invalid (bit 9),
  // nan gyro/accel when it flags a sensor dropout (bit 31); otherwise still an error.
  const std::string h = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,status\n";
  ReplayData d;
  std::string err;
  ASSERT_TRUE(parse_replay_csv("t.csv", h + "0,0.1,0.2,0.3,0,0,9.8,nan,nan,nan,512\n0.01,nan,nan,nan,nan,nan,nan,1,2,3,2147483648\n",
                               d, err))
      << err;
  EXPECT_FALSE(d.rows[0].mag_fresh);
  EXPECT_TRUE(std::isnan(d.rows[1].gyr_rads[0]));
  EXPECT_TRUE(d.rows[1].mag_fresh);
  e = error_of(h + "0,0.1,0.2,0.3,0,0,9.8,1,nan,1,0\n");
  EXPECT_NE(e.find("t.csv:2:25: mag_y: expected a finite number"), std::string::npos) << e;
  e = error_of(h + "0,nan,0.2,0.3,0,0,9.8,1,1,1,512\n");
  EXPECT_NE(e.find("t.csv:2:3: gyr_x:"), std::string::npos) << e;
  e = error_of(h + "0,0,0.2,0.3,0,0,9.8,1,1,1,-1\n");
  EXPECT_NE(e.find("t.csv:2:27: status: expected an unsigned integer"), std::string::npos) << e;
  // stale magnetometer: not fresh
  ASSERT_TRUE(parse_replay_csv("t.csv", h + "0,0.1,0.2,0.3,0,0,9.8,1,2,3,2\n", d, err)) << err;
  EXPECT_FALSE(d.rows[0].mag_fresh);
}

TEST(ReplayCsvReader, TimeMustIncreaseStrictly) {
  std::string text = std::string(kHeader) + row(0.0) + row(0.01) + row(0.01);
  std::string e = error_of(text);
  EXPECT_NE(e.find("t.csv:4:1: t_s: expected t_s to increase strictly, found 0.01 after 0.01 (line 3)"),
            std::string::npos)
      << e;
  text = std::string(kHeader) + row(0.0) + row(0.02) + row(0.01);
  e = error_of(text);
  EXPECT_NE(e.find("t.csv:4:1: t_s: expected t_s to increase strictly"), std::string::npos) << e;
}

TEST(ReplayCsvReader, GapsAreCountedAsWarnings) {
  // 100 Hz: dt 0.03 is exactly 3 periods (no gap), 0.05 and 0.2 are gaps.
  std::string text = "# rate_hz: 100\n" + std::string(kHeader) + row(0.0) + row(0.01) + row(0.04) + row(0.09) +
                     row(0.29) + row(0.30);
  ReplayData d;
  std::string err;
  ASSERT_TRUE(parse_replay_csv("t.csv", text, d, err)) << err;
  EXPECT_EQ(d.rows.size(), 6u);
  EXPECT_EQ(d.gap_count, 2u);
  EXPECT_NEAR(d.max_gap_s, 0.2, 1e-9);
  ASSERT_EQ(d.warnings.size(), 1u);
  EXPECT_NE(d.warnings[0].text.find("2 time gap(s) longer than 3 nominal periods"), std::string::npos)
      << d.warnings[0].text;
  EXPECT_NE(d.warnings[0].text.find("first before t_s = 0.09 (data row 4)"), std::string::npos) << d.warnings[0].text;
}

TEST(ReplayCsvReader, TruncatedLastLineIsReportedNotDropped) {
  std::string text = std::string(kHeader) + row(0.0) + row(0.01);
  text += "0.0200,0.01,0.02";  // cut in the middle, no newline
  std::string e = error_of(text);
  EXPECT_NE(e.find("t.csv:4:17: expected an end of line, found the end of the file: the last line is truncated"),
            std::string::npos)
      << e;
  // Even a complete-looking last line without '\n' may be cut inside its last number.
  text = std::string(kHeader) + row(0.0);
  text += "0.0100,0.01,0.02,0.03,0.1,0.2,9.8,20,0,-40,1,0,0,0,0";
  EXPECT_NE(error_of(text).find("t.csv:3:"), std::string::npos);
  ReadOptions o;
  o.allow_truncated_last_line = true;
  ReplayData d;
  std::string err;
  ASSERT_TRUE(parse_replay_csv("t.csv", text, d, err, o)) << err;
  EXPECT_EQ(d.rows.size(), 1u);
  EXPECT_EQ(d.truncated_rows_dropped, 1u);
  ASSERT_EQ(d.warnings.size(), 1u);
  EXPECT_NE(d.warnings[0].text.find("t.csv:3:"), std::string::npos);
  EXPECT_NE(d.warnings[0].text.find("dropped"), std::string::npos);
}

TEST(ReplayCsvReader, HeaderRules) {
  // Missing required column (mag_z) on the header line 2.
  std::string e = error_of("# a: b\nt_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y\n0,0,0,0,0,0,0,0,0\n");
  EXPECT_NE(
      e.find("t.csv:2:1: expected a header with t_s, gyr_x..z, acc_x..z, mag_x..z; missing: mag_z; found 9 "
             "columns: 't_s', 'gyr_x', 'gyr_y', 'gyr_z', 'acc_x', 'acc_y', 'acc_z', 'mag_x', 'mag_y'"),
      std::string::npos)
      << e;
  // Partial reference.
  e = error_of("t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,ref_qw\n0,0,0,0,0,0,0,0,0,0,1\n");
  EXPECT_NE(e.find("t.csv:1:1: expected all four of ref_qw"), std::string::npos) << e;
  // Duplicate column.
  e = error_of("t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,gyr_x\n0,0,0,0,0,0,0,0,0,0,1\n");
  EXPECT_NE(e.find("t.csv:1:59: expected unique column names, found 'gyr_x' again (first at column 5)"),
            std::string::npos)
      << e;
  // No header, no rows, empty file.
  EXPECT_NE(error_of("# only: metadata\n").find("expected a header line"), std::string::npos);
  EXPECT_NE(error_of(kHeader).find("t.csv:2:1: expected data rows after the header, found none"), std::string::npos);
  EXPECT_NE(error_of("").find("empty file"), std::string::npos);
  // A reference is required by the tools that score.
  ReadOptions o;
  o.require_reference = true;
  EXPECT_NE(error_of("t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n0,0,0,0,0,0,0,0,0,0\n", o)
                .find("expected ref_qw"),
            std::string::npos);
}

TEST(ReplayCsvReader, FieldCountMustMatchTheHeader) {
  std::string e = error_of(std::string(kHeader) + "0,0,0,0,0,0,0,0,0,0,1,0,0,0\n");
  EXPECT_NE(e.find("t.csv:2:28: expected 15 fields (header line 1), found 14"), std::string::npos) << e;
  e = error_of(std::string(kHeader) + "0,0,0,0,0,0,0,0,0,0,1,0,0,0,0,7\n");
  EXPECT_NE(e.find("t.csv:2:31: expected 15 fields (header line 1), found 16"), std::string::npos) << e;
}

// Issue #20: a UTF-8 byte order mark (a spreadsheet's "CSV UTF-8") before the first line is
// skipped, before a header or a metadata line, by both readers; and a missing column is reported
// with the columns the header has (it used to list the missing ones as "found").
TEST(ReplayCsvReader, AByteOrderMarkBeforeTheFirstLineIsSkipped) {
  const std::string bom = "\xEF\xBB\xBF";
  for (const std::string& text : {bom + kHeader + row(0.0) + row(0.01), bom + good_file()}) {
    ReplayData d;
    std::string err;
    ASSERT_TRUE(parse_replay_csv("t.csv", text, d, err)) << err;
    EXPECT_EQ(d.columns.front(), "t_s");
    const std::string path = tmp_path("bom.csv");
    write_plain(path, text);
    ReplayData f;
    ASSERT_TRUE(read_replay_csv(path, f, err)) << err;
    EXPECT_EQ(f.rows.size(), d.rows.size());
    ReplayStream st;
    ASSERT_TRUE(st.open(path, err)) << err;
    std::filesystem::remove(path);
  }
  // Only at the start of the file: elsewhere the bytes are part of a column name, and said so.
  const std::string e = error_of("# a: b\n" + bom + kHeader + row(0.0));
  EXPECT_NE(
      e.find("t.csv:2:1: expected a header with t_s, gyr_x..z, acc_x..z, mag_x..z; missing: t_s; found 15 "
             "columns: '" +
             bom + "t_s', 'gyr_x'"),
      std::string::npos)
      << e;
  EXPECT_NE(e.find("(column 1 holds t_s among other characters)"), std::string::npos) << e;
}

TEST(ReplayCsvReader, TheMissingColumnErrorSaysWhatTheHeaderHas) {
  const std::string e =
      error_of("time,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n0,0,0,0,0,0,0,0,0,0\n");
  EXPECT_NE(
      e.find(
          "t.csv:1:1: expected a header with t_s, gyr_x..z, acc_x..z, mag_x..z; missing: t_s; found 10 "
          "columns: 'time', 'gyr_x', 'gyr_y', 'gyr_z', 'acc_x', 'acc_y', 'acc_z', 'mag_x', 'mag_y', 'mag_z'"),
      std::string::npos)
      << e;
  EXPECT_EQ(e.find("among other characters"), std::string::npos) << e;
}

// Issue #20: a 10 MB field is shown cut, with its length (it came back whole on stderr).
TEST(ReplayCsvReader, AHugeFieldIsShownCutWithItsLength) {
  const std::string big(10 * 1024 * 1024, '7');
  std::string e = error_of(std::string(kHeader) + "0," + big + "x,0,0,0,0,9.8,20,0,-40,1,0,0,0,0\n");
  EXPECT_LT(e.size(), 400u) << e.substr(0, 400);
  EXPECT_NE(e.find("'" + std::string(80, '7') + "... (10485761 bytes)'"), std::string::npos)
      << e.substr(0, 400);
  e = error_of("# rate_hz: " + big + "\n" + kHeader + row(0.0));
  EXPECT_LT(e.size(), 400u) << e.substr(0, 400);
  EXPECT_NE(e.find("... (10485760 bytes)'"), std::string::npos) << e.substr(0, 400);
  e = error_of(big + ",gyr_x\n0,0\n");
  EXPECT_LT(e.size(), 600u) << e.substr(0, 600);
  EXPECT_NE(e.find("... (10485760 bytes)'"), std::string::npos) << e.substr(0, 600);
}

TEST(ReplayCsvReader, CrLfAndMaxRows) {
  std::string text = std::string(kHeader) + row(0.0) + row(0.01) + row(0.02);
  std::string crlf;
  for (char c : text) {
    if (c == '\n') crlf += '\r';
    crlf += c;
  }
  ReplayData d;
  std::string err;
  ReadOptions o;
  o.max_rows = 2;
  ASSERT_TRUE(parse_replay_csv("t.csv", crlf, d, err, o)) << err;
  EXPECT_EQ(d.rows.size(), 2u);
  EXPECT_EQ(d.rows[1].moving, 0);
}

TEST(ReplayCsvWriter, RoundTripsExactlyAndAllocatesNothingPerRow) {
  const std::string path = tmp_path("rec.csv");
  ReplayCsvWriter w;
  std::string err;
  ASSERT_TRUE(w.open(path, false, err)) << err;
  ASSERT_TRUE(w.metadata("rate_hz", "200"));
  ASSERT_TRUE(w.metadata("source", "unit\ntest"));  // newline must not break the format
  ahrs::core::Vec3f g{0.1f, -0.2f, 3.14159274f}, a{0.0f, 1e-7f, 9.80665f}, m{12.3456789f, -0.0f, -45.6f};
  ASSERT_TRUE(w.write_row(0.0, g, a, m, 1u));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::size_t allocs = 0;
  {
    ahrs::test::HeapGuard guard;
    for (int i = 1; i < 1000; ++i) {
      g[0] = 0.001f * static_cast<float>(i) + 1.0f / 3.0f;
      ahrs::core::Vec3f mm = (i % 7 == 0) ? ahrs::core::Vec3f{nan, nan, nan} : m;
      ASSERT_TRUE(w.write_row(0.005 * i, g, a, mm, (i % 7 == 0) ? 512u : 1u));
    }
    allocs = guard.allocations();
  }
  EXPECT_EQ(allocs, 0u);
  EXPECT_FALSE(w.metadata("late", "x"));  // metadata only before the rows
  ASSERT_TRUE(w.close());
  ReplayData d;
  ASSERT_TRUE(read_replay_csv(path, d, err)) << err;
  ASSERT_EQ(d.rows.size(), 1000u);
  EXPECT_TRUE(d.has_status);
  EXPECT_EQ(*d.meta("source"), "unit test");
  EXPECT_EQ(d.rows[999].gyr_rads[0], 0.001f * 999.0f + 1.0f / 3.0f);  // exact float round trip
  EXPECT_EQ(d.rows[0].mag_uT[0], 12.3456789f);
  EXPECT_EQ(d.rows[0].acc_ms2[1], 1e-7f);
  EXPECT_TRUE(std::isnan(d.rows[7].mag_uT[0]));
  EXPECT_EQ(d.rows[7].status, 512u);
  EXPECT_FALSE(d.rows[7].mag_fresh);
  EXPECT_TRUE(d.rows[8].mag_fresh);
  EXPECT_DOUBLE_EQ(d.rows[999].t_s, 0.005 * 999);
  std::filesystem::remove(path);
}

TEST(EstimateCsvWriter, HeaderMetadataAndNoHeapPerRow) {
  const std::string path = tmp_path("est.csv");
  EstimateCsvWriter w;
  std::string err;
  ASSERT_TRUE(w.open(path, err)) << err;
  ahrs::core::EstimatorParams p;
  p.kind = ahrs::core::EstimatorKind::EkfComp;
  p.ekf.frame = ahrs::core::NavFrame::Ned;
  ASSERT_TRUE(w.standard_metadata(p, "some/file.csv.gz"));
  Output o;
  o.q = {0.5f, 0.5f, 0.5f, 0.5f};
  o.euler_deg = {1.0f, 2.0f, 3.0f};
  o.euler_comp_deg = {1.5f, 2.5f, 3.5f};
  o.flags = 5;
  ASSERT_TRUE(w.write_row(0.0, o));
  std::size_t allocs = 0;
  {
    ahrs::test::HeapGuard guard;
    for (int i = 1; i < 500; ++i) ASSERT_TRUE(w.write_row(0.01 * i, o));
    allocs = guard.allocations();
  }
  EXPECT_EQ(allocs, 0u);
  ASSERT_TRUE(w.close());
  std::ifstream in(path);
  std::string line, header;
  std::string meta;
  int rows = 0;
  while (std::getline(in, line)) {
    if (line[0] == '#') meta += line + "\n";
    else if (header.empty()) header = line;
    else ++rows;
  }
  EXPECT_EQ(header, "t_s,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,roll_comp_deg,pitch_comp_deg,yaw_comp_deg,flags,bias_x_rads,"
            "bias_y_rads,bias_z_rads,mag_age_s");
  EXPECT_EQ(rows, 500);
  for (const char* k : {"# program: ahrs ", "# estimator: ekf+comp", "# ekf: sigma_g_rads=", "# compensator: kp=",
                        "# source: some/file.csv.gz", "# euler_frame: NED"})
    EXPECT_NE(meta.find(k), std::string::npos) << k << "\n" << meta;
  std::filesystem::remove(path);
}

// ---- ReplayStream: the same rows, warnings and errors as the whole-file reader ----------------

namespace {

// A recording of `n` rows at 100 Hz with a 50 ms gap after every 1000th row; `bad_line` (1-based
// file line, 0 = none) gets a malformed gyr_y.
std::string long_file(std::size_t n, bool rate_meta, std::size_t bad_line = 0) {
  std::string text = "# source: stream test\n";
  if (rate_meta) text += "# rate_hz: 100\n";
  text += kHeader;
  double t = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    std::string r = row(t, "1,0,0,0", static_cast<int>(i % 2));
    const std::size_t line = (rate_meta ? 3 : 2) + i + 1;
    if (line == bad_line) r.replace(r.find(",0.02,"), 6, ",0.0x2,");
    text += r;
    t += (i + 1) % 1000 == 0 ? 0.05 : 0.01;
  }
  return text;
}

// Streams `path`; the rows until End or Error (then `error` is set).
std::vector<ReplayRow> stream_rows(const std::string& path, std::string& error, ReplayInfo* info = nullptr,
                                   const ReadOptions& o = {}) {
  std::vector<ReplayRow> rows;
  ReplayStream s;
  if (!s.open(path, error, o)) return rows;
  ReplayRow r;
  ReplayStream::Next n;
  while ((n = s.next(r)) == ReplayStream::Next::Row) rows.push_back(r);
  if (n == ReplayStream::Next::Error) error = s.error();
  EXPECT_EQ(s.next(r), n) << "the end repeats";
  EXPECT_EQ(s.rows(), rows.size());
  if (info != nullptr) *info = s.info();
  return rows;
}

void expect_same_rows(const std::vector<ReplayRow>& a, const std::vector<ReplayRow>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].t_s, b[i].t_s) << i;
    EXPECT_EQ(a[i].gyr_rads, b[i].gyr_rads) << i;
    EXPECT_EQ(a[i].mag_uT, b[i].mag_uT) << i;
    EXPECT_EQ(a[i].moving, b[i].moving) << i;
    EXPECT_EQ(a[i].ref_q[0], b[i].ref_q[0]) << i;
  }
}

}  // namespace

TEST(ReplayStream, YieldsTheRowsGapsAndWarningsOfTheWholeFileReaderPlainAndGzip) {
  for (bool gz : {false, true}) {
    const std::string path = tmp_path(gz ? "stream.csv.gz" : "stream.csv");
    const std::string text = long_file(5000, true);
    if (gz) write_gzip(path, text);
    else write_plain(path, text);
    ReplayData d;
    std::string err;
    ASSERT_TRUE(read_replay_csv(path, d, err)) << err;
    ReplayInfo info;
    const std::vector<ReplayRow> rows = stream_rows(path, err, &info);
    EXPECT_TRUE(err.empty()) << err;
    expect_same_rows(rows, d.rows);
    EXPECT_EQ(info.rate_hz, 100.0);
    EXPECT_EQ(info.gap_count, 4u);
    EXPECT_EQ(info.gap_count, d.gap_count);
    EXPECT_EQ(info.max_gap_s, d.max_gap_s);
    ASSERT_EQ(info.warnings.size(), d.warnings.size());
    for (std::size_t i = 0; i < info.warnings.size(); ++i) EXPECT_EQ(info.warnings[i].text, d.warnings[i].text);
    EXPECT_EQ(info.columns, d.columns);
    ASSERT_NE(info.meta("source"), nullptr);
    EXPECT_EQ(*info.meta("source"), "stream test");
    std::filesystem::remove(path);
  }
}

TEST(ReplayStream, RateWithoutMetadataIsTheMedianOfTheLookaheadRows) {
  const std::string path = tmp_path("stream_rate.csv");
  write_plain(path, long_file(3000, false));
  ReplayStream s;
  std::string err;
  ASSERT_TRUE(s.open(path, err)) << err;
  EXPECT_NEAR(s.info().rate_hz, 100.0, 1e-6);
  std::filesystem::remove(path);
}

TEST(ReplayStream, ALateMalformedRowEndsTheStreamWithItsLineAfterTheGoodRows) {
  const std::string path = tmp_path("stream_bad.csv");
  const std::size_t bad_line = 3 + 4000;  // the 4000th row: beyond the look-ahead
  write_plain(path, long_file(5000, true, bad_line));
  ReplayData d;
  std::string whole_err, stream_err;
  ASSERT_FALSE(read_replay_csv(path, d, whole_err));
  const std::vector<ReplayRow> rows = stream_rows(path, stream_err);
  EXPECT_EQ(rows.size(), 3999u);
  EXPECT_EQ(stream_err, whole_err);
  EXPECT_NE(stream_err.find(":" + std::to_string(bad_line) + ":14: gyr_y: expected a number, found '0.0x2'"),
            std::string::npos)
      << stream_err;
  // In the look-ahead: open() fails with the same message.
  write_plain(path, long_file(5000, true, 3 + 10));
  ASSERT_FALSE(read_replay_csv(path, d, whole_err));
  ReplayStream s;
  EXPECT_FALSE(s.open(path, stream_err));
  EXPECT_EQ(stream_err, whole_err);
  std::filesystem::remove(path);
}

TEST(ReplayStream, SameErrorsAsTheWholeFileReader) {
  const std::string h = kHeader;
  const std::string cases[] = {
      "",
      "# only: metadata\n",
      h,
      h + row(0.0) + row(0.0),
      h + row(0.0) + "0.01,0,0\n",
      h + row(0.0) + "0.01,0.1,0.2,0.3,0,0,9.8,1,1,1,1,0,0,0,1",  // truncated last line
      h + row(0.0) + std::string("0.01,0.1,0.2\0,0.3\n", 18),
      "t_s,gyr_x\n0,1\n",
      "# rate_hz: fast\n" + h + row(0.0),
      "# mag_hold: true\n" + h + row(0.0) + std::string(ReplayStream::kMaxLineBytes + 10, '1') + "\n",
  };
  const std::string path = tmp_path("stream_errors.csv");
  for (const std::string& text : cases) {
    write_plain(path, text);
    ReplayData d;
    std::string whole_err, stream_err;
    const bool whole_ok = read_replay_csv(path, d, whole_err);
    stream_rows(path, stream_err);
    EXPECT_FALSE(stream_err.empty()) << text.substr(0, 200);
    if (!whole_ok) EXPECT_EQ(stream_err, whole_err) << text.substr(0, 200);
    else EXPECT_NE(stream_err.find("expected a line of at most"), std::string::npos) << stream_err;
  }
  std::filesystem::remove(path);
}

TEST(ReplayStream, MaxRowsAndTruncatedLastLineOption) {
  const std::string path = tmp_path("stream_opts.csv");
  write_plain(path, long_file(2000, true) + "9,1,2");
  std::string err;
  ReadOptions o;
  o.max_rows = 1500;
  EXPECT_EQ(stream_rows(path, err, nullptr, o).size(), 1500u);
  EXPECT_TRUE(err.empty()) << err;
  o.max_rows = 0;
  o.allow_truncated_last_line = true;
  ReplayInfo info;
  EXPECT_EQ(stream_rows(path, err, &info, o).size(), 2000u);
  EXPECT_TRUE(err.empty()) << err;
  EXPECT_EQ(info.truncated_rows_dropped, 1u);
  std::filesystem::remove(path);
}

TEST(ReplayMagPolicy, MetadataMagHoldAndTheSampleMagnetometerState) {
  ReplayData d;
  std::string err;
  bool hold = true;
  ASSERT_TRUE(parse_replay_csv("t.csv", good_file(), d, err)) << err;
  EXPECT_TRUE(recording_mag_hold(d, hold, err));
  EXPECT_FALSE(hold) << "absent: a stale value is not used (the behaviour before the key existed)";
  ASSERT_TRUE(parse_replay_csv("t.csv", "# mag_hold: true\n" + good_file(), d, err)) << err;
  EXPECT_TRUE(recording_mag_hold(d, hold, err));
  EXPECT_TRUE(hold);
  ASSERT_TRUE(parse_replay_csv("t.csv", "# mag_hold: yes\n" + good_file(), d, err)) << err;
  EXPECT_FALSE(recording_mag_hold(d, hold, err));
  EXPECT_NE(err.find("t.csv: metadata mag_hold: expected true or false, found 'yes'"), std::string::npos) << err;

  ReplayRow r;
  r.mag_uT = {20.0f, 0.0f, -40.0f};
  EXPECT_EQ(sensor_sample(r).mag, ahrs::core::MagState::Fresh);
  r.status = 1u << 1;  // kSampleMagStale
  r.mag_fresh = false;
  EXPECT_EQ(sensor_sample(r).mag, ahrs::core::MagState::Held);
  r.status = 1u << 2;  // kSampleMagOverflow
  EXPECT_EQ(sensor_sample(r).mag, ahrs::core::MagState::Invalid);
}

TEST(ReplayCsvReader, TheStatusColumnsSaturationBitsMarkTheSampleInvalid) {
  ReplayRow r;
  r.mag_uT = {20.0f, 0.0f, -40.0f};
  EXPECT_TRUE(sensor_sample(r).gyr_valid);
  EXPECT_TRUE(sensor_sample(r).acc_valid);
  r.status = 1u << 4;  // kSampleGyrSaturated
  EXPECT_FALSE(sensor_sample(r).gyr_valid);
  EXPECT_TRUE(sensor_sample(r).acc_valid);
  r.status = 1u << 3;  // kSampleAccSaturated
  EXPECT_TRUE(sensor_sample(r).gyr_valid);
  EXPECT_FALSE(sensor_sample(r).acc_valid);
}

TEST(ReplayCsvReader, AnAllZeroMagnetometerIsOneWarningNamingTheFileAndTheFirstRow) {
  const std::string head = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n";
  const std::string text =
      head + "0.5,0,0,0,0,0,9.8,20,0,-40\n0.6,0,0,0,0,0,9.8,0,0,0\n0.7,0,0,0,0,0,9.8,0,0,0\n";
  ReplayData d;
  std::string err;
  ASSERT_TRUE(parse_replay_csv("t.csv", text, d, err)) << err;
  std::size_t n = 0;
  for (const auto& w : d.warnings)
    n += w.text.find(
             "t.csv: the magnetometer columns are exactly 0, 0, 0 on 2 of 3 rows (first: data row 2, t_s = "
             "0.6): no magnetometer") == 0
             ? 1
             : 0;
  EXPECT_EQ(n, 1u);
  // a field that is merely small is no warning
  ReplayData d2;
  ASSERT_TRUE(
      parse_replay_csv("t.csv", head + "0.5,0,0,0,0,0,9.8,0,0,0.01\n0.6,0,0,0,0,0,9.8,0.01,0,0\n", d2, err));
  for (const auto& w : d2.warnings) EXPECT_EQ(w.text.find("magnetometer"), std::string::npos) << w.text;
}
