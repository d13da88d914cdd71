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
  EXPECT_EQ(
      error_of("format_version = 1\n[baro]\nx = 1\n"),
      "cal.toml:2:2: unknown key 'baro' (known: format_version, accel, device, gyro, gyro_temperature, mag)");
  EXPECT_EQ(error_of("format_version = 1\n[mag]\ncoverage = 1.5\n"), "cal.toml:3:12: mag.coverage: 1.5 is out of range [0, 1]");
}

namespace {
const std::string kTemp =
    "format_version = 1\n"
    "[gyro_temperature]\n"
    "order = 1\n"
    "ref_degC = 35.0\n"
    "range_degC = [20.0, 50.0]\n"
    "coeff_x = [0.005, 0.00035]\n"
    "coeff_y = [-0.008, -0.0005]\n"
    "coeff_z = [0.005, 0.00017]\n";
}  // namespace

TEST(CalibrationFile, GyroTemperatureTableRoundTrips) {
  for (const int order : {1, 3}) {
    CalibrationFile a;
    a.has_gyro_temp = true;
    ahrs::core::GyroTempModel& m = a.cal.gyro_temp;
    m.enabled = true;
    m.order = order;
    m.ref_degC = 34.5f;
    m.lo_degC = 19.25f;
    m.hi_degC = 49.75f;
    m.coeff[0] = {0.005f, -0.008f, 0.004f};
    m.coeff[1] = {3.5e-4f, -5.2e-4f, 1.7e-4f};
    if (order == 3) m.coeff[2] = {1e-6f, 0.0f, -2e-6f}, m.coeff[3] = {3e-8f, -1e-8f, 0.0f};
    a.gyro_temp_terms = {order + 1, order + 1, order + 1};
    a.gyro_temp_residual_rads = {1.2e-4f, 1.3e-4f, 1.1e-4f};
    a.gyro_temp_points = 1200;
    CalibrationFile b;
    std::string err;
    const std::string text = format_calibration(a);
    ASSERT_TRUE(parse_calibration_text("t.toml", text, b, err)) << err << "\n" << text;
    EXPECT_TRUE(b.has_gyro_temp);
    EXPECT_TRUE(b.cal.gyro_temp.enabled);
    EXPECT_EQ(b.cal.gyro_temp.order, order);
    EXPECT_EQ(b.cal.gyro_temp.ref_degC, m.ref_degC);
    EXPECT_EQ(b.cal.gyro_temp.lo_degC, m.lo_degC);
    EXPECT_EQ(b.cal.gyro_temp.hi_degC, m.hi_degC);
    for (std::size_t k = 0; k < 4; ++k)
      for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(b.cal.gyro_temp.coeff[k][i], m.coeff[k][i]) << k << i;
    EXPECT_EQ(b.gyro_temp_points, 1200);
    EXPECT_EQ(b.gyro_temp_residual_rads[1], 1.3e-4f);
    EXPECT_EQ(format_calibration(b), text);
    EXPECT_NE(describe_calibration("t.toml", b).find("[gyro_temperature] ("), std::string::npos);
  }
  CalibrationFile c;
  std::string err;
  ASSERT_TRUE(parse_calibration_text("cal.toml", kTemp, c, err)) << err;
  EXPECT_TRUE(c.cal.gyro_temp.enabled);
  EXPECT_FALSE(c.has_gyro);
}

TEST(CalibrationFile, BadGyroTemperatureTablesAreRefusedWithFileAndLine) {
  auto with = [](const std::string& from, const std::string& to) {
    std::string t = kTemp;
    const auto at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return t.replace(at, from.size(), to);
  };
  EXPECT_EQ(error_of(with("order = 1", "order = 2")),
            "cal.toml:3:9: gyro_temperature.order: expected 1 (linear) or 3 (cubic)");
  EXPECT_EQ(error_of(with("ref_degC = 35.0", "ref_degC = nan")),
            "cal.toml:4:12: gyro_temperature.ref_degC: the value is not finite");
  EXPECT_EQ(error_of(with("range_degC = [20.0, 50.0]", "range_degC = [50.0, 20.0]")),
            "cal.toml:5:14: gyro_temperature.range_degC: expected -60 <= low < high <= 150 [deg C]");
  EXPECT_EQ(error_of(with("coeff_y = [-0.008, -0.0005]", "coeff_y = [-0.008, \"x\"]")),
            "cal.toml:7:11: gyro_temperature.coeff_y: element 1: expected a number");
  EXPECT_EQ(
      error_of(with("coeff_z = [0.005, 0.00017]", "coeff_z = [0.005, 0.00017, 0, 0]")),
      "cal.toml:2:1: gyro_temperature: order 1 needs 2 coefficients per axis (coeff_x, coeff_y, coeff_z), "
      "found 4");
  EXPECT_EQ(error_of(with("coeff_z = [0.005, 0.00017]\n", "")),
            "cal.toml:2:1: gyro_temperature.coeff_z is missing");
  EXPECT_EQ(error_of(with("ref_degC = 35.0", "ref_degC = 55.0")),
            "cal.toml:2:1: gyro_temperature: the reference must lie inside the range");
  // 0.5 rad/s per deg C over 15 deg C: 7.5 rad/s at the edge
  EXPECT_EQ(error_of(with("coeff_x = [0.005, 0.00035]", "coeff_x = [0.005, 0.5]")),
            "cal.toml:2:1: gyro_temperature: the bias exceeds 1 rad/s (57 deg/s) inside the range");
  EXPECT_EQ(
      error_of(with("order = 1", "order = 1\nslope = 3")),
      "cal.toml:4:1: unknown key 'gyro_temperature.slope' (known in [gyro_temperature]: coeff_x, coeff_y, "
      "coeff_z, order, points, range_degC, ref_degC, residual_rads)");
}
