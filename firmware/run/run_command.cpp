// `ahrs run`: config + command line, device start-up, real-time options, signals, the loop,
// and the summary on stderr.
#include <CLI/CLI.hpp>

#include "ahrs/firmware/cli_error.hpp"
#include <sched.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/attitude_report.hpp"
#include "ahrs/core/estimator_params.hpp"
#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/metrics.hpp"
#include "ahrs/core/rotation.hpp"
#include "ahrs/drivers/sim_mpu9250.hpp"
#include "ahrs/drivers/synthetic_motion.hpp"
#include "ahrs/firmware/commands.hpp"
#include "ahrs/firmware/io/calibration_file.hpp"
#include "ahrs/firmware/io/csv_writers.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "ahrs/firmware/io/shown.hpp"
#include "ahrs/firmware/io/text_escape.hpp"
#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/devices.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/run/mavlink_host.hpp"
#include "ahrs/firmware/run/outputs.hpp"
#include "ahrs/firmware/run/pipeline.hpp"
#include "ahrs/firmware/run/report_slot.hpp"
#include "ahrs/firmware/run/sim_device.hpp"
#include "ahrs/firmware/run/web_server.hpp"
#include "ahrs/hal/linux/linux_clock.hpp"
#include "ahrs/hal/linux/open_sink.hpp"

namespace ahrs::firmware {

namespace run {
namespace {

LoopSignals g_signals;

extern "C" void on_stop_signal(int) { g_signals.stop = 1; }
extern "C" void on_hup_signal(int) { g_signals.hup = 1; }

std::string install_signals() {
  struct sigaction sa {};
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: a blocking wait returns early and the loop sees the flag
  sa.sa_handler = on_stop_signal;
  if (sigaction(SIGINT, &sa, nullptr) != 0 || sigaction(SIGTERM, &sa, nullptr) != 0)
    return std::string("sigaction: ") + std::strerror(errno);
  sa.sa_handler = on_hup_signal;
  if (sigaction(SIGHUP, &sa, nullptr) != 0) return std::string("sigaction SIGHUP: ") + std::strerror(errno);
  sa.sa_handler = SIG_IGN;  // a closed pipe / pty peer must be an error code, not a kill
  if (sigaction(SIGPIPE, &sa, nullptr) != 0) return std::string("sigaction SIGPIPE: ") + std::strerror(errno);
  // A recording over the file size limit (RLIMIT_FSIZE): EFBIG, handled as a full disk, not a kill.
  if (sigaction(SIGXFSZ, &sa, nullptr) != 0) return std::string("sigaction SIGXFSZ: ") + std::strerror(errno);
  return {};
}

// Real-time options: each fails loudly (exit 1) when not permitted.
std::string apply_realtime(const RunConfig& c) {
  if (c.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<unsigned>(c.cpu), &set);
    if (sched_setaffinity(0, sizeof set, &set) != 0)
      return "--cpu " + std::to_string(c.cpu) + ": sched_setaffinity failed: " + std::strerror(errno) +
             " (is CPU " + std::to_string(c.cpu) + " online and allowed for this process?)";
  }
  if (c.mlockall && ::mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
    return std::string("--mlockall: mlockall(MCL_CURRENT|MCL_FUTURE) failed: ") + std::strerror(errno) +
           " (raise the memlock limit: ulimit -l unlimited, or LimitMEMLOCK=infinity in the unit)";
  if (c.sched_fifo_priority > 0) {
    sched_param sp{};
    sp.sched_priority = c.sched_fifo_priority;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0)
      return "--sched-fifo " + std::to_string(c.sched_fifo_priority) + ": sched_setscheduler(SCHED_FIFO) failed: " +
             std::strerror(errno) + " (needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at least that priority)";
  }
  return {};
}

// Accuracy against the known truth of a simulated device (synthetic motion or a recording with
// a reference), with the BROAD metric functions of core/metrics.hpp. The estimator runs in the body
// frame (after the mount rotation): the reference is turned into it. No heap.
class TruthObserver final : public SampleObserver {
 public:
  TruthObserver(const drivers::SimMpu9250& sim, const drivers::SyntheticMotion* motion,
                const core::Mat3f& mount, core::NavFrame frame)
      : sim_(sim),
        motion_(motion),
        mount_(mount),
        sensor_from_body_(core::quat_conj(core::quat_from_matrix(mount))),
        frame_(frame) {}
  void on_sample(const core::ConditionedSample& s, const core::Output& out) noexcept override {
    const drivers::TruthSample& t = sim_.current();
    if (motion_ != nullptr) track_bias(s, out);
    if (!t.has_ref || (out.flags & core::kFlagInitialising)) return;
    const core::Quatf ref_body = core::quat_mul(t.ref_q, sensor_from_body_);
    // An attitude the outputs say is not valid (frozen sensor, gyro invalid) is not scored with the
    // valid ones: its error is shown apart (what a user who ignored the flags would have seen).
    if (!core::attitude_valid(out.flags)) {
      metric_invalid_.add(out.q, out.euler_deg, ref_body, t.moving, frame_);
      return;
    }
    metric_.add(out.q, out.euler_deg, ref_body, t.moving, frame_);
    // the compensated attitude, scored the same way
    const core::Quatf qc = core::nav_to_enu(core::quat_from_euler_zyx_deg(out.euler_comp_deg), frame_);
    metric_comp_.add(qc, out.euler_comp_deg, ref_body, t.moving, frame_);
  }
  const core::AccuracyMetric& raw() const { return metric_; }
  const core::AccuracyMetric& comp() const { return metric_comp_; }
  const core::AccuracyMetric& invalid() const { return metric_invalid_; }
  // |estimator bias + calibration bias - true bias| [rad/s] (synthetic motion only: bias_known()):
  // at the first sample 1 s after the first one, and at the last one.
  bool bias_known() const { return bias_at_1s_ >= 0.0f; }
  float bias_error_at_1s() const { return bias_at_1s_; }
  float bias_error_last() const { return bias_last_; }

 private:
  void track_bias(const core::ConditionedSample& s, const core::Output& out) noexcept {
    const drivers::TruthSample& t = sim_.current();
    if (s.first && !have_t0_) {
      t0_ns_ = t.t_ns;
      have_t0_ = true;
    }
    const double ts = static_cast<double>(t.t_ns - t0_ns_) * 1e-9;
    const std::array<double, 3> b = motion_->gyro_bias_rads_at(static_cast<double>(t.t_ns) * 1e-9);
    const std::array<float, 3> bt = sim_.gyro_temp_bias_rads();
    const core::Vec3f truth_body =
        core::mat_vec(mount_, core::Vec3f{static_cast<float>(b[0]) + bt[0], static_cast<float>(b[1]) + bt[1],
                                          static_cast<float>(b[2]) + bt[2]});
    const core::Vec3f cal_body = core::mat_vec(mount_, s.gyro_cal_bias_rads);
    float e2 = 0.0f;
    for (std::size_t i = 0; i < 3; ++i) {
      const float d = out.gyro_bias_rads[i] + cal_body[i] - truth_body[i];
      e2 += d * d;
    }
    bias_last_ = std::sqrt(e2);
    if (bias_at_1s_ < 0.0f && ts >= 1.0) bias_at_1s_ = bias_last_;
  }

