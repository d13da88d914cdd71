// ahrs calibrate gyro|accel|mag|gyro-temperature (--from REC.csv[.gz] | --device DEV) --out FILE: fits a
// calibration (core/calibration_fit.hpp, core/gyro_temperature.hpp) from a recording or from a live capture
// on a device (opened as `ahrs run` opens it: firmware/run devices + pipeline, the loop's samples seen
// through a SampleObserver) and
// writes it into a calibration file (firmware/io/calibration_file.hpp), keeping the other sections of
// an existing FILE. SIGINT / SIGTERM end a live capture without writing anything.
#include <CLI/CLI.hpp>

#include "ahrs/firmware/cli_error.hpp"

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <string>
#include <unistd.h>
#include <vector>

#include "ahrs/core/calibration_fit.hpp"
#include "ahrs/core/gyro_temperature.hpp"
#include "ahrs/firmware/commands.hpp"
#include "ahrs/firmware/io/calibration_file.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/devices.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/run/pipeline.hpp"
#include "ahrs/firmware/run/sim_device.hpp"

namespace ahrs::firmware {

namespace {

constexpr int kExitInterrupted = 130;  // 128 + SIGINT, as a shell reports it

struct CalibrateOptions {
  std::string sensor, from, device, out;
  double start_s = 0.0, duration_s = 0.0;  // the part of the recording / the capture to use (0 = default)
  double min_coverage = 0.5;
  // --device
  double sample_rate_hz = 200.0;
  double synthetic_rest_s = 0.0;
  std::string synthetic_motion = "default";
  std::uint64_t seed = 1;
  bool realtime = false;
  run::SimErrorArgs sim;
};

constexpr const char* kCalibrateHelp =
    "Calibration from a recording (--from: a replay CSV, plain or gzip, e.g. from `ahrs run --record`) or live\n"
    "from a device (--device, as in `ahrs run`: guided prompts, progress and coverage on stderr while it captures):\n"
    "  gyro   the gyro bias: the device lies still for the whole part used (refused, with the reason, if it moved)\n"
    "  accel  accelerometer offset and scale: hold the device still in six or more distinct poses (each axis up\n"
    "         and down once; 12 or more poses add the cross-axis terms), a few seconds each, moving in between\n"
    "  mag    hard and soft iron: turn the device slowly through all orientations (upside down included)\n"
    "         away from steel and magnets; refused below the coverage threshold\n"
    "  gyro-temperature  the gyro bias over the die temperature: the device rests while it warms up\n"
    "         (start it cold: power it on after a night outside, or warm it with the hand off it).\n"
    "         Every 1 s still window (as `gyro` judges rest; moving windows are skipped) gives a\n"
    "         point (temperature, bias); linear and cubic least-squares fits per axis, the cubic kept\n"
    "         only when its largest per-axis residual RMS is below 0.8x the linear one's and lower by\n"
    "         more than 0.003 deg/s. Refused below 10 deg C of temperature range (exit 2) or 8 still\n"
    "         windows (exit 1). Needs a die temperature: a live device, or --from a recording with a\n"
    "         temp_degC column (`ahrs run --record` writes none: refused with the reason). Writes\n"
    "         [gyro_temperature], which `ahrs run` applies as bias(T) of every sample in place of\n"
    "         [gyro] bias_rads (outside the range: the edge value, said in the summary)\n"
    "The fit goes into --out as its section ([gyro], [accel], [mag]); the other sections of an existing file are\n"
    "kept, and the file is replaced atomically (a new file renamed over it). `ahrs run/replay/eval --calibration\n"
    "FILE` apply it (see docs/calibration.md). A live capture lasts --duration seconds (default: gyro 10,\n"
    "accel 90, mag 60, gyro-temperature 1200); Ctrl-C (SIGINT) or SIGTERM ends it without writing anything.\n"
    "Exit codes: 0 written, 1 the fit was refused (the reason is printed) or the device failed, 2 usage or input\n"
    "error (gyro-temperature: also a temperature range under 10 deg C, with the reason), 130 interrupted\n"
    "(nothing written).";

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return b;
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

// What the fits need, fed row by row from a recording or sample by sample from a device (sensor
// frame, uncorrected).
class Capture {
 public:
  explicit Capture(std::string sensor) : sensor_(std::move(sensor)) {}
  void reserve_mag(std::size_t n) { mag_.reserve(n); }
  // True when this sample completed a new distinct accelerometer pose.
  bool add(const core::Vec3f& gyr, const core::Vec3f& acc, const core::Vec3f& mag, bool mag_fresh, float temp_degC) {
    ++n_;
    temp_sum_ += static_cast<double>(temp_degC);
    if (sensor_ == "gyro") rest_.add(gyr, acc);
    if (sensor_ == "gyro-temperature") temp_.add(gyr, acc, temp_degC);
    if (sensor_ == "accel") return poses_.add(gyr, acc);
    if (sensor_ == "mag" && mag_fresh) {
      const core::Vec3d m{static_cast<double>(mag[0]), static_cast<double>(mag[1]), static_cast<double>(mag[2])};
      for (std::size_t i = 0; i < 3; ++i) {
        lo_[i] = mag_.empty() ? m[i] : std::min(lo_[i], m[i]);
        hi_[i] = mag_.empty() ? m[i] : std::max(hi_[i], m[i]);
      }
      mag_.push_back(m);
    }
    return false;
  }
  // The coverage so far, about the middle of the box the field samples span (the hard iron is not
  // known before the fit; the fit's own coverage uses its centre).
  [[nodiscard]] double coverage_so_far() const {
    if (mag_.empty()) return 0.0;
    return core::direction_coverage(mag_, {0.5 * (lo_[0] + hi_[0]), 0.5 * (lo_[1] + hi_[1]), 0.5 * (lo_[2] + hi_[2])});
  }
  [[nodiscard]] std::size_t samples() const noexcept { return n_; }
  [[nodiscard]] std::size_t mag_samples() const noexcept { return mag_.size(); }
  [[nodiscard]] double mean_temp_degC() const noexcept { return n_ ? temp_sum_ / static_cast<double>(n_) : 0.0; }
  [[nodiscard]] const core::RestAccumulator& rest() const noexcept { return rest_; }
  [[nodiscard]] core::GyroTempCollector& temperature() noexcept { return temp_; }
  [[nodiscard]] const core::GyroTempCollector& temperature() const noexcept { return temp_; }
  [[nodiscard]] core::PoseCollector& poses() noexcept { return poses_; }
  [[nodiscard]] const std::vector<core::Vec3d>& mag() const noexcept { return mag_; }
  [[nodiscard]] const std::string& sensor() const noexcept { return sensor_; }

