// io::parse_calibration_text on arbitrary TOML. A failure names the file; a success holds finite
// corrections only (the header says: a non-finite value is an error), and format_calibration ->
// parse_calibration_text -> format_calibration gives the same text.
#include <cmath>
#include <string>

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

}  // namespace

int fuzz_calibration(const std::uint8_t* data, std::size_t size) {
  namespace io = firmware::io;
  const std::string name = "fuzz.cal";
  const std::string text(reinterpret_cast<const char*>(data), size);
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
