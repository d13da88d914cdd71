// io::parse_calibration_text on arbitrary TOML. A failure names the file; a success holds finite
// corrections only (the header says: a non-finite value is an error), and format_calibration ->
// parse_calibration_text -> format_calibration gives the same text. A [gyro_temperature] model that
// parses is usable (validate_gyro_temp) and finite everywhere, inside and outside its range; the
// fit (core::fit_gyro_temperature) on points sampled from it, and on points made of the input's
// bytes, is refused or finite and usable, never non-finite or singular.
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "ahrs/core/gyro_temperature.hpp"
#include "ahrs/firmware/io/calibration_file.hpp"
#include "fuzz_check.hpp"
#include "targets.hpp"

namespace ahrs::fuzz {

namespace {

void finite(const core::Vec3f& v, const char* what) {
  for (float x : v) AHRS_FUZZ_CHECK(std::isfinite(x), std::string(what) + " not finite");
}
void finite(const core::Mat3f& m, const char* what) {
  for (const auto& row : m) finite(row, what);
}

void check_fit(const std::vector<core::GyroTempPoint>& pts, const char* what) {
  const core::GyroTempFit f = core::fit_gyro_temperature(pts);
  if (!f.ok) {
    AHRS_FUZZ_CHECK(!f.reason.empty(), std::string(what) + ": a refused fit without a reason");
    return;
  }
  AHRS_FUZZ_CHECK(core::validate_gyro_temp(f.model)[0] == '\0',
                  std::string(what) + ": the fit is not usable");
  for (const core::Vec3f& c : f.model.coeff) finite(c, what);
  for (const double r : f.residual_rads) AHRS_FUZZ_CHECK(std::isfinite(r), std::string(what) + ": residual");
}

// The model as parsed: finite inside, at and beyond the edges; the fit on points sampled from it.
void check_gyro_temp(const core::GyroTempModel& m) {
  AHRS_FUZZ_CHECK(core::validate_gyro_temp(m)[0] == '\0', "a parsed [gyro_temperature] is not usable");
  std::vector<core::GyroTempPoint> pts;
  for (int i = -4; i <= 36; ++i) {
    const float t = m.lo_degC + (m.hi_degC - m.lo_degC) * static_cast<float>(i) / 32.0f;
    int side = 0;
    const core::Vec3f b = core::gyro_temp_bias(m, t, side);
    finite(b, "gyro_temp_bias");
    core::GyroTempPoint p;
    p.temp_degC = static_cast<double>(t);
    for (std::size_t a = 0; a < 3; ++a) p.bias_rads[a] = static_cast<double>(b[a]);
    if (side == 0) pts.push_back(p);
  }
  check_fit(pts, "the fit of a parsed model");
}

// Points made of the raw bytes (4 doubles each: temperature, bias x, y, z), at most 64.
void fit_raw_points(const std::uint8_t* data, std::size_t size) {
  std::vector<core::GyroTempPoint> pts;
  for (std::size_t off = 0; off + 32 <= size && pts.size() < 64; off += 32) {
    double v[4];
    std::memcpy(v, data + off, sizeof v);
    core::GyroTempPoint p;
    p.temp_degC = v[0];
    p.bias_rads = {v[1], v[2], v[3]};
    pts.push_back(p);
  }
  check_fit(pts, "the fit of the input's bytes");
}

}  // namespace

int fuzz_calibration(const std::uint8_t* data, std::size_t size) {
  namespace io = firmware::io;
  const std::string name = "fuzz.cal";
  const std::string text(reinterpret_cast<const char*>(data), size);
  fit_raw_points(data, size);
  io::CalibrationFile c;
  std::string err;
  if (!io::parse_calibration_text(name, text, c, err)) {
    AHRS_FUZZ_CHECK(err.rfind(name + ":", 0) == 0, "error does not name the file: '" + err + "'");
    return 0;
  }
  finite(c.cal.gyro_bias_rads, "gyro bias");
  finite(c.cal.acc_offset_ms2, "accel offset");
  finite(c.cal.acc_matrix, "accel matrix");
  finite(c.cal.mag_offset_uT, "mag offset");
  finite(c.cal.mag_matrix, "mag matrix");
  if (c.has_gyro_temp) check_gyro_temp(c.cal.gyro_temp);
  const std::string once = io::format_calibration(c);
  io::CalibrationFile d;
  std::string err2;
  AHRS_FUZZ_CHECK(io::parse_calibration_text("formatted", once, d, err2),
                  "the formatted calibration does not parse: " + err2 + "\n" + once);
  const std::string twice = io::format_calibration(d);
  AHRS_FUZZ_CHECK(once == twice, "format -> parse -> format differs:\n" + once + "\n---\n" + twice);
  return 0;
}

}  // namespace ahrs::fuzz