 private:
  std::string sensor_;
  core::RestAccumulator rest_;
  core::GyroTempCollector temp_;  // 200-sample windows (1 s at the default 200 Hz)
  core::PoseCollector poses_;
  std::vector<core::Vec3d> mag_;
  core::Vec3d lo_{}, hi_{};
  std::size_t n_ = 0;
  double temp_sum_ = 0.0;
};

int fit_gyro(const Capture& c, io::CalibrationFile& out) {
  const core::GyroBiasFit f = c.rest().fit();
  if (!f.ok)
    return std::fprintf(stderr, "ahrs calibrate gyro: refused: %s\n", f.reason.c_str()), 1;  // nothing fitted
  std::printf(
      "gyro: %zu samples, bias %.5f %.5f %.5f rad/s (%.3f %.3f %.3f deg/s), std %.5f rad/s, |acc| %.3f\n",
      f.n, static_cast<double>(f.bias_rads[0]), static_cast<double>(f.bias_rads[1]),
      static_cast<double>(f.bias_rads[2]), static_cast<double>(f.bias_rads[0]) * 57.2957795,
      static_cast<double>(f.bias_rads[1]) * 57.2957795, static_cast<double>(f.bias_rads[2]) * 57.2957795,
      f.gyr_std_rads, f.acc_norm_ms2);
  out.has_gyro = true;
  out.cal.gyro_bias_rads = f.bias_rads;
  out.gyro_std_rads = f.gyr_std_rads;
  out.gyro_samples = static_cast<long>(f.n);
  return 0;
}

int fit_accel(Capture& c, io::CalibrationFile& out) {
  (void)c.poses().finish();
  const core::EllipsoidFit f = core::fit_accelerometer(c.poses().poses());
  if (!f.ok)
    return std::fprintf(stderr, "ahrs calibrate accel: refused: %s\n", f.reason.c_str()),
           1;  // nothing fitted
  print_fit("accel", f, "m/s^2");
  out.has_accel = true;
  out.cal.acc_offset_ms2 = f.offset;
  out.cal.acc_matrix = f.matrix;
  out.accel_residual_ms2 = f.residual_rms;
  out.accel_poses = static_cast<long>(f.n);
  return 0;
}

int fit_mag(const CalibrateOptions& o, const Capture& c, io::CalibrationFile& out) {
  core::MagFitOptions mo;
  mo.min_coverage = o.min_coverage;
  const core::EllipsoidFit f = core::fit_magnetometer(c.mag(), mo);
  if (!f.ok)
    return std::fprintf(stderr, "ahrs calibrate mag: refused: %s\n", f.reason.c_str()), 1;  // nothing fitted
  print_fit("mag", f, "uT");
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

constexpr double kRadToDeg = 57.29577951308232;

int fit_gyro_temperature(const Capture& c, io::CalibrationFile& out) {
  const core::GyroTempCollector& col = c.temperature();
  if (col.points().empty() && col.no_temperature_windows() > 0)
    return std::fprintf(stderr,
                        "ahrs calibrate gyro-temperature: refused: the samples carry no die temperature (the "
                        "recording has no temp_degC column; `ahrs run --record` writes none): capture live "
                        "with --device\n"),
           1;
  const core::GyroTempFit f = core::fit_gyro_temperature(col.points());
  if (!f.ok)
    return std::fprintf(stderr,
                        "ahrs calibrate gyro-temperature: refused: %s (%zu still windows, %zu moving)\n",
                        f.reason.c_str(), col.points().size(), col.moving_windows()),
           f.too_narrow ? 2 : 1;  // too narrow a range: exit 2, as the help says
  const core::GyroTempModel& m = f.model;
  std::printf(
      "gyro-temperature: %zu still windows (%zu moving skipped) over %.2f to %.2f deg C (%.1f deg C wide)\n",
      f.points, col.moving_windows(), f.lo_degC, f.hi_degC, f.hi_degC - f.lo_degC);
  std::printf(
      "  model %s (residual RMS, largest axis: linear %.4f deg/s, cubic %.4f deg/s), reference %.2f deg C\n",
      m.order == 3 ? "cubic" : "linear", f.linear_residual_rads * kRadToDeg,
      f.cubic_residual_rads * kRadToDeg, static_cast<double>(m.ref_degC));
  for (std::size_t ax = 0; ax < 3; ++ax) {
    int side = 0;
    const double b_lo = static_cast<double>(core::gyro_temp_bias(m, m.lo_degC, side)[ax]) * kRadToDeg;
    const double b_hi = static_cast<double>(core::gyro_temp_bias(m, m.hi_degC, side)[ax]) * kRadToDeg;
    std::printf(
        "  %c: bias %.4f deg/s at %.1f deg C, %.4f at %.1f, slope at the reference %.5f deg/s per deg C, "
        "residual %.4f deg/s\n",
        "xyz"[ax], b_lo, static_cast<double>(m.lo_degC), b_hi, static_cast<double>(m.hi_degC),
        static_cast<double>(m.coeff[1][ax]) * kRadToDeg, f.residual_rads[ax] * kRadToDeg);
  }
  out.has_gyro_temp = true;
  out.cal.gyro_temp = m;
  out.gyro_temp_terms = {m.order + 1, m.order + 1, m.order + 1};
  out.gyro_temp_residual_rads = {static_cast<float>(f.residual_rads[0]),
                                 static_cast<float>(f.residual_rads[1]),
                                 static_cast<float>(f.residual_rads[2])};
  out.gyro_temp_points = static_cast<long>(f.points);
  return 0;
}

// Fits the chosen sensor from the capture; 0 ok (out filled), 1 refused.
int fit_sensor(const CalibrateOptions& o, Capture& c, io::CalibrationFile& out) {
  if (o.sensor == "gyro") return fit_gyro(c, out);
  if (o.sensor == "gyro-temperature") return fit_gyro_temperature(c, out);
  if (o.sensor == "accel") return fit_accel(c, out);
  return fit_mag(o, c, out);
}

// --from: the rows of the window [start, start + duration) of the recording. 0, or the exit code.
int capture_recording(const char* prog, const CalibrateOptions& o, Capture& c, std::string& bus) {
  io::ReplayData d;
  std::string err;
  if (!io::read_replay_csv(o.from, d, err)) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(err).c_str());
    return 2;
  }
  const double t0 = d.rows.empty() ? 0.0 : d.rows.front().t_s;
  for (const io::ReplayRow& r : d.rows) {
    const double t = r.t_s - t0;
    if (t >= o.start_s && (o.duration_s <= 0.0 || t < o.start_s + o.duration_s))
      (void)c.add(r.gyr_rads, r.acc_ms2, r.mag_uT, r.mag_fresh, r.temp_degC);  // nan without temp_degC
  }
  const std::string* src = d.meta("source");
  bus = src != nullptr ? *src : "recording " + o.from;
  return 0;
}

// ---- live capture ----------------------------------------------------------------------------

run::LoopSignals g_signals;
extern "C" void on_calibrate_signal(int) { g_signals.stop = 1; }

bool install_signals() {
  struct sigaction sa {};
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: a blocking wait returns and the loop sees the flag
  sa.sa_handler = on_calibrate_signal;
  if (sigaction(SIGINT, &sa, nullptr) != 0 || sigaction(SIGTERM, &sa, nullptr) != 0) return false;
  sa.sa_handler = SIG_IGN;
  return sigaction(SIGPIPE, &sa, nullptr) == 0;
}

const char* prompt(const std::string& sensor) {
  if (sensor == "gyro-temperature")
    return "Put the board down on something steady, cold (just powered on), and do not touch it while it\n"
           "warms up (no fan on it; a boat at the dock, a robot or a drone on the bench). The wider the\n"
           "temperature range the better: 10 deg C at least.";
  if (sensor == "gyro")
    return "Put the board down on something steady and do not touch it (no fan, no vibration) until the capture ends.";
  if (sensor == "accel")
    return "Hold the board still in six or more poses, a few seconds each, moving it in between: each face up once\n"
           "(z up, z down, x up, x down, y up, y down; 12 poses or more add the cross-axis terms). Resting it against\n"
           "a box edge is steadier than holding it in the hand.";
  return "Turn the board slowly through all orientations (upside down and on every edge too), away from steel,\n"
         "magnets, motors and cables carrying current. The coverage below should pass the threshold.";
}

// The loop's samples (sensor frame: identity mount, no calibration) into the capture, with the
// progress on stderr: a line updated in place on a terminal, one every 5 s of sample time otherwise.
class LiveCapture final : public run::SampleObserver {
 public:
  LiveCapture(Capture& c, const CalibrateOptions& o, double duration_s)
      : c_(c), o_(o), duration_s_(duration_s), tty_(isatty(STDERR_FILENO) != 0) {}
  void on_sample(const core::ConditionedSample& s, const core::Output&) noexcept override {
    if (s.first) t0_ns_ = s.t_ns;
    const double t = static_cast<double>(s.t_ns - t0_ns_) * 1e-9;
    temp_now_ = s.temp_degC;
    if (c_.add(s.in.gyr_rads, s.in.acc_ms2, s.in.mag_uT, s.in.mag_fresh, s.temp_degC)) {
      const core::Vec3d& p = c_.poses().poses().back();
      std::fprintf(stderr, "%s  pose %zu held: acc %.2f %.2f %.2f m/s^2 - turn the board to another face\n",
                   tty_ ? "\r\033[K" : "", c_.poses().poses().size(), p[0], p[1], p[2]);
    }
    if (t >= next_s_) {
      next_s_ = t + (tty_ ? 0.5 : c_.sensor() == "gyro-temperature" ? 30.0 : 5.0);
      progress(t);
    }
  }
  void done() const {
    if (tty_) std::fputc('\n', stderr);
  }

