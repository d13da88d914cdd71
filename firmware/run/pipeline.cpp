// build_pipeline: the estimator, the encoders and the loop of `ahrs run` from its configuration.
#include "ahrs/firmware/run/pipeline.hpp"

#include "ahrs/firmware/io/calibration_file.hpp"
#include "ahrs/firmware/io/toml_precheck.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace ahrs::firmware::run {

namespace {
std::int64_t ns_of(double seconds) { return static_cast<std::int64_t>(std::llround(seconds * 1e9)); }
// The least initial gyro bias std with a temperature model [rad/s] (0.1 deg/s): what the model
// leaves on a real part between fitted points (hysteresis, the die warming unevenly), above the
// residual a fit on few points claims.
constexpr float kGyroTempBiasSigmaMinRads = 0.0017453292f;
}  // namespace

LoopOptions loop_options(const RunConfig& cfg, const DeviceStack& dev) {
  LoopOptions lo;
  // The first output's rate (the loop's own sink); the other outputs have their channels' rates.
  const std::vector<OutputSpec> outs = effective_outputs(cfg);
  lo.output_period_ns = ns_of(1.0 / (outs.empty() ? cfg.output_rate_hz : outs.front().rate_hz));
  lo.conditioner.mount = cfg.mount;
  lo.conditioner.mag_hold = cfg.mag_hold;
  lo.conditioner.calibration = cfg.calibration;
  lo.conditioner.frozen_samples = core::frozen_samples_for_rate(dev.sample_rate_hz);
  lo.report = core::report_config(cfg.estimator, cfg.attitude == AttitudeSource::Compensated, cfg.declination);
  lo.duration_ns = ns_of(cfg.duration_s);
  lo.nominal_period_ns = ns_of(1.0 / dev.sample_rate_hz);
  lo.reopen_backoff_min_ns = ns_of(cfg.reopen_backoff_min_s);
  lo.reopen_backoff_max_ns = ns_of(cfg.reopen_backoff_max_s);
  lo.pace_clock = dev.pace_clock;
  lo.latency = cfg.latency_report;
  return lo;
}

EncoderSettings encoder_settings(const RunConfig& cfg) noexcept {
  EncoderSettings s;
  s.mavlink_sysid = static_cast<std::uint8_t>(cfg.mavlink_sysid);
  s.mavlink_compid = static_cast<std::uint8_t>(cfg.mavlink_compid);
  s.heartbeat_period_ns = ns_of(1.0 / cfg.heartbeat_hz);
  s.mavlink_highres_imu = cfg.mavlink_highres_imu;
  s.nmea_xdr = cfg.nmea_xdr;
  s.nmea_rot = cfg.nmea_rot;
  s.signalk_label = cfg.signalk_label;
  MavlinkParamInit& m = s.mavlink_params;
  m.declination_known = cfg.declination.known;
  m.declination_deg = static_cast<float>(cfg.declination.deg);
  m.output_rate_hz = static_cast<float>(cfg.output_rate_hz);
  m.sample_rate_hz = static_cast<float>(cfg.sample_rate_hz);
  m.heartbeat_hz = static_cast<float>(cfg.heartbeat_hz);
  m.highres_imu = cfg.mavlink_highres_imu;
  m.calibration = !cfg.calibration_file.empty();
  m.bias_learning = cfg.bias_learning;
  m.estimator_kind = static_cast<float>(static_cast<int>(cfg.estimator.kind));
  m.ekf_sigma_g_rads = cfg.estimator.ekf.sigma_g_rads;
  m.ekf_c_mag = cfg.estimator.ekf.c_mag;
  m.robust_tau_acc_s = cfg.estimator.robust.tau_acc_s;
  m.robust_tau_mag_s = cfg.estimator.robust.tau_mag_s;
  m.robust_output_lead_s = cfg.estimator.robust.output_lead_s;
  return s;
}

