// ahrs calibrate gyro|accel|mag --from REC.csv[.gz] --out FILE: fits a calibration from a recording
// (core/calibration_fit.hpp) and writes it into a calibration file (firmware/io/calibration_file.hpp),
// keeping the other sections of an existing FILE.
#include <CLI/CLI.hpp>

#include "ahrs/firmware/cli_error.hpp"

#include <cmath>
#include <cstdio>
#include <ctime>
#include <string>
#include <unistd.h>
#include <vector>

#include "ahrs/core/calibration_fit.hpp"
#include "ahrs/firmware/commands.hpp"
#include "ahrs/firmware/io/calibration_file.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"

namespace ahrs::firmware {

namespace {

struct CalibrateOptions {
  std::string sensor, from, out;
  double start_s = 0.0, duration_s = 0.0;  // the part of the recording to use (0 = to the end)
  double min_coverage = 0.5;
};

constexpr const char* kCalibrateHelp =
    "Calibration from a recording (replay CSV, plain or gzip, e.g. from `ahrs run --record`):\n"
    "  gyro   the gyro bias: the device lies still for the whole part used (refused, with the reason, if it moved)\n"
    "  accel  accelerometer offset and scale: hold the device still in six or more distinct poses (each axis up\n"
    "         and down once; 12 or more poses add the cross-axis terms), a few seconds each, moving in between\n"
    "  mag    hard and soft iron: turn the device slowly through all orientations (upside down included)\n"
    "         away from steel and magnets; refused below the coverage threshold\n"
    "The fit goes into --out as its section ([gyro], [accel], [mag]); the other sections of an existing file are\n"
    "kept. `ahrs run/replay/eval --calibration FILE` apply it (see the README, Calibration).\n"
    "Exit codes: 0 written, 1 the fit was refused (the reason is printed), 2 usage or input error.";

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return b;
}

bool in_window(const io::ReplayRow& r, double t0, const CalibrateOptions& o) {
  const double t = r.t_s - t0;
  return t >= o.start_s && (o.duration_s <= 0.0 || t < o.start_s + o.duration_s);
}

void print_fit(const char* what, const core::EllipsoidFit& f, const char* unit) {
  std::printf("%s: offset %.4f %.4f %.4f %s, matrix [[%.5f %.5f %.5f] [%.5f %.5f %.5f] [%.5f %.5f %.5f]]\n", what,
              static_cast<double>(f.offset[0]), static_cast<double>(f.offset[1]), static_cast<double>(f.offset[2]),
              unit, static_cast<double>(f.matrix[0][0]), static_cast<double>(f.matrix[0][1]),
              static_cast<double>(f.matrix[0][2]), static_cast<double>(f.matrix[1][0]),
              static_cast<double>(f.matrix[1][1]), static_cast<double>(f.matrix[1][2]),
              static_cast<double>(f.matrix[2][0]), static_cast<double>(f.matrix[2][1]),
              static_cast<double>(f.matrix[2][2]));
  std::printf("  %zu points, radius after the fit %.3f %s, residual %.4f %s (RMS), coverage %.0f %% of the sphere\n",
              f.n, f.radius, unit, f.residual_rms, unit, 100.0 * f.coverage);
}

// Fits the chosen sensor over the rows; 0 ok (out filled), 1 refused.
int fit_sensor(const CalibrateOptions& o, const io::ReplayData& d, io::CalibrationFile& out) {
  const double t0 = d.rows.empty() ? 0.0 : d.rows.front().t_s;
  if (o.sensor == "gyro") {
    core::RestAccumulator acc;
    for (const io::ReplayRow& r : d.rows)
      if (in_window(r, t0, o)) acc.add(r.gyr_rads, r.acc_ms2);
    const core::GyroBiasFit f = acc.fit();
    std::printf("gyro: %zu samples, bias %.5f %.5f %.5f rad/s (%.3f %.3f %.3f deg/s), std %.5f rad/s, |acc| %.3f\n",
                f.n, static_cast<double>(f.bias_rads[0]), static_cast<double>(f.bias_rads[1]),
                static_cast<double>(f.bias_rads[2]), static_cast<double>(f.bias_rads[0]) * 57.2957795,
                static_cast<double>(f.bias_rads[1]) * 57.2957795, static_cast<double>(f.bias_rads[2]) * 57.2957795,
                f.gyr_std_rads, f.acc_norm_ms2);
    if (!f.ok) return std::fprintf(stderr, "ahrs calibrate gyro: refused: %s\n", f.reason.c_str()), 1;
    out.has_gyro = true;
    out.cal.gyro_bias_rads = f.bias_rads;
    out.gyro_std_rads = f.gyr_std_rads;
    out.gyro_samples = static_cast<long>(f.n);
    return 0;
  }
  if (o.sensor == "accel") {
    core::PoseCollector poses;
    for (const io::ReplayRow& r : d.rows)
      if (in_window(r, t0, o)) (void)poses.add(r.gyr_rads, r.acc_ms2);
    (void)poses.finish();
    const core::EllipsoidFit f = core::fit_accelerometer(poses.poses());
    print_fit("accel", f, "m/s^2");
    if (!f.ok) return std::fprintf(stderr, "ahrs calibrate accel: refused: %s\n", f.reason.c_str()), 1;
    out.has_accel = true;
    out.cal.acc_offset_ms2 = f.offset;
    out.cal.acc_matrix = f.matrix;
    out.accel_residual_ms2 = f.residual_rms;
    out.accel_poses = static_cast<long>(f.n);
    return 0;
  }
  std::vector<core::Vec3d> pts;
  for (const io::ReplayRow& r : d.rows)
    if (in_window(r, t0, o) && r.mag_fresh)
      pts.push_back({static_cast<double>(r.mag_uT[0]), static_cast<double>(r.mag_uT[1]), static_cast<double>(r.mag_uT[2])});
  core::MagFitOptions mo;
  mo.min_coverage = o.min_coverage;
  const core::EllipsoidFit f = core::fit_magnetometer(pts, mo);
  print_fit("mag", f, "uT");
  if (!f.ok) return std::fprintf(stderr, "ahrs calibrate mag: refused: %s\n", f.reason.c_str()), 1;
  if (f.radius < 25.0 || f.radius > 65.0)
    std::fprintf(stderr, "ahrs calibrate mag: note: the field after the fit is %.1f uT; the earth's is 25-65 uT "
                 "(a magnet or steel nearby?)\n", f.radius);
  out.has_mag = true;
  out.cal.mag_offset_uT = f.offset;
  out.cal.mag_matrix = f.matrix;
  out.mag_field_uT = f.radius;
  out.mag_residual_uT = f.residual_rms;
  out.mag_coverage = f.coverage;
  out.mag_samples = static_cast<long>(f.n);
  return 0;
}

}  // namespace