  const drivers::SimMpu9250& sim_;
  const drivers::SyntheticMotion* motion_;
  core::Mat3f mount_;
  std::int64_t t0_ns_ = 0;
  bool have_t0_ = false;
  float bias_at_1s_ = -1.0f, bias_last_ = 0.0f;
  core::Quatf sensor_from_body_;
  core::NavFrame frame_;
  core::AccuracyMetric metric_{};
  core::AccuracyMetric metric_comp_{};
  core::AccuracyMetric metric_invalid_{};
};

// The summary's recording lines: rows written and dropped per writer, the last write error.
void print_recording(std::FILE* o, const io::ReplayCsvWriter* rec, const io::EstimateCsvWriter* est) {
  if (!rec && !est) return;
  std::fprintf(o, "  recording      %zu sample rows, %zu estimate rows written; %zu sample rows, %zu estimate rows "
               "dropped; %llu failed writes\n",
               rec ? rec->rows_written() : 0, est ? est->rows_written() : 0, rec ? rec->rows_dropped() : 0,
               est ? est->rows_dropped() : 0,
               static_cast<unsigned long long>((rec ? rec->write_failures() : 0) + (est ? est->write_failures() : 0)));
  for (const io::CsvOutput* w : {static_cast<const io::CsvOutput*>(rec), static_cast<const io::CsvOutput*>(est)})
    if (w != nullptr && w->error_number() != 0)
      std::fprintf(o, "                 %s %s: last write error: %s%s\n",
                   w == rec ? "--record" : "--estimates", w->path(), std::strerror(w->error_number()),
                   w->torn()
                       ? (w->compressed() ? " (the .gz stream is cut there: nothing more was written)"
                                          : " (the file ends in a partial line: it is not a regular file)")
                       : "");
}

// What the simulated chip's faults did (for checks such as scripts/soak: counted vs injected).
void print_injected(std::FILE* o, const DeviceStack& dev) {
  const drivers::SimCounters& c = dev.sim->counters();
  std::fprintf(o, "  injected       bus_failures=%u resets=%u mag_overflows=%u (%u read by the host, %u equal "
               "to the measurement before)", c.injected_failures, c.resets, c.ak_overflows, c.ak_overflows_delivered,
               c.ak_overflows_repeated);
  std::fprintf(o, " spi_slips=%u aux_hangs=%u fifo_corrupt_frames=%u", c.spi_corrupted_reads, c.aux_hangs,
               c.fifo_corrupt_frames);
  if (dev.sim_drdy != nullptr)
    std::fprintf(o, " drdy_lost=%u drdy_late=%u drdy_passed_unseen=%u drdy_missed_in_timeouts=%u",
                 dev.sim_drdy->injected_missed(), dev.sim_drdy->injected_late(), dev.sim_drdy->passed_unseen(),
                 dev.sim_drdy->missed_in_timeouts());
  std::fprintf(o, " (simulated chip)\n");
}

// True when the loop's clock is virtual (a simulated device run as fast as it goes): waiting for
// an output then delays nothing real.
bool virtual_clock(const RunConfig& cfg, const DeviceStack& dev) {
  return dev.pace_clock == nullptr && cfg.device.simulated() &&
         !(cfg.drdy.kind == DrdyKind::Timer && cfg.realtime);
}

// The summary's sample lines: samples, data-ready, samples seen, and the warnings about them.
void print_samples(std::FILE* o, const RunConfig& cfg, const DeviceStack& dev, const LoopStats& s,
                   double span_s, double wall_s) {
  std::fprintf(o, "  samples        %llu stepped over %.3f s of sample time (%.1f Hz)",
               static_cast<unsigned long long>(s.samples), span_s,
               span_s > 0 ? static_cast<double>(s.samples > 0 ? s.samples - 1 : 0) / span_s : 0.0);
  if (virtual_clock(cfg, dev))
    std::fprintf(o, ", %.2f s of loop clock (virtual)\n", wall_s);
  else
    std::fprintf(o, ", %.2f s wall\n", wall_s);
  std::fprintf(o, "  data-ready     %llu events, %llu missed, %llu late, %llu timeouts, %llu failures",
               static_cast<unsigned long long>(s.events), static_cast<unsigned long long>(s.missed_events),
               static_cast<unsigned long long>(s.late_events), static_cast<unsigned long long>(s.timeouts),
               static_cast<unsigned long long>(s.drdy_failures));
  if (s.pace_stalls > 0)
    std::fprintf(
        o,
        "; the loop fell behind real time by more than %.0f ms %llu times (a stall: the chip's samples "
        "meanwhile are the missed ones)",
        static_cast<double>(kPaceStallNs) * 1e-6, static_cast<unsigned long long>(s.pace_stalls));
  std::fprintf(o, "\n");
  std::fprintf(
      o,
      "  samples seen   %llu duplicates (same time, not stepped), %llu register duplicates (stepped), "
      "%llu time steps back, %llu gaps (%llu samples missing by timestamps), %llu no-data reads, %llu read "
      "failures\n",
      static_cast<unsigned long long>(s.duplicates), static_cast<unsigned long long>(s.register_duplicates),
      static_cast<unsigned long long>(s.non_monotonic), static_cast<unsigned long long>(s.gaps),
      static_cast<unsigned long long>(s.gap_samples), static_cast<unsigned long long>(s.no_data),
      static_cast<unsigned long long>(s.read_failures));
  if (s.gyro_inconsistent > 0)
    std::fprintf(
        o,
        "  WARNING        the gyro disagreed with the accelerometer on %llu samples (its rotation did not "
        "turn the measured gravity: an offset of hundreds of deg/s, a wrong scale?): not used, flagged "
        "gyro_invalid\n",
        static_cast<unsigned long long>(s.gyro_inconsistent));
  if (s.mag_invalid > 0)
    std::fprintf(
        o,
        "  magnetometer   %llu samples 6-axis: the driver had no AK8963 value (none on the chip, lost, or "
        "being set up again; flagged mag_invalid)\n",
        static_cast<unsigned long long>(s.mag_invalid));
  if (s.mag_zero > 0)
    std::fprintf(o,
                 "  magnetometer   %llu samples read exactly 0, 0, 0 (dead, not connected or not recorded): "
                 "6-axis there, no heading\n",
                 static_cast<unsigned long long>(s.mag_zero));
}

// The summary's driver lines: driver health, the simulated chip's account, frozen sensor, recovery.
void print_driver(std::FILE* o, const DeviceStack& dev, const RunLoop& loop, const LoopStats& s) {
  const drivers::HealthCounters h = dev.imu->health();
  std::fprintf(o,
               "  driver health  bus_errors=%u bad_register=%u data_ready_missed=%u fifo_overflows=%u "
               "mag_overflows=%u mag_stale=%u resets=%u duplicates=%u mag_resets=%u corrupt_reads=%u "
               "fifo_misaligned=%u\n",
               h.bus_errors, h.bad_register, h.data_ready_missed, h.fifo_overflows, h.mag_overflows,
               h.mag_stale, h.resets, h.duplicates, h.mag_resets, h.corrupt_reads, h.fifo_misaligned);
  if (dev.sim != nullptr) print_injected(o, dev);
  std::fprintf(
      o,
      "  frozen sensor  %llu episodes (gyro + accel identical for %u samples in a row), %llu samples held "
      "(attitude invalid, estimator not stepped), %llu chip resets tried, %llu re-initialisations when the "
      "data moved again\n",
      static_cast<unsigned long long>(s.frozen_episodes), loop.options().conditioner.frozen_samples,
      static_cast<unsigned long long>(s.frozen_samples), static_cast<unsigned long long>(s.frozen_resets),
      static_cast<unsigned long long>(s.frozen_resumes));
  std::fprintf(
      o,
      "  recovery       %u chip resets found by the driver, %llu samples after a reconfiguration "
      "(estimator re-initialised %llu times), %llu reads on data-ready timeouts (%llu returned a sample, "
      "%llu failed), longest gap %.1f ms\n",
      h.resets, static_cast<unsigned long long>(s.reconfigured),
      static_cast<unsigned long long>(s.estimator_resets), static_cast<unsigned long long>(s.service_reads),
      static_cast<unsigned long long>(s.service_samples), static_cast<unsigned long long>(s.service_failures),
      static_cast<double>(s.max_gap_ns) * 1e-6);
}

// The summary's estimator lines: its flag counts and bias, and the robust bias-at-its-limit warning.
void print_estimator(std::FILE* o, const RunConfig& cfg, const LoopStats& s) {
  std::fprintf(o, "  estimator     ");
  for (std::size_t b = 0; b < core::kOutputFlagCount; ++b)
    std::fprintf(o, " %.*s=%llu", static_cast<int>(core::kOutputFlagNames[b].size()),
                 core::kOutputFlagNames[b].data(), static_cast<unsigned long long>(s.est_flag_counts[b]));
  std::fprintf(o, " (steps with the flag); gyro bias now %.4f %.4f %.4f deg/s\n",
               static_cast<double>(s.gyro_bias_rads[0]) * 57.29577951308232,
               static_cast<double>(s.gyro_bias_rads[1]) * 57.29577951308232,
               static_cast<double>(s.gyro_bias_rads[2]) * 57.29577951308232);
  if (cfg.estimator.kind == core::EstimatorKind::Robust) {
    // The bias estimate pinned at its clip: the gyro's offset is beyond what the estimator tracks
    // (e.g. --sim-gyro-bias=1000,0,0): its attitude follows that offset, say so.
    const float lim = cfg.estimator.robust.bias_limit_rads;
    int at_limit = 0;
    for (const float b : s.gyro_bias_rads) at_limit += std::fabs(b) >= 0.999f * lim ? 1 : 0;
    if (at_limit > 0 && s.samples > 0)
      std::fprintf(
          o,
          "  WARNING        the gyro bias estimate ends at its limit (robust.bias_limit_rads, %.2f deg/s) on "
          "%d axes: the gyro's offset is larger than the estimator can track (calibrate it: ahrs calibrate "
          "gyro); the attitude is not trustworthy\n",
          static_cast<double>(lim) * 57.29577951308232, at_limit);
  }
}

// The summary's gyro temperature line (a [gyro_temperature] model in the calibration): where it
// was applied, and the samples outside its range (clamped to the edge's value) or without a die
// temperature (the [gyro] bias then).
void print_gyro_temperature(std::FILE* o, const RunConfig& cfg, const RunLoop& loop) {
  const core::GyroTempModel& m = cfg.calibration.gyro_temp;
  if (!m.enabled) return;
  const core::GyroTempStats& t = loop.conditioner().gyro_temp_stats();
  std::fprintf(o, "  gyro temp      %s bias(T) fitted over %.1f to %.1f deg C applied on %llu samples",
               m.order == 3 ? "cubic" : "linear", static_cast<double>(m.lo_degC),
               static_cast<double>(m.hi_degC), static_cast<unsigned long long>(t.applied));
  if (t.applied > 0)
    std::fprintf(o, " (die temperature %.2f to %.2f deg C)", static_cast<double>(t.min_seen_degC),
                 static_cast<double>(t.max_seen_degC));
  std::fprintf(o, "\n");
  if (t.below > 0 || t.above > 0)
    std::fprintf(
        o,
        "  WARNING        the die temperature left the model's fitted range on %llu samples (%llu below, "
        "%llu "
        "above): the bias of the range's edge was used there (refit over a wider range: ahrs calibrate "
        "gyro-temperature)\n",
        static_cast<unsigned long long>(t.below + t.above), static_cast<unsigned long long>(t.below),
        static_cast<unsigned long long>(t.above));
  if (t.no_temperature > 0)
    std::fprintf(o, "                 %llu samples without a die temperature: the [gyro] bias instead\n",
                 static_cast<unsigned long long>(t.no_temperature));
}

// The summary's telemetry lines.
void print_telemetry(std::FILE* o, const LoopStats& s, double span_s) {
  std::fprintf(
      o,
      "  telemetry      %llu output slots (%.1f Hz), %llu messages (%llu not sent: a non-finite value), "
      "%llu bytes written, %llu bytes "
      "dropped, %llu short writes, %llu write failures, %llu reopens (%llu attempts), %llu SIGHUP reopens\n",
      static_cast<unsigned long long>(s.outputs), span_s > 0 ? static_cast<double>(s.outputs) / span_s : 0.0,
      static_cast<unsigned long long>(s.messages), static_cast<unsigned long long>(s.messages_suppressed),
      static_cast<unsigned long long>(s.bytes_written), static_cast<unsigned long long>(s.bytes_dropped),
      static_cast<unsigned long long>(s.short_writes), static_cast<unsigned long long>(s.write_failures),
      static_cast<unsigned long long>(s.reopens), static_cast<unsigned long long>(s.reopen_attempts),
      static_cast<unsigned long long>(s.hup_reopens));
  if (s.output_waits > 0)
    std::fprintf(
        o,
        "                 %llu waits for the output (a virtual clock: a full pipe or FIFO is waited for)\n",
        static_cast<unsigned long long>(s.output_waits));
  if (s.output_error[0] != '\0') std::fprintf(o, "                 first output error: %s\n", s.output_error);
}

// The summary's accuracy lines (simulated devices with a known truth).
void print_accuracy(std::FILE* o, const RunConfig& cfg, const TruthObserver& t) {
  const core::BroadRmse r = t.raw().broad();
  const core::BroadRmse c = t.comp().broad();
  if (r.n > 0) {
    std::fprintf(o,
                 "  accuracy       vs known truth over %zu moving samples (BROAD RMSE, deg): total %.3f, "
                 "heading %.3f, inclination %.3f (%s)\n",
                 r.n, r.total_deg, r.heading_deg, r.inclination_deg,
                 std::string(core::to_string(cfg.estimator.kind)).c_str());
    if (cfg.estimator.kind == core::EstimatorKind::EkfComp)
      std::fprintf(o, "                 compensated: total %.3f, heading %.3f, inclination %.3f\n",
                   c.total_deg, c.heading_deg, c.inclination_deg);
  } else {
    std::fprintf(o, "  accuracy       no moving samples with a reference to score\n");
  }
  if (t.bias_known())
    std::fprintf(
        o,
        "  gyro bias      error vs known truth |estimate + calibration - true|: %.4f deg/s at t = 1 s, %.4f "
        "deg/s at the end\n",
        static_cast<double>(t.bias_error_at_1s()) * 57.29577951308232,
        static_cast<double>(t.bias_error_last()) * 57.29577951308232);
  const core::BroadRmse inv = t.invalid().broad();
  if (inv.n > 0)
    std::fprintf(o,
                 "  not scored     %zu moving samples whose attitude the outputs marked invalid (frozen "
                 "sensor, stall, "
                 "gyro invalid): their error total %.3f, heading %.3f, inclination %.3f\n",
                 inv.n, inv.total_deg, inv.heading_deg, inv.inclination_deg);
}

void print_summary(const RunConfig& cfg, const DeviceStack& dev, const RunLoop& loop, const TruthObserver* truth,
                   const io::ReplayCsvWriter* rec, const io::EstimateCsvWriter* est) {
  const LoopStats& s = loop.stats();
  const double span_s = static_cast<double>(s.last_t_ns - s.first_t_ns) * 1e-9;
  const double wall_s = static_cast<double>(s.wall_end_ns - s.wall_start_ns) * 1e-9;
  const char* why = s.stopped_by_signal ? "signal" : s.duration_reached ? "duration reached"
                    : s.source_finished ? "end of the source" : s.failed ? "failure" : "stopped";
  std::FILE* o = stderr;
  std::fprintf(o, "ahrs run summary (%s; ended by %s)\n", dev.description.c_str(), why);
  print_samples(o, cfg, dev, s, span_s, wall_s);
  print_driver(o, dev, loop, s);
  print_estimator(o, cfg, s);
  print_gyro_temperature(o, cfg, loop);
  print_telemetry(o, s, span_s);
  print_recording(o, rec, est);
  if (truth) print_accuracy(o, cfg, *truth);
  if (cfg.latency_report) {
    const LatencyHistogram& l = loop.latency();
    std::fprintf(o, "  latency        data-ready -> bytes handed to the sink, %llu outputs: p50 %.1f us, p99 %.1f us, "
                 "max %.1f us, min %.1f us (%llu above 20 ms)\n",
                 static_cast<unsigned long long>(l.count()), static_cast<double>(l.quantile_ns(0.5)) * 1e-3,
                 static_cast<double>(l.quantile_ns(0.99)) * 1e-3, static_cast<double>(l.max_ns()) * 1e-3,
                 static_cast<double>(l.min_ns()) * 1e-3, static_cast<unsigned long long>(l.over_range()));
  }
  if (s.failed) std::fprintf(o, "  FAILED         %s\n", s.failure);
}

// The command line: every option, and which of them were given.
struct Cli {
  std::string config_path, device, drdy, protocol, serial, attitude, params_path, inject, estimator_name;
  double output_rate = 0, duration = 0, sample_rate = 0, synth_duration = 0, synth_rest = 0;
  int baud = 0, sysid = 0, compid = 0, sched_fifo = 0, cpu = -1;
  std::uint64_t seed = 0;
  bool realtime = false, mlock = false, no_mag_hold = false;
  std::string on_record_error;
  CLI::Option* o_record_error{};
  double declination = 0;
  CLI::Option* o_declination{};
  std::string calibration_path;
  CLI::Option* o_calibration{};
  std::string learn_path;
  CLI::Option* o_learn{};
  bool no_bias_learning = false;
  SimErrorArgs sim_errors;
  double spi_read_hz = 0, sim_spi_max_hz = 0, sim_ak_reset_ms = 0;
  std::string sim_who_am_i;
  CLI::Option *o_spi_read{}, *o_sim_spi_max{}, *o_sim_ak_reset{}, *o_sim_who{};
  std::string web, web_root;
  CLI::Option *o_web{}, *o_web_root{};
  std::vector<std::string> outputs;
  CLI::Option* o_output{};
  CLI::Option *o_device{}, *o_drdy{}, *o_proto{}, *o_serial{}, *o_baud{}, *o_rate{}, *o_att{}, *o_sample_rate{},
      *o_estimator{}, *o_params{}, *o_duration{}, *o_realtime{}, *o_sysid{}, *o_compid{}, *o_fifo{}, *o_nohold{},
      *o_mlock{}, *o_cpu{}, *o_synth{}, *o_seed{}, *o_rest{}, *o_motion{};
  std::string synth_motion;
};

constexpr const char* kRunHelp =
    "The firmware: reads the MPU-9250 (real or simulated), steps the estimator on every sample (built-in default:\n"
    "\"robust\": gyro bias tracking, heading-only magnetometer, disturbance rejection; --estimator ekf or\n"
    "ekf+comp selects the paper's EKF, alone or with its error compensator) and\n"
    "streams the attitude (MAVLink v2, NMEA 0183, text) to a serial device, a file or stdout. An attitude that is\n"
    "not valid is not sent as one: while initialising, while the sensor is frozen (gyro and accelerometer reads\n"
    "identical for 0.25 s, 16..50 samples: the attitude is held, the chip reset, the estimator re-initialised\n"
    "when the data move again) or with the gyro invalid, no MAVLink ATTITUDE/ATTITUDE_QUATERNION (HEARTBEAT\n"
    "MAV_STATE_CRITICAL when frozen) and no NMEA sentence; nor a heading before the magnetometer has set one;\n"
    "the text line is sent with the reason in est= (bit 0x1 initialising, 0x10 gyro invalid, 0x400 frozen,\n"
    "0x1000 no heading). Settings come from\n"
    "the TOML file given with --config (firmware/packaging/ahrs.toml documents every key), then from these options.\n"
    "Signals: SIGINT/SIGTERM end the run (recordings flushed, summary on stderr); SIGHUP reopens the serial output.\n"
    "Exit codes: 0 ok, 1 runtime failure (device, real-time option refused), 2 usage or configuration error.";

void add_device_options(CLI::App& app, Cli& c) {
  c.o_device = app.add_option("--device", c.device,
      "sim-spi:REC.csv[.gz] | sim-i2c:REC.csv[.gz] | sim-spi:synthetic | sim-i2c:synthetic | i2c:/dev/i2c-N:0x68 | "
      "spi:/dev/spidevB.C (default sim-spi:synthetic)");
  c.o_drdy = app.add_option("--drdy", c.drdy,
      "data-ready: gpio:CHIP:LINE[:falling|:rising] | timer:RATE_HZ | auto (auto: the simulated chip's INT for sim-*, "
      "a timer at the sample rate otherwise)");
  c.o_sample_rate = app.add_option("--sample-rate", c.sample_rate, "chip output data rate in Hz (default 200)");
  c.o_synth = app.add_option("--synthetic-duration", c.synth_duration, "length of the synthetic motion in seconds (default 20)");
  c.o_seed = app.add_option("--seed", c.seed,
                            "seed of the synthetic motion, a decimal integer 0 to 2^64-1 (default 1)")
                 ->transform(kUnsignedDecimal);
  c.o_motion = app.add_option("--synthetic-motion", c.synth_motion,
      "sim-*:synthetic: default (turning and moving) | rest (still, flat) | boat (90 deg yaw turns every 40 s, "
      "heel up to 15 deg, slow pitch) | poses (six faces up in turn, 4 s each, "
      "2 s turns: an accelerometer calibration) | poses12 (twelve: the six and six tilted 45 deg)");
  c.o_rest = app.add_option("--synthetic-rest", c.synth_rest,
      "the synthetic sensor rests this many seconds before it moves, as when switched on (default 0; the "
      "estimator learns the gyro bias in that rest)");
  app.add_option(
      "--inject", c.inject,
      "simulated devices, for tests: comma-separated faults drdy-miss:N (every Nth data-ready edge lost; "
      "needs --drdy auto; drdy-miss:1 loses every edge: after 2 s the run ends with FAILED data-ready, "
      "exit 1), drdy-late:N (every Nth edge 2 ms late; --drdy auto), stuck-data (sensor "
      "registers frozen from the start; a chip reset unfreezes them for one sample), stuck-at:SECONDS "
      "(the gyro/accel data registers freeze at that sample time until a chip reset clears them; "
      "repeatable, up to 8; the run detects the freeze and resets the chip), mag-overflow (every AK8963 "
      "measurement sets HOFL), fail-every:N (every Nth bus "
      "transfer fails), reset-at:SECONDS (power-on reset of the chip and the AK8963 at that sample time; "
      "repeatable, up to 8; the driver detects it and reconfigures the chip), dead-at:SECONDS (the chip "
      "resets and never answers again: the run ends with an error), pause-at:SECONDS:DURATION (after the "
      "sample at SECONDS the loop does not read for DURATION seconds while the chip keeps sampling, as "
      "under SIGSTOP or a starved CPU; repeatable, up to 8: the samples are counted missed and the "
      "estimator re-initialises its attitude after the gap). Example: --inject reset-at:4,drdy-miss:50");
  add_sim_error_options(app, c.sim_errors);
  c.o_spi_read = app.add_option(
      "--spi-read-hz", c.spi_read_hz,
      "SPI clock of the sensor-register reads in Hz, 1000000..20000000 (default 10000000, as PX4 and "
      "ArduPilot; "
      "the MPU-9250 allows 20 MHz on a short, clean trace; configuration writes stay at 1 MHz; [device] "
      "spi_read_hz). spi: and sim-spi: devices");
  const char* const g = "Simulated board (sim-spi:/sim-i2c:; docs/driver.md)";
  c.o_sim_spi_max = app.add_option("--sim-spi-max-hz", c.sim_spi_max_hz,
                                   "the simulated trace's SPI clock limit in Hz: above it a sensor read "
                                   "loses bit timing (every bit from a "
                                   "random point on one bit late) with probability 0.05 * (clock - limit) / "
                                   "limit; the driver's checks count "
                                   "such reads as corrupt_reads and drop them (default 0 = no limit)")
                        ->group(g);
  c.o_sim_ak_reset = app.add_option("--sim-ak-reset-ms", c.sim_ak_reset_ms,
                                    "the simulated AK8963 answers this many ms after its soft reset or "
                                    "power-up, 0..10000 (default 0; the "
                                    "driver reads WIA again every 10 ms for up to 1 s)")
                         ->group(g);
  c.o_sim_who = app.add_option("--sim-who-am-i", c.sim_who_am_i,
                               "the simulated chip's WHO_AM_I, 0x00..0xFF (default 0x71 MPU-9250; 0x70 = an "
                               "MPU-6500 without the AK8963: "
                               "the run is 6-axis, no heading)")
                    ->group(g);
}

// The simulated board's options and --spi-read-hz. "" or the usage error.
std::string apply_board_options(const Cli& c, RunConfig& cfg) {
  std::string e;
  if (*c.o_spi_read) {
    if (!check_range(c.spi_read_hz, ranges::kSpiReadHz).empty()) {
      char d[200];
      std::snprintf(
          d, sizeof d,
          "--spi-read-hz: %.0f Hz is outside 1000000..20000000 (the MPU-9250 reads sensor registers at up "
          "to 20 MHz, PS §7.5; configuration writes run at 1 MHz)",
          c.spi_read_hz);
      return d;
    }
    cfg.spi_read_hz = static_cast<std::uint32_t>(c.spi_read_hz);
  }
  if (*c.o_sim_spi_max) {
    if (!(e = check_range(c.sim_spi_max_hz, ranges::kSimSpiMaxHz)).empty()) return "--sim-spi-max-hz: " + e;
    cfg.sim_spi_max_hz = static_cast<std::uint32_t>(c.sim_spi_max_hz);
  }
  if (*c.o_sim_ak_reset) {
    if (!(e = check_range(c.sim_ak_reset_ms, ranges::kSimAkResetMs)).empty())
      return "--sim-ak-reset-ms: " + e;
    cfg.sim_ak_reset_ms = c.sim_ak_reset_ms;
  }
  if (*c.o_sim_who) {
    char* end = nullptr;
    const long v = std::strtol(c.sim_who_am_i.c_str(), &end, 0);
    if (c.sim_who_am_i.empty() || end == nullptr || *end != '\0' || v < 0 || v > 255)
      return "--sim-who-am-i: expected a byte 0x00..0xFF (e.g. 0x70), found '" + io::shown(c.sim_who_am_i) +
             "'";
    cfg.sim_who_am_i = static_cast<int>(v);
  }
  const bool sim_given = *c.o_sim_spi_max || *c.o_sim_ak_reset || *c.o_sim_who;
  if (sim_given && !cfg.device.simulated())
    return "--sim-spi-max-hz, --sim-ak-reset-ms, --sim-who-am-i: simulated devices (sim-spi:, sim-i2c:) only";
  return {};
}

void add_output_options(CLI::App& app, Cli& c, RunConfig& cfg) {
  c.o_proto = app.add_option("--protocol", c.protocol,
      encoder_names() + ", comma-separated to combine, or none (default text)");
  c.o_serial = app.add_option(
      "--serial", c.serial,
      "output: tty, pty, regular file, FIFO, or - for stdout (default -). On a simulated device without "
      "--realtime "
      "(a virtual clock) stdout, a file, a pipe or a FIFO is waited for when full and gets every message; a "
      "tty or "
      "pty, and every output of a real-time run, is never waited for: what it does not take is dropped, said "
      "on "
      "stderr when it starts (then at most every 10 s) and counted in the summary, as is a write failure "
      "(said "
      "once; the output is reopened with back-off). A FIFO without a reader is waited for at start-up "
      "(SIGINT/SIGTERM end the wait, exit 0)");
  c.o_output =
      app.add_option("--output", c.outputs,
                     "PROTOCOLS[/RATE_HZ]@TRANSPORT, repeatable (up to 8): PROTOCOLS a comma list of " +
                         encoder_names() +
                         "; TRANSPORT udp:HOST:PORT (send to; replies read), udpin:ADDR:PORT (listen; send "
                         "to every peer heard "
                         "in the last 10 s), tcpin:ADDR:PORT (a server, up to 16 clients), tcp:HOST:PORT (a "
                         "client, reconnects "
                         "with back-off), serial:PATH[:BAUD], file:PATH or - (stdout). HOST/ADDR: an IPv4 "
                         "address, [IPv6] or "
                         "localhost. RATE_HZ: this output's rate (default --output-rate). Network outputs "
                         "are never waited for: "
                         "a receiver that does not take a message misses it (counted), a TCP client that "
                         "does not read is "
                         "closed. Replaces the config's [[output]] tables; not with --protocol/--serial (the "
                         "single-output "
                         "shorthand). Example: --output mavlink@udp:127.0.0.1:14550 --output "
                         "nmea/10@tcpin:127.0.0.1:10110")
          ->expected(1)
          ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  c.o_baud = app.add_option("--baud", c.baud, "serial speed (default 115200)");
  c.o_rate = app.add_option("--output-rate", c.output_rate, "telemetry rate in Hz, decimated from the sample rate (default 50)");
  c.o_att = app.add_option("--attitude", c.attitude, "compensated | raw: which attitude MAVLink/NMEA carry (default compensated; the same except for ekf+comp)");
  c.o_declination = app.add_option("--declination", c.declination,
      "magnetic declination in degrees, east positive, west negative, in [-180, 180] (look it up for the site "
      "and year with the NOAA or BGS World Magnetic Model calculator). With it MAVLink ATTITUDE / "
      "ATTITUDE_QUATERNION, NMEA $HCHDT / $PTNTHTM and the text angles are relative to true north (true = "
      "magnetic + declination; NMEA $HCHDM / $HCHDG stay magnetic). Without it (default; [heading] "
      "declination_deg) every stream is relative to magnetic north and no $HCHDT is sent");
  c.o_sysid = app.add_option("--sysid", c.sysid, "MAVLink system id 1..255 (default 1)");
  c.o_compid = app.add_option("--compid", c.compid,
      "MAVLink component id 1..255 (default 200, MAV_COMP_ID_IMU; 1 for a ground station that lists only component 1)");
  const WebOptions wd;  // the limits the help states are the server's defaults
  c.o_web = app.add_option(
      "--web", c.web,
      "ADDR:PORT: serve the live view there (a page with the 3-D attitude, horizon, heading, charts and "
      "counters, pushed 25 times a second over Server-Sent Events), e.g. 127.0.0.1:8080 (this machine only: "
      "use ssh -L 8080:127.0.0.1:8080 to reach it) or 0.0.0.0:8080 (every interface); port 0 = any free "
      "port. "
      "Slow clients are bounded: a request header must arrive whole within " +
          std::to_string(wd.header_timeout_ms / 1000) +
          " s of its first byte (else 408), a connection without a request for " +
          std::to_string(wd.idle_timeout_ms / 1000) + " s is closed, one address holds at most " +
          std::to_string(wd.max_connections_per_address) +
          " connections (one more closes the one that has waited "
          "longest, over " +
          std::to_string(wd.evict_after_ms / 1000) + " s, for its request) and all clients " +
          std::to_string(wd.max_connections) + "; more get 503 at once");
  c.o_web_root = app.add_option("--web-root", c.web_root,
      "the live view page's folder (default: <prefix>/share/ahrs/web when installed, else the source tree's firmware/web)");
  app.add_option("--record", cfg.record,
                 "write every sample to this replay CSV (SI + status); a name ending in .gz is written "
                 "gzip-compressed (ahrs replay and --device sim-spi: read it)");
  app.add_option("--estimates", cfg.estimates,
                 "write every estimate to this estimate CSV (as `ahrs replay --out`; .gz: gzip-compressed)");
  c.o_record_error = app.add_option("--on-record-error", c.on_record_error,
      "continue | stop: what a failed write of --record / --estimates (disk full) does. continue (default): "
      "reported at once, the file keeps whole lines, dropped rows are counted, attitude keeps streaming; "
      "stop: the run ends (exit 1). Either way the same file may not be named twice (exit 2)");
}

void add_run_options(CLI::App& app, Cli& c, RunConfig& cfg) {
  app.add_option("--config", c.config_path, "TOML configuration file (e.g. /etc/ahrs/ahrs.toml)");
  c.o_estimator = app.add_option("--estimator", c.estimator_name,
      std::string(core::estimator_kind_names()) + ": the estimator (default: the params file's `estimator`; built-in: " +
          std::string(core::to_string(io::default_params().kind)) + ")");
  c.o_params = app.add_option("--params", c.params_path, "estimator parameter file (as written by `ahrs tune`) instead of the built-in one");
  c.o_calibration = app.add_option("--calibration", c.calibration_path,
      "calibration file (written by `ahrs calibrate`; [device] calibration in the config): its gyro bias, "
      "accelerometer and magnetometer corrections are applied to every sample before the estimator. A file "
      "without sections is the identity (said at start-up); a missing or malformed file is an error (exit 2)");
  c.o_learn = app.add_option(
      "--learn-calibration", c.learn_path,
      "FILE: learn the magnetometer calibration while running ([calibration] learn_mag = true) and save an "
      "accepted fit to FILE at the end (atomically; the previous FILE kept as FILE.bak). Without "
      "--calibration, "
      "an existing FILE is the start calibration. docs/calibration.md");
  app.add_flag("--no-bias-learning", c.no_bias_learning,
      "the estimator learns no gyro bias (robots that cannot sit still at start-up; [estimator] bias_learning = "
      "false): ekf: no start-up rest window; robust: no bias from rest phases or motion. The calibration file's "
      "[gyro] bias is then the only correction");
  c.o_duration = app.add_option("--duration", c.duration, "stop after this many seconds of sample time (0 = no limit)");
  c.o_realtime = app.add_flag(
      "--realtime", c.realtime,
      "simulated devices: pace by the sample timestamps instead of as fast as possible (the outputs are then "
      "real-time: never waited for, see --serial; a loop that falls more than 100 ms behind, e.g. under "
      "SIGSTOP, loses the chip's samples of that time, counted missed, as with a real chip)");
  c.o_fifo = app.add_option("--sched-fifo", c.sched_fifo, "run under SCHED_FIFO at this priority 1..99 (fails if not permitted)");
  c.o_nohold = app.add_flag("--no-mag-hold", c.no_mag_hold,
      "step the magnetometer update only on fresh AK8963 samples (100 Hz) instead of holding the last value");
  c.o_mlock = app.add_flag("--mlockall", c.mlock, "lock all memory (fails if not permitted)");
  c.o_cpu = app.add_option("--cpu", c.cpu, "pin to this CPU (fails if not possible)");
  app.add_flag("--latency-report", cfg.latency_report,
               "measure data-ready timestamp -> bytes handed to the sink per output; p50/p99/max in the summary");
  app.add_flag("--quiet,-q", cfg.quiet, "no start-up messages (the summary is still printed)");
}

// A numeric option given on the command line, checked against the same range as the config key.
template <class T>
std::string set_checked(const CLI::Option* given, const char* name, T value, const Range& r, T& dst) {
  if (!*given) return {};
  const std::string e = check_range(static_cast<double>(value), r);
  if (!e.empty()) return std::string(name) + ": " + e;
  dst = value;
  return {};
}

// Command-line values on top of the config file. "" or the usage error.
std::string apply_numbers(const Cli& c, RunConfig& cfg) {
  std::string e;
  if (!(e = set_checked(c.o_rate, "--output-rate", c.output_rate, ranges::kOutputRateHz, cfg.output_rate_hz)).empty() ||
      !(e = set_checked(c.o_sample_rate, "--sample-rate", c.sample_rate, ranges::kSampleRateHz, cfg.sample_rate_hz)).empty() ||
      !(e = set_checked(c.o_duration, "--duration", c.duration, ranges::kDurationS, cfg.duration_s)).empty() ||
      !(e = set_checked(c.o_sysid, "--sysid", c.sysid, ranges::kMavlinkId, cfg.mavlink_sysid)).empty() ||
      !(e = set_checked(c.o_compid, "--compid", c.compid, ranges::kMavlinkId, cfg.mavlink_compid)).empty() ||
      !(e = set_checked(c.o_fifo, "--sched-fifo", c.sched_fifo, ranges::kSchedFifo, cfg.sched_fifo_priority)).empty() ||
      !(e = set_checked(c.o_cpu, "--cpu", c.cpu, ranges::kCpu, cfg.cpu)).empty() ||
      !(e = set_checked(c.o_synth, "--synthetic-duration", c.synth_duration, ranges::kSyntheticDurationS,
                        cfg.synthetic_duration_s)).empty() ||
      !(e = set_checked(c.o_rest, "--synthetic-rest", c.synth_rest, ranges::kSyntheticRestS, cfg.synthetic_rest_s)).empty())
    return e;
  if (*c.o_sample_rate && !(e = check_chip_rate(cfg.sample_rate_hz)).empty()) return "--sample-rate: " + e;
  if (*c.o_motion) {
    if (!(e = check_synthetic_motion(c.synth_motion)).empty()) return "--synthetic-motion: " + e;
    cfg.synthetic_motion = c.synth_motion;
  }
  return {};
}

// --output (replaces the config's [[output]] tables); --protocol/--serial alone: the shorthand's
// single output (replaces them too).
std::string apply_outputs(const Cli& c, RunConfig& cfg) {
  if (!*c.o_output) {
    if (*c.o_proto || *c.o_serial) cfg.outputs.clear();
    return {};
  }
  if (*c.o_proto || *c.o_serial)
    return "--output: give every output as --output, or one with --protocol/--serial, not both";
  if (c.outputs.size() > kMaxOutputs)
    return "--output: " + std::to_string(c.outputs.size()) + " outputs: at most " +
           std::to_string(kMaxOutputs);
  cfg.outputs.clear();
  for (const std::string& text : c.outputs) {
    OutputSpec o;
    if (std::string err = parse_output(text, o); !err.empty()) return "--output " + err;
    o.origin = "--output";
    cfg.outputs.push_back(o);
  }
  return {};
}

std::string apply_overrides(const Cli& c, RunConfig& cfg) {
  std::string err;
  if (!c.params_path.empty() && *c.o_params) {
    cfg.estimator = io::default_params();
    if (!io::load_params_file(c.params_path, cfg.estimator, err)) return "--params: " + err;
  }
  if (*c.o_estimator && !core::parse_estimator_kind(c.estimator_name, cfg.estimator.kind))
    return "--estimator: expected " + std::string(core::estimator_kind_names()) + ", found '" +
           io::shown(c.estimator_name) + "'";
  if (*c.o_device && !(err = parse_device(c.device, cfg.device)).empty()) return "--device: " + err;
  if (*c.o_drdy && !(err = parse_drdy(c.drdy, cfg.drdy)).empty()) return "--drdy: " + err;
  if (*c.o_proto && !(err = parse_protocols(c.protocol, cfg.protocols)).empty()) return "--protocol: " + err;
  if (*c.o_serial) cfg.serial = c.serial;
  if (!(err = apply_outputs(c, cfg)).empty()) return err;
  if (*c.o_web) {
    ListenAddress a;
    if (!(err = parse_listen_address(c.web, a)).empty()) return "--web: " + err;
    cfg.web = a;
  }
  if (*c.o_web_root) cfg.web_root = c.web_root;
  if (*c.o_calibration) cfg.calibration_file = c.calibration_path;
  if (*c.o_learn) {
    if (c.learn_path.empty()) return "--learn-calibration: expected a file name";
    cfg.learn_mag = true;
    cfg.learn_file = c.learn_path;
    if (!*c.o_calibration && access(c.learn_path.c_str(), F_OK) == 0) cfg.calibration_file = c.learn_path;
  }
  if (c.no_bias_learning) cfg.bias_learning = false;
  if (!(err = parse_sim_errors(c.sim_errors, cfg.sim_errors)).empty()) return err;
  if (!cfg.bias_learning) core::disable_gyro_bias_learning(cfg.estimator);
  if (*c.o_baud) cfg.baud = c.baud;
  if (*c.o_declination) {
    if (!(err = check_declination(c.declination)).empty()) return "--declination: " + err;
    cfg.declination = core::Declination{true, c.declination};
  }
  if (*c.o_att) {
    if (c.attitude == "compensated") cfg.attitude = AttitudeSource::Compensated;
    else if (c.attitude == "raw") cfg.attitude = AttitudeSource::Raw;
    else
      return "--attitude: expected compensated or raw, found '" + io::shown(c.attitude) + "'";
  }
  if (*c.o_record_error) {
    if (c.on_record_error == "continue") cfg.stop_on_record_error = false;
    else if (c.on_record_error == "stop") cfg.stop_on_record_error = true;
    else
      return "--on-record-error: expected continue or stop, found '" + io::shown(c.on_record_error) + "'";
  }
  if (!(err = apply_numbers(c, cfg)).empty()) return err;
  if (!(err = apply_board_options(c, cfg)).empty()) return err;
  if (*c.o_rate) cfg.output_rate_given = true;
  if (*c.o_realtime) cfg.realtime = true;
  if (*c.o_mlock) cfg.mlockall = true;
  if (*c.o_nohold) cfg.mag_hold = false;
  if (*c.o_seed) cfg.synthetic_seed = c.seed;
  cfg.inject = c.inject;
  if (!(err = validate(cfg)).empty()) return err;
  fit_input_limits(cfg, cfg.estimator);
  const core::ParamProblem perr = core::validate_params(cfg.estimator);
  if (!perr.empty()) return "estimator parameters: " + std::string(perr.message());
  return {};
}

// Two outputs on one file, or an output on a file the run reads: refused before anything is opened.
std::string check_output_paths(const Cli& c, const RunConfig& cfg) {
  std::vector<io::NamedPath> p;
  if (!cfg.device.synthetic()) p.push_back({"--device", cfg.device.path, false});
  p.push_back({"--config", c.config_path, false});
  p.push_back({"--params", cfg.params_file.empty() ? c.params_path : cfg.params_file, false});
  p.push_back({"--calibration", cfg.calibration_file, false});
  for (const OutputSpec& o : effective_outputs(cfg)) {
    if (o.to.kind == TransportKind::Path || o.to.kind == TransportKind::Serial ||
        o.to.kind == TransportKind::File)
      p.push_back({o.origin == "--serial" ? "--serial" : o.origin + " " + o.to_text, o.to.path, true});
    else if (o.to.kind == TransportKind::Stdout)
      p.push_back({o.origin + " " + o.to_text, "-", true});
  }
  p.push_back({"--record", cfg.record, true});
  p.push_back({"--estimates", cfg.estimates, true});
  return io::check_distinct_paths(p);
}

// The recorders of --record / --estimates, with their metadata. "" or the error.
std::string open_recorders(const RunConfig& cfg, const DeviceStack& dev, io::ReplayCsvWriter& recorder,
                           io::EstimateCsvWriter& estimates) {
  std::string err;
  if (!cfg.record.empty()) {
    if (!recorder.open(cfg.record, false, err)) return "--record: " + err;
    char rate[32];
    std::snprintf(rate, sizeof rate, "%g", dev.sample_rate_hz);
    if (!recorder.metadata("source", ("ahrs run " AHRS_VERSION " --device " + dev.description).c_str()) ||
        !recorder.metadata("rate_hz", rate) || !recorder.metadata("frame", "sensor (accel/gyro axes)") ||
        !recorder.metadata("units", "t_s s, gyr rad/s, acc m/s^2, mag uT, status = SampleFlag bits") ||
        !recorder.metadata(io::kMagHoldKey, cfg.mag_hold ? "true" : "false") || !recorder.header())
      return "--record " + cfg.record + ": write failed: " + std::strerror(recorder.error_number());
  }
  if (!cfg.estimates.empty()) {
    if (!estimates.open(cfg.estimates, err)) return "--estimates: " + err;
    if (!estimates.standard_metadata(cfg.estimator, dev.description.c_str()) ||
        !estimates.metadata("frame", "body (the sensor axes turned by the [mount] matrix) -> ENU, magnetic north") ||
        !estimates.declination_metadata(cfg.declination) ||
        !estimates.header())
      return "--estimates " + cfg.estimates + ": write failed: " + std::strerror(estimates.error_number());
  }
  return {};
}

// The summary's line of the online magnetometer fit; an accepted fit saved to cfg.learn_file (the
// start file's other sections kept). False when saving failed (said).
bool report_learning(const char* prog, const RunConfig& cfg, const core::MagLearner& l) {
  const core::MagLearnerStatus& s = l.status();
  const core::MagFitQuality& f = s.fit;
  char last[160], age[48] = "not learned this run";
  if (s.age_s >= 0.0f) std::snprintf(age, sizeof age, "%.0f s", static_cast<double>(s.age_s));
  if (f.valid)
    std::snprintf(last, sizeof last, "%s fit, offset %.2f %.2f %.2f uT", core::mag_model_name(f.model),
                  static_cast<double>(f.offset_uT[0]), static_cast<double>(f.offset_uT[1]),
                  static_cast<double>(f.offset_uT[2]));
  else
    std::snprintf(last, sizeof last, "%s fit refused: %s", core::mag_model_name(f.model), f.refused);
  std::fprintf(
      stderr,
      "  mag learning   %s after %u fits (last: %s; coverage %.0f %%, residual %.2f uT, field %.1f uT, "
      "dip %.1f deg); the applied calibration's residual %.2f uT, age %s; tilt %.1f deg RMS; %u candidates, "
      "%u discarded, %u accepted, %u refinements%s\n",
      core::mag_learn_state_name(s.state), s.fits, last, 100.0 * static_cast<double>(f.coverage),
      static_cast<double>(f.residual_uT), static_cast<double>(f.field_uT), static_cast<double>(f.dip_deg),
      static_cast<double>(s.applied.residual_uT), age, static_cast<double>(s.tilt_deg), s.candidates,
      s.discarded, s.accepted, s.refined, s.accepted > 0 ? "" : " (nothing saved)");
  if (s.accepted == 0) return true;
  io::CalibrationFile doc;
  std::string err;
  if (!cfg.calibration_file.empty() && !io::load_calibration_file(cfg.calibration_file, doc, err)) doc = {};
  doc.cal.mag_offset_uT = l.applied_offset();
  doc.cal.mag_matrix = l.applied_matrix();
  doc.has_mag = true;
  doc.mag_field_uT = l.applied_field_uT();
  doc.mag_residual_uT = s.applied.residual_uT;
  doc.mag_coverage = s.applied.coverage;
  doc.mag_samples = s.applied.points;
  const bool had_file = access(cfg.learn_file.c_str(), F_OK) == 0;
  if (!io::save_calibration_file(cfg.learn_file, doc, err, true)) {
    std::fprintf(stderr, "%s: the learned magnetometer calibration was not saved: %s\n", prog,
                 io::shown_message(err).c_str());
    return false;
  }
  const core::Vec3f& o = doc.cal.mag_offset_uT;
  const std::string shown = io::shown(cfg.learn_file);
  std::fprintf(stderr, "  mag learned    offset %.2f %.2f %.2f uT saved to %s%s\n", static_cast<double>(o[0]),
               static_cast<double>(o[1]), static_cast<double>(o[2]), shown.c_str(),
               had_file ? (" (the previous file kept as " + shown + ".bak)").c_str() : "");
  return true;
}

// --learn-calibration / learn_mag: the online magnetometer fit, stepped by the loop (large, its store:
// on the heap, before the loop starts). "" or the error.
std::string attach_learner(const RunConfig& cfg, RunLoop& loop, std::unique_ptr<core::MagLearner>& learner) {
  if (!cfg.learn_mag) return {};
  learner = std::make_unique<core::MagLearner>();
  const char* e = learner->configure(core::MagLearnerParams{}, cfg.calibration,
                                     static_cast<float>(cfg.calibration_field_uT));
  if (*e != '\0') return e;
  loop.set_mag_learner(learner.get());
  return {};
}

// Runs the loop and prints the summary; the exit code.
int run_and_report(const char* prog, const RunConfig& cfg, const DeviceStack& dev, RunLoop& loop,
                   const TruthObserver* truth, io::ReplayCsvWriter& recorder,
                   io::EstimateCsvWriter& estimates, const std::vector<std::unique_ptr<RunOutput>>& outs) {
  timespec cpu0{}, cpu1{}, wall0{}, wall1{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &cpu0);
  clock_gettime(CLOCK_MONOTONIC, &wall0);
  loop.run(g_signals);  // no heap from here to its end
  clock_gettime(CLOCK_MONOTONIC, &wall1);
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &cpu1);
  auto ns = [](const timespec& a, const timespec& b) {
    return static_cast<double>(b.tv_sec - a.tv_sec) * 1e9 + static_cast<double>(b.tv_nsec - a.tv_nsec);
  };
  const double loop_cpu_ns = ns(cpu0, cpu1), loop_wall_ns = ns(wall0, wall1);
  bool write_ok = true;
  if (!cfg.record.empty() && !recorder.close()) write_ok = false;
  if (!cfg.estimates.empty() && !estimates.close()) write_ok = false;
  print_summary(cfg, dev, loop, truth, cfg.record.empty() ? nullptr : &recorder,
                cfg.estimates.empty() ? nullptr : &estimates);
  // Per output (when they were listed with --output / [[output]]): what each sent and to how many.
  if (!cfg.outputs.empty())
    for (std::size_t i = 0; i < outs.size(); ++i)
      print_output_summary(stderr, i, *outs[i],
                           i == 0 ? loop.primary_counters() : outs[i]->channel.counters());
  const LoopStats& st = loop.stats();
  if (st.samples > 0)
    std::fprintf(stderr, "  loop cost      %.0f ns CPU per sample (thread CPU time of the whole loop: data-ready, "
                 "driver, estimator, recorders, encoders, writes / %llu samples; %.3f s CPU, %.3f s wall)\n",
                 loop_cpu_ns / static_cast<double>(st.samples), static_cast<unsigned long long>(st.samples),
                 loop_cpu_ns * 1e-9, loop_wall_ns * 1e-9);
  if (!write_ok || st.record_failures > 0) {
    std::fprintf(stderr, "%s: writing the recording failed (%llu row failures)\n", prog,
                 static_cast<unsigned long long>(st.record_failures));
    return 1;
  }
  return st.failed ? 1 : 0;
}

void print_start(const RunConfig& cfg, const DeviceStack& dev) {
  std::string protocols;  // "mavlink,nmea": one space between fields, none doubled
  for (const std::string& n : cfg.protocols.names) protocols += (protocols.empty() ? "" : ",") + n;
  // With a declination the streams' north is said (without one: magnetic, as docs/run.md "Protocols" says).
  char north[96] = "";
  if (cfg.declination.known)
    std::snprintf(north, sizeof north, ", true north (declination %g deg %s)", std::fabs(cfg.declination.deg),
                  cfg.declination.deg < 0.0 ? "W" : "E");
  if (!cfg.outputs.empty())
    std::fprintf(stderr, "ahrs run: %s, %g Hz, %zu output%s%s\n", dev.description.c_str(), dev.sample_rate_hz,
                 cfg.outputs.size(), cfg.outputs.size() == 1 ? "" : "s", north);
  else if (cfg.protocols.any())
    std::fprintf(stderr, "ahrs run: %s, %g Hz, output %s at %g Hz to %s%s\n", dev.description.c_str(),
                 dev.sample_rate_hz, protocols.c_str(), std::min(cfg.output_rate_hz, dev.sample_rate_hz), cfg.serial.c_str(),
                 north);
  else
    std::fprintf(stderr, "ahrs run: %s, %g Hz, no telemetry output\n", dev.description.c_str(), dev.sample_rate_hz);
  if (dev.six_axis)
    std::fprintf(
        stderr,
        "ahrs run: WARNING: WHO_AM_I 0x70: an MPU-6500 (sold as MPU-9250), no AK8963 magnetometer: running "
        "6-axis (accelerometer + gyro); no heading (flag no_heading; no NMEA heading, MAVLink yaw not "
        "referenced to north)\n");
}

// The outputs of --output / [[output]], one line each (after the start line).
void print_outputs_start(const DeviceStack& dev, const std::vector<std::unique_ptr<RunOutput>>& outs) {
  for (std::size_t i = 0; i < outs.size(); ++i) {
    const RunOutput& o = *outs[i];
    std::fprintf(stderr, "ahrs run: %s at %g Hz\n", o.label.c_str(),
                 std::min(o.spec.rate_hz, dev.sample_rate_hz));
  }
}

// --web: the server is in this build and the page's folder is there (a usage error otherwise).
std::string find_web_page(RunConfig& cfg) {
  if (!web_available())
    return "--web: the live view is not in this build (cpp-httplib was not found when it was configured: install "
           "libcpp-httplib-dev for the target and configure again)";
  std::string err;
  const std::string root = find_web_root(cfg.web_root, err);
  if (root.empty()) return "--web: " + err;
  cfg.web_root = root;
  return {};
}

// /api/info's "outputs": one {"label", "rate_hz"} per output, in the order of the frames' counters.
std::string outputs_json(const std::vector<std::unique_ptr<RunOutput>>& outs, double sample_rate_hz) {
  std::string j = "[";
  for (const auto& o : outs) {
    char rate[32];
    std::snprintf(rate, sizeof rate, "%g", std::min(o->spec.rate_hz, sample_rate_hz));
    j += (j.size() > 1 ? "," : "") + std::string("{\"label\":") + ahrs::firmware::io::json_string(o->label) +
         ",\"rate_hz\":" + rate + "}";
  }
  return j + "]";
}

// The live view's server over `slot`: what the run is for /api/info, the page's folder (cfg.web_root,
// found by cmd_run), the address. "" or the error.
std::string start_web(const RunConfig& cfg, const DeviceStack& dev, const ReportSlot& slot, WebServer& web,
                      const std::vector<std::unique_ptr<RunOutput>>& outs) {
  // JSON strings: control characters escaped (they used to be dropped), invalid UTF-8 as U+FFFD.
  auto quoted = [](const std::string& v) { return ahrs::firmware::io::json_string(v); };
  std::string protocols;
  for (const std::string& n : cfg.protocols.names) protocols += (protocols.empty() ? "" : ",") + n;
  WebOptions wo;
  const double publish_hz = 1e9 / static_cast<double>(LoopOptions{}.publish_period_ns);
  char rates[160];
  std::snprintf(rates, sizeof rates, "\"sample_rate_hz\":%g,\"output_rate_hz\":%g,\"publish_hz\":%g,\"push_hz\":%g",
                dev.sample_rate_hz, std::min(cfg.output_rate_hz, dev.sample_rate_hz), std::min(publish_hz, dev.sample_rate_hz),
                1000.0 / wo.push_period_ms);
  wo.host = cfg.web->host;
  wo.port = cfg.web->port;
  wo.root = cfg.web_root;
  wo.info_json = "{\"program\":\"ahrs " AHRS_VERSION "\",\"device\":" + quoted(dev.description) +
                 ",\"estimator\":" + quoted(std::string(core::to_string(cfg.estimator.kind))) +
                 ",\"protocols\":" + quoted(protocols) + "," + rates +
                 ",\"outputs\":" + outputs_json(outs, dev.sample_rate_hz) + "}";
  return web.start(wo, slot);
}

void print_web_start(const ListenAddress& a, int port, const std::string& root) {
  const bool v6 = a.host.find(':') != std::string::npos;
  std::fprintf(stderr, "ahrs run: live view at http://%s%s%s:%d/ (page from %s)\n", v6 ? "[" : "", a.host.c_str(),
               v6 ? "]" : "", port, root.c_str());
}

void print_web_summary(const WebStats& w, std::uint32_t published) {
  std::fprintf(stderr, "  live view      %u frames published, %llu pushed; %llu streams (%llu refused: too many, %llu "
               "dropped: the client stopped reading or left), %llu requests, %llu refused\n", published,
               static_cast<unsigned long long>(w.frames_sent), static_cast<unsigned long long>(w.streams_opened),
               static_cast<unsigned long long>(w.streams_refused), static_cast<unsigned long long>(w.streams_dropped),
               static_cast<unsigned long long>(w.requests), static_cast<unsigned long long>(w.refused));
  std::fprintf(stderr,
               "                 connections: %llu refused at once (%llu: too many from one address, %llu: "
               "the server full), %llu closed by the request header deadline, %llu closed idle, %llu closed "
               "to make room "
               "for another of their address\n",
               static_cast<unsigned long long>(w.connections_refused_address + w.connections_refused_busy),
               static_cast<unsigned long long>(w.connections_refused_address),
               static_cast<unsigned long long>(w.connections_refused_busy),
               static_cast<unsigned long long>(w.header_timeouts),
               static_cast<unsigned long long>(w.idle_closed), static_cast<unsigned long long>(w.evicted));
}

// --serial: the sink; a FIFO that nobody reads yet is waited for (SIGINT/SIGTERM end the wait:
// `stopped` set). "" or the error.
std::string open_output(const RunConfig& cfg, hal::OpenedSink& sink, bool& stopped) {
  hal::SinkOptions so;
  so.baud = static_cast<std::uint32_t>(cfg.baud);
  so.file_mode = hal::FileMode::Truncate;
  auto no_reader = [&sink] {
    return !sink.sink && sink.kind == hal::SinkKind::File && sink.status == hal::Status::Disconnected &&
           sink.error.errno_value == ENXIO;
  };
  sink = hal::open_sink(cfg.serial, so);
  if (no_reader()) {
    std::fprintf(stderr,
                 "ahrs run: --serial %s: waiting for a reader on the FIFO (SIGINT or SIGTERM stops)\n",
                 cfg.serial.c_str());
    while (no_reader() && !g_signals.stop) {
      timespec ts{0, 100'000'000};
      (void)::nanosleep(&ts, nullptr);  // a signal ends it early (no SA_RESTART)
      sink = hal::open_sink(cfg.serial, so);
    }
    if (g_signals.stop && !sink.sink) {
      stopped = true;
      return {};
    }
  }
  if (!sink.sink) return "--serial " + cfg.serial + ": " + sink.error.message;
  return {};
}

// Every output's sink: the shorthand's --serial through open_output (a FIFO waited for), the others
// by their transport. "" or the error.
std::string open_outputs(const RunConfig& cfg, hal::Clock& peer_clock,
                         std::vector<std::unique_ptr<RunOutput>>& outs, bool& stopped) {
  for (const OutputSpec& spec : effective_outputs(cfg)) {
    auto o = std::make_unique<RunOutput>();
    if (spec.to.kind == TransportKind::Path) {
      hal::OpenedSink sink;
      if (std::string err = open_output(cfg, sink, stopped); !err.empty() || stopped) return err;
      o->spec = spec;
      o->sink = std::move(sink.sink);
      o->tty = sink.kind == hal::SinkKind::Serial;
    } else if (std::string err = open_transport(spec, peer_clock, *o); !err.empty()) {
      return err;
    }
    outs.push_back(std::move(o));
  }
  return {};
}

// Start-up (may allocate): signals, device, sink, recorders, the pipeline; then the loop.
int start_and_run(const char* prog, const RunConfig& cfg) {
  auto fail = [prog](const std::string& m) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(m).c_str());
    return 1;
  };
  std::string err;
  if (!(err = install_signals()).empty()) return fail(err);
  DeviceStack dev;
  if (!(err = open_device(cfg, dev)).empty()) {
    if (!dev.input_error) return fail(err);
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(err).c_str());
    return 2;  // a usage / input-file error, as in `ahrs replay`
  }
  if (cfg.latency_report && virtual_clock(cfg, dev)) {
    std::fprintf(stderr,
                 "%s: --latency-report measures data-ready -> bytes on a real clock; the simulated chip without "
                 "--realtime runs on a virtual clock, where every latency would read 0: add --realtime\n",
                 prog);
    return 2;
  }
  hal::LinuxClock peer_clock;  // times udpin's peers (real time, also on a virtual loop clock)
  std::vector<std::unique_ptr<RunOutput>> outs;
  bool stopped = false;
  if (!(err = open_outputs(cfg, peer_clock, outs, stopped)).empty()) return fail(err);
  if (stopped) {
    std::fprintf(stderr,
                 "%s: stopped by a signal while waiting for a reader on the FIFO %s (nothing was run)\n",
                 prog, cfg.serial.c_str());
    return 0;
  }
  io::ReplayCsvWriter recorder;
  io::EstimateCsvWriter estimates;
  if (!(err = open_recorders(cfg, dev, recorder, estimates)).empty()) return fail(err);
  Pipeline p(cfg.estimator);
  if (!(err = build_pipeline(cfg, dev, p)).empty()) return fail(err);
  RunLoop& loop = *p.loop;
  if (!outs.empty()) {
    loop.set_sink(outs.front()->sink.get());
    // Waited for on a virtual clock (nothing real is delayed); a tty and a network peer are real-time always.
    loop.set_output_blocking(virtual_clock(cfg, dev) && !outs.front()->tty &&
                             !outs.front()->spec.to.network());
    if (!(err = attach_outputs(outs, cfg, dev.sample_rate_hz, loop)).empty()) return fail(err);
  }
  // MAVLink answers on the transport it came from; PARAM_SET / the gyro calibration act through this.
  RunMavlinkHost mavlink_host(loop, p.estimator, cfg.estimator, cfg.attitude == AttitudeSource::Compensated);
  attach_replies(p, outs, &mavlink_host);
  if (!cfg.record.empty()) loop.set_recorder(&recorder);
  if (!cfg.estimates.empty()) loop.set_estimates(&estimates);
  loop.set_record_errors(cfg.stop_on_record_error ? RecordErrorPolicy::Stop : RecordErrorPolicy::Continue, stderr);
  std::unique_ptr<core::MagLearner> learner;
  if (!(err = attach_learner(cfg, loop, learner)).empty()) return fail(err);
  std::unique_ptr<TruthObserver> truth;
  if (dev.sim) {
    truth =
        std::make_unique<TruthObserver>(*dev.sim, dev.synthetic, cfg.mount, p.loop->options().report.frame);
    loop.set_observer(truth.get());
  }
  // The live view: started before the real-time options, so that its threads keep the normal
  // scheduling policy and every CPU (SCHED_FIFO and --cpu apply to the loop's thread).
  ReportSlot slot;
  WebServer web;
  if (cfg.web) {
    if (!(err = start_web(cfg, dev, slot, web, outs)).empty()) return fail("--web: " + err);
    loop.set_report_slot(&slot);
  }
  if (!(err = apply_realtime(cfg)).empty()) return fail(err);
  if (!cfg.quiet) print_start(cfg, dev);
  if (cfg.web && !cfg.quiet) print_web_start(*cfg.web, web.port(), cfg.web_root);
  if (!cfg.quiet && !cfg.outputs.empty()) print_outputs_start(dev, outs);
  int rc = run_and_report(prog, cfg, dev, loop, truth.get(), recorder, estimates, outs);
  if (learner && !report_learning(prog, cfg, *learner) && rc == 0) rc = 1;
  print_reply_summary(stderr, p, outs);  // what a ground station sent, per output (when it sent anything)
  if (cfg.web) {
    web.stop();
    print_web_summary(web.stats(), slot.writes());
  }
  return rc;
}

}  // namespace
}  // namespace run