 private:
  void progress(double t) const {
    std::fprintf(stderr, "%s  %5.1f / %.0f s: ", tty_ ? "\r\033[K" : "", t, duration_s_);
    if (c_.sensor() == "gyro-temperature") {
      const core::GyroTempCollector& col = c_.temperature();
      const auto& p = col.points();
      double lo = p.empty() ? 0.0 : p.front().temp_degC, hi = lo;
      for (const core::GyroTempPoint& q : p) lo = std::min(lo, q.temp_degC), hi = std::max(hi, q.temp_degC);
      std::fprintf(stderr, "%zu still windows, %zu moving; die temperature %.2f deg C now", p.size(),
                   col.moving_windows(), static_cast<double>(temp_now_));
      if (!p.empty())
        std::fprintf(stderr, ", still windows over %.2f to %.2f (%.1f of 10 deg C needed)", lo, hi, hi - lo);
    } else if (c_.sensor() == "gyro") {
      const core::GyroBiasFit f = c_.rest().fit();
      const double limit = core::RestFitOptions{}.max_gyr_std_rads;
      std::fprintf(stderr, "%zu samples, gyro std %.4f rad/s (%s %.3f%s), bias so far %.3f %.3f %.3f deg/s",
                   f.n, f.gyr_std_rads, f.gyr_std_rads <= limit ? "within the limit" : "above the limit",
                   limit, f.gyr_std_rads <= limit ? "" : ": it moves, the fit would be refused",
                   static_cast<double>(f.bias_rads[0]) * 57.2957795,
                   static_cast<double>(f.bias_rads[1]) * 57.2957795,
                   static_cast<double>(f.bias_rads[2]) * 57.2957795);
    } else if (c_.sensor() == "accel") {
      std::fprintf(stderr, "%zu distinct poses held (6 needed, 12 for the cross-axis terms)", c_.poses().poses().size());
    } else {
      std::fprintf(stderr, "%zu field samples, coverage %.0f %% of the sphere of directions (%.0f %% needed)",
                   c_.mag_samples(), 100.0 * c_.coverage_so_far(), 100.0 * o_.min_coverage);
    }
    if (!tty_) std::fputc('\n', stderr);
  }