int cmd_calibrate(int argc, char** argv) {
  CalibrateOptions o;
  CLI::App app{kCalibrateHelp, argv[0]};
  app.add_option("sensor", o.sensor, "gyro | accel | mag")->required()->check(CLI::IsMember({"gyro", "accel", "mag"}));
  app.add_option("--from", o.from, "the recording (replay CSV, plain or gzip)")->required();
  app.add_option("--out", o.out, "the calibration file to write (other sections of an existing file are kept)")->required();
  app.add_option("--start", o.start_s, "use the recording from this many seconds after its first row (default 0)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--duration", o.duration_s, "use this many seconds (default 0: to the end)")->check(CLI::NonNegativeNumber);
  app.add_option("--min-coverage", o.min_coverage, "mag: the fraction of the sphere of directions required (default 0.5)")
      ->check(CLI::Range(0.0, 1.0));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli_parse_error(app, e, argv[0]);
  }
  std::string err;
  io::CalibrationFile file;
  if (::access(o.out.c_str(), F_OK) == 0 && !io::load_calibration_file(o.out, file, err)) {
    std::fprintf(stderr, "%s: --out %s exists and is not a calibration file this program reads: %s\n", argv[0],
                 o.out.c_str(), err.c_str());
    return 2;
  }
  io::ReplayData d;
  if (!io::read_replay_csv(o.from, d, err)) {
    std::fprintf(stderr, "%s: %s\n", argv[0], err.c_str());
    return 2;
  }
  const int rc = fit_sensor(o, d, file);
  if (rc != 0) return rc;
  const std::string* src = d.meta("source");
  file.bus = src != nullptr ? *src : "recording " + o.from;
  file.date = utc_now();
  if (!io::save_calibration_file(o.out, file, err)) {
    std::fprintf(stderr, "%s: %s\n", argv[0], err.c_str());
    return 1;
  }
  std::printf("written: [%s] in %s\n", o.sensor.c_str(), o.out.c_str());
  return 0;
}

}  // namespace ahrs::firmware
