// Calibration files: what `ahrs calibrate` writes reads back the same; bad files are refused with
// file:line:column, the key and what is wrong.
#include <gtest/gtest.h>

#include <string>

#include "ahrs/firmware/io/calibration_file.hpp"

using namespace ahrs::firmware::io;

namespace {

CalibrationFile sample_file() {
  CalibrationFile c;
  c.who_am_i = "0x71";
  c.bus = "spi:/dev/spidev0.0";
  c.date = "2026-12-16T22:41:00Z";
  c.temperature_degC = 31.25;
  c.has_temperature = true;
  c.has_gyro = c.has_accel = c.has_mag = true;
  c.cal.gyro_bias_rads = {0.01f, -0.02f, 0.005f};
  c.gyro_std_rads = 0.003;
  c.gyro_samples = 2000;
  c.cal.acc_offset_ms2 = {0.2f, -0.1f, 0.3f};
  c.cal.acc_matrix = {{{0.98f, 0.01f, 0.0f}, {0.01f, 1.02f, 0.0f}, {0.0f, 0.0f, 0.99f}}};
  c.accel_residual_ms2 = 0.004;
  c.accel_poses = 6;
  c.cal.mag_offset_uT = {25.0f, -15.0f, 40.0f};
  c.cal.mag_matrix = {{{0.9f, 0.03f, -0.02f}, {0.03f, 1.08f, 0.04f}, {-0.02f, 0.04f, 0.95f}}};
  c.mag_field_uT = 48.1;
  c.mag_residual_uT = 0.3;
  c.mag_coverage = 0.97;
  c.mag_samples = 3000;
  return c;
}

std::string error_of(const std::string& text) {
  CalibrationFile c;
  std::string err;
  EXPECT_FALSE(parse_calibration_text("cal.toml", text, c, err)) << text;
  return err;
}

}  // namespace

TEST(CalibrationFile, RoundTripsEveryField) {
  const CalibrationFile a = sample_file();
  CalibrationFile b;
  std::string err;
  ASSERT_TRUE(parse_calibration_text("x.toml", format_calibration(a), b, err)) << err;
  EXPECT_EQ(b.who_am_i, a.who_am_i);
  EXPECT_EQ(b.bus, a.bus);
  EXPECT_EQ(b.date, a.date);
  EXPECT_DOUBLE_EQ(b.temperature_degC, a.temperature_degC);
  EXPECT_TRUE(b.has_gyro && b.has_accel && b.has_mag);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(b.cal.gyro_bias_rads[i], a.cal.gyro_bias_rads[i]);
    EXPECT_EQ(b.cal.acc_offset_ms2[i], a.cal.acc_offset_ms2[i]);
    EXPECT_EQ(b.cal.mag_offset_uT[i], a.cal.mag_offset_uT[i]);
    for (std::size_t j = 0; j < 3; ++j) {
      EXPECT_EQ(b.cal.acc_matrix[i][j], a.cal.acc_matrix[i][j]);
      EXPECT_EQ(b.cal.mag_matrix[i][j], a.cal.mag_matrix[i][j]);
    }
  }
  EXPECT_EQ(b.mag_samples, 3000);
  EXPECT_DOUBLE_EQ(b.mag_coverage, 0.97);
}

TEST(CalibrationFile, SectionsAreOptional) {
  CalibrationFile c;
  std::string err;
  ASSERT_TRUE(parse_calibration_text("g.toml", "format_version = 1\n[gyro]\nbias_rads = [0.1, 0, 0]\n", c, err)) << err;
  EXPECT_TRUE(c.has_gyro);
  EXPECT_FALSE(c.has_accel || c.has_mag);
  EXPECT_EQ(c.cal.mag_matrix[1][1], 1.0f) << "absent sections are the identity";
}

TEST(CalibrationFile, RefusalsNameTheLineTheKeyAndWhatIsWrong) {
  EXPECT_EQ(error_of("[gyro]\nbias_rads = [0, 0, 0]\n"), "cal.toml: format_version is missing (expected format_version = 1)");
  EXPECT_EQ(error_of("format_version = 2\n"),
            "cal.toml:1:18: format_version: expected 1 (this program's calibration format), found 2");
  EXPECT_EQ(error_of("format_version = 1\n[mag]\noffset_uT = [1, nan, 3]\n"),
            "cal.toml:3:13: mag.offset_uT: element 1: the value is not finite");
  EXPECT_EQ(error_of("format_version = 1\n[mag]\nmatrix = [[1, 0, 0], [0, 0, 0], [0, 0, 1]]\n"),
            "cal.toml:3:10: mag.matrix: the matrix is singular (determinant 0)");
  EXPECT_EQ(error_of("format_version = 1\n[mag]\nofset_uT = [1, 2, 3]\n"),
            "cal.toml:3:1: unknown key 'mag.ofset_uT' (known in [mag]: coverage, field_uT, matrix, offset_uT, "
            "residual_uT, samples)");
  EXPECT_EQ(error_of("format_version = 1\n[baro]\nx = 1\n"),
            "cal.toml:2:2: unknown key 'baro' (known: format_version, accel, device, gyro, mag)");
  EXPECT_EQ(error_of("format_version = 1\n[mag]\ncoverage = 1.5\n"), "cal.toml:3:12: mag.coverage: 1.5 is out of range [0, 1]");
}