void fit_input_limits(const RunConfig& cfg, core::EstimatorParams& params) noexcept {
  constexpr double kMargin = 1.15 * 1.7320508075688772;  // + 15 %, three saturated axes
  constexpr double kDegToRad = 3.14159265358979323846 / 180.0;
  constexpr double kG = 9.80665;
  constexpr double kAk8963FullScaleUt = 4912.0;  // MPU9250_REFERENCE.md: both output widths
  auto narrow = [](float& limit, double chip) { limit = std::min(limit, static_cast<float>(chip)); };
  narrow(params.robust.gyr_max_rads, kMargin * cfg.gyro_range_dps * kDegToRad);
  narrow(params.robust.acc_max_ms2, kMargin * cfg.accel_range_g * kG);
  narrow(params.robust.mag_max_uT, kMargin * kAk8963FullScaleUt);
}

std::string build_pipeline(const RunConfig& cfg, DeviceStack& dev, Pipeline& p) {
  // The first output's protocols (the loop's own encoders); attach_outputs builds the others'.
  const std::vector<OutputSpec> outs = effective_outputs(cfg);
  std::string err =
      outs.empty() ? std::string() : p.encoders.create(outs.front().protocols, encoder_settings(cfg));
  if (!err.empty()) return err;
  p.loop = std::make_unique<RunLoop>(loop_options(cfg, dev), *dev.loop_clock, *dev.drdy, *dev.imu, p.estimator);
  if (!p.loop->ok()) return p.loop->error();
  p.loop->set_encoders(p.encoders.list());
  return {};
}

std::string load_run_calibration(RunConfig& cfg, std::string& note) {
  note.clear();
  cfg.calibration = core::Calibration{};
  cfg.calibration_field_uT = 0.0;
  if (cfg.learn_mag && cfg.learn_file.empty()) cfg.learn_file = cfg.calibration_file;
  if (cfg.learn_mag && cfg.learn_file.empty())
    return "[calibration] learn_mag = true: no file to save the learned fit in: set [device] calibration = "
           "\"FILE\" or give --learn-calibration FILE";
  if (cfg.calibration_file.empty()) return {};
  io::CalibrationFile f;
  std::string err;
  if (!io::load_calibration_file(cfg.calibration_file, f, err)) {
    // A half-written or corrupt file is refused; the previous version (FILE.bak) is not taken in
    // its place: which of the two is right is the user's call.
    std::string bak, bak_err;
    if (cfg.learn_mag && io::read_text_file(cfg.calibration_file + ".bak", bak, bak_err))
      return "calibration: " + err + " (" + cfg.calibration_file +
             ".bak, the version before the last save, is not " +
             "used in its place: copy it over the file to go back to it)";
    return "calibration: " + err;
  }
  cfg.calibration = f.cal;
  if (f.has_mag) cfg.calibration_field_uT = f.mag_field_uT;
  note = io::describe_calibration(cfg.calibration_file, f);
  if (f.has_gyro_temp) {
    // The robust estimator starts from the model's bias with the model's uncertainty instead of
    // robust.bias_sigma0_rads: 3x the fit's largest residual RMS, at least kGyroTempBiasSigmaMinRads.
    float res = 0.0f;
    for (const float r : f.gyro_temp_residual_rads) res = std::max(res, r);
    core::RobustParams& rp = cfg.estimator.robust;
    rp.bias_sigma_start_rads = std::min(rp.bias_sigma0_rads, std::max(kGyroTempBiasSigmaMinRads, 3.0f * res));
    char b[160];
    std::snprintf(b, sizeof b,
                  "; robust estimator: initial gyro bias std %.3f deg/s (the model's) instead of %.3f",
                  static_cast<double>(rp.bias_sigma_start_rads) * 57.29577951308232,
                  static_cast<double>(rp.bias_sigma0_rads) * 57.29577951308232);
    note += b;
  }
  return {};
}

}  // namespace ahrs::firmware::run