  Capture& c_;
  const CalibrateOptions& o_;
  double duration_s_;
  bool tty_;
  std::int64_t t0_ns_ = 0;
  double next_s_ = 0.0;
  float temp_now_ = 0.0f;
};

// The run configuration of a capture: the device as `ahrs run` opens it, sensor frame (identity
// mount, no calibration), fresh magnetometer samples only, no telemetry. "" or the usage error.
std::string capture_config(const CalibrateOptions& o, double duration_s, run::RunConfig& cfg) {
  cfg.estimator = io::default_params();
  std::string err = run::parse_device(o.device, cfg.device);
  if (!err.empty()) return "--device: " + err;
  if (!(err = run::check_range(o.sample_rate_hz, run::ranges::kSampleRateHz)).empty() ||
      !(err = run::check_chip_rate(o.sample_rate_hz)).empty())
    return "--sample-rate: " + err;
  if (!(err = run::parse_sim_errors(o.sim, cfg.sim_errors)).empty()) return err;
  if (o.realtime && !cfg.device.simulated()) return "--realtime applies to simulated devices only";
  cfg.protocols.names.clear();
  cfg.mount = core::Mat3f{{{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}};
  cfg.mag_hold = false;
  cfg.sample_rate_hz = o.sample_rate_hz;
  cfg.duration_s = duration_s;
  cfg.realtime = o.realtime;
  cfg.synthetic_rest_s = o.synthetic_rest_s;
  if (!(err = run::check_synthetic_motion(o.synthetic_motion)).empty()) return "--synthetic-motion: " + err;
  cfg.synthetic_motion = o.synthetic_motion;
  cfg.synthetic_seed = o.seed;
  cfg.quiet = true;
  return {};
}

// On a terminal (and a real device): waits for Enter. False when interrupted.
bool wait_for_enter(const run::RunConfig& cfg) {
  if (cfg.device.simulated() || isatty(STDIN_FILENO) == 0) return true;
  std::fprintf(stderr, "Press Enter to start (Ctrl-C to cancel) ");
  char line[64];
  const bool got = std::fgets(line, sizeof line, stdin) != nullptr;
  return got && g_signals.stop == 0;
}

// --device: the capture through the run loop. 0, or the exit code.
int capture_live(const char* prog, const CalibrateOptions& o, Capture& c, io::CalibrationFile& file) {
  const double duration_s = o.duration_s > 0.0               ? o.duration_s
                            : o.sensor == "gyro"             ? 10.0
                            : o.sensor == "accel"            ? 90.0
                            : o.sensor == "gyro-temperature" ? 1200.0
                                                             : 60.0;
  run::RunConfig cfg;
  std::string err = capture_config(o, duration_s, cfg);
  if (!err.empty()) return std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(err).c_str()), 2;
  if (!install_signals()) return std::fprintf(stderr, "%s: sigaction failed\n", prog), 1;
  run::DeviceStack dev;
  if (!(err = run::open_device(cfg, dev)).empty())
    return std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(err).c_str()), dev.input_error ? 2 : 1;
  run::Pipeline p(cfg.estimator);
  if (!(err = run::build_pipeline(cfg, dev, p)).empty())
    return std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(err).c_str()), 1;
  std::fprintf(stderr, "ahrs calibrate %s on %s, %.0f s at %g Hz.\n%s\n", o.sensor.c_str(), dev.description.c_str(),
               duration_s, dev.sample_rate_hz, prompt(o.sensor));
  if (!wait_for_enter(cfg))
    return std::fprintf(stderr, "\n%s: cancelled: nothing written\n", prog), kExitInterrupted;
  c.reserve_mag(static_cast<std::size_t>(duration_s * 110.0) +
                16);  // the AK8963 at 100 Hz: no growth in the loop
  c.temperature() =
      core::GyroTempCollector(static_cast<std::size_t>(std::lround(dev.sample_rate_hz)));  // 1 s windows
  c.temperature().reserve(static_cast<std::size_t>(duration_s * dev.sample_rate_hz / 200.0) + 16);
  LiveCapture live(c, o, duration_s);
  p.loop->set_observer(&live);
  p.loop->run(g_signals);
  live.done();
  const run::LoopStats& s = p.loop->stats();
  if (s.stopped_by_signal)
    return std::fprintf(stderr, "%s: interrupted after %zu samples: nothing written (%s unchanged)\n", prog, c.samples(),
                        o.out.c_str()), kExitInterrupted;
  if (s.failed) return std::fprintf(stderr, "%s: the capture failed: %s\n", prog, s.failure), 1;
  file.bus = dev.description;
  const auto who = dev.description.find("WHO_AM_I ");
  if (who != std::string::npos) file.who_am_i = dev.description.substr(who + 9, 4);
  file.temperature_degC = c.mean_temp_degC();
  file.has_temperature = c.samples() > 0;
  return 0;
}