int cmd_run(int argc, char** argv) {
  using namespace run;
  RunConfig cfg;
  cfg.estimator = io::default_params();
  CLI::App app{kRunHelp, argv[0]};
  Cli cli;
  add_run_options(app, cli, cfg);
  add_device_options(app, cli);
  add_output_options(app, cli, cfg);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli_parse_error(app, e, argv[0]);
  }
  std::string err;
  if (!cli.config_path.empty()) err = load_config_file(cli.config_path, cfg);
  if (err.empty()) err = apply_overrides(cli, cfg);
  if (err.empty()) err = check_output_paths(cli, cfg);
  if (err.empty() && cfg.web) err = find_web_page(cfg);
  std::string calibration_note;
  if (err.empty()) err = load_run_calibration(cfg, calibration_note);
  if (!err.empty()) {
    std::fprintf(stderr, "%s: %s\n", argv[0],
                 io::shown_message(err).c_str());  // bounded (a path from anywhere)
    return 2;
  }
  if (!cfg.quiet && !calibration_note.empty()) std::fprintf(stderr, "ahrs run: %s\n", calibration_note.c_str());
  if (!cfg.quiet && !cfg.bias_learning)
    std::fprintf(stderr, "ahrs run: %s\n", io::bias_learning_off_note(cfg.calibration).c_str());
  return start_and_run(argv[0], cfg);
}

}  // namespace ahrs::firmware