void add_options(CLI::App& app, CalibrateOptions& o) {
  app.add_option("sensor", o.sensor, "gyro | accel | mag | gyro-temperature")
      ->required()
      ->check(CLI::IsMember({"gyro", "accel", "mag", "gyro-temperature"}));
  auto* from = app.add_option("--from", o.from, "the recording (replay CSV, plain or gzip)");
  auto* dev = app.add_option("--device", o.device,
      "capture live from this device, as `ahrs run --device`: i2c:/dev/i2c-N:0x68 | spi:/dev/spidevB.C | "
      "sim-spi:synthetic | sim-i2c:synthetic (with the --sim-* errors) | sim-spi:REC.csv[.gz]");
  from->excludes(dev);
  app.add_option("--out", o.out, "the calibration file to write (other sections of an existing file are kept)")->required();
  app.add_option("--start", o.start_s, "--from: use the recording from this many seconds after its first row (default 0)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--duration", o.duration_s,
                 "--from: use this many seconds (default 0: to the end); --device: capture this long (default gyro 10, "
                 "accel 90, mag 60, gyro-temperature 1200)")->check(CLI::NonNegativeNumber);
  app.add_option("--min-coverage", o.min_coverage, "mag: the fraction of the sphere of directions required (default 0.5)")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--sample-rate", o.sample_rate_hz, "--device: chip output data rate in Hz (default 200)");
  app.add_flag("--realtime", o.realtime, "--device sim-*: pace by the sample timestamps instead of as fast as possible");
  app.add_option("--synthetic-motion", o.synthetic_motion,
                 "--device sim-*:synthetic: default | rest | boat | poses (six faces up in turn: try `accel` without a "
                 "board) | poses12 (twelve)");
  app.add_option("--synthetic-rest", o.synthetic_rest_s, "--device sim-*:synthetic: rest this many seconds before moving")
      ->check(CLI::NonNegativeNumber);
  app.add_option(
         "--seed", o.seed,
         "--device sim-*:synthetic: seed of the synthetic motion, a decimal integer 0 to 2^64-1 (default 1)")
      ->transform(kUnsignedDecimal);
  run::add_sim_error_options(app, o.sim);
}

}  // namespace

int cmd_calibrate(int argc, char** argv) {
  CalibrateOptions o;
  CLI::App app{kCalibrateHelp, argv[0]};
  add_options(app, o);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli_parse_error(app, e, argv[0]);
  }
  const char* prog = argv[0];
  if (o.from.empty() == o.device.empty())
    return std::fprintf(stderr, "%s: one of --from REC or --device DEV is needed\n", prog), 2;
  std::string err;
  io::CalibrationFile file;
  if (::access(o.out.c_str(), F_OK) == 0 && !io::load_calibration_file(o.out, file, err)) {
    std::fprintf(stderr, "%s: --out %s exists and is not a calibration file this program reads: %s\n", prog,
                 o.out.c_str(), err.c_str());
    return 2;
  }
  Capture capture(o.sensor);
  std::string bus;
  const int rc = o.device.empty() ? capture_recording(prog, o, capture, bus) : capture_live(prog, o, capture, file);
  if (rc != 0) return rc;
  if (const int fit = fit_sensor(o, capture, file); fit != 0) return fit;
  if (o.device.empty()) file.bus = bus;
  file.date = utc_now();
  if (!io::save_calibration_file(o.out, file, err)) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(err).c_str());
    return 1;
  }
  std::printf("written: [%s] in %s\n", o.sensor == "gyro-temperature" ? "gyro_temperature" : o.sensor.c_str(),
              o.out.c_str());
  return 0;
}

}  // namespace ahrs::firmware
