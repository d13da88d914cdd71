// The timed loop of `ahrs run`, one typed product per hand-off:
//   hal::DataReady -> ImuSource (drivers::ImuSample) -> core::SampleConditioner (core::ConditionedSample)
//   -> core::Estimator (core::Output) -> core::make_attitude_report (core::AttitudeReport)
//   -> Encoder[] (messages) -> hal::ByteSink;  recorders and observers read the same products.
// Everything it touches is allocated before run() starts; run() itself never allocates, never
// throws, and reports every anomaly in LoopStats.
#pragma once

#include <array>
#include <atomic>
#include <csignal>
#include <cstddef>
#include <cstdint>
#include <cstdio>

#include "ahrs/core/attitude_report.hpp"
#include "ahrs/core/estimator_iface.hpp"
#include "ahrs/core/frozen_sensor.hpp"
#include "ahrs/core/gyro_check.hpp"
#include "ahrs/core/mag_learner.hpp"
#include "ahrs/core/sample_conditioner.hpp"
#include "ahrs/drivers/imu_sample.hpp"
#include "ahrs/firmware/run/encoder.hpp"
#include "ahrs/firmware/run/output_channel.hpp"
#include "ahrs/firmware/run/report_slot.hpp"
#include "ahrs/hal/byte_sink.hpp"
#include "ahrs/hal/clock.hpp"
#include "ahrs/hal/data_ready.hpp"

namespace ahrs::firmware::io {
class CsvOutput;
class ReplayCsvWriter;
class EstimateCsvWriter;
}  // namespace ahrs::firmware::io

namespace ahrs::firmware::run {

// What the loop reads samples from: the MPU-9250 driver on a real or simulated bus (adapters in
// firmware/run/devices.cpp), or a scripted source in tests.
class ImuSource {
 public:
  virtual ~ImuSource() = default;
  // Reads the sample that data-ready event `ev` announced. Ok with `out` filled; NoData when
  // the source has nothing (end of a recording: see finished()); a failure status otherwise.
  [[nodiscard]] virtual hal::Status read(const hal::DataReadyEvent& ev, drivers::ImuSample& out) noexcept = 0;
  // Called after a data-ready wait that timed out (time `now_ns` of the loop clock). A chip that
  // reset (brown-out) has lost its INT configuration and sends no data-ready edges: only this call
  // lets the driver notice the reset and run its non-blocking recovery (one state-machine step per
  // call). Ok = the device answered with a sample (`out`; the loop does not step it: it has no
  // data-ready time), NoData = nothing (e.g. recovering), a failure status otherwise.
  [[nodiscard]] virtual hal::Status service(std::int64_t /*now_ns*/, drivers::ImuSample& /*out*/) noexcept {
    return hal::Status::NoData;
  }
  // True while the source is not delivering samples because the device is being configured again
  // (the driver found the chip reset). The loop then waits in short slices and calls service()
  // after each one that times out, so the recovery state machine advances at its own deadlines.
  [[nodiscard]] virtual bool recovering() const noexcept { return false; }
  // Asks the device to reset the chip (its reset recovery: H_RESET, reconfiguration; the driver
  // then delivers kSampleReconfigured). The loop calls it when the sensor data are frozen. True
  // when a reset was started; false when the source cannot reset (the default) or is not running.
  [[nodiscard]] virtual bool reset_device(const char* /*why*/) noexcept { return false; }
  // True once a finite source (a recording, a synthetic motion of fixed length) is exhausted.
  [[nodiscard]] virtual bool finished() const noexcept { return false; }
  [[nodiscard]] virtual drivers::HealthCounters health() const noexcept = 0;
  // The time of the sample just read in the source's own time base (a recording's t_s), when
  // the source has one: the loop then writes t_s in that base. False otherwise.
  [[nodiscard]] virtual bool source_time_ns(std::int64_t& /*t_ns*/) const noexcept { return false; }
  // Text of the last failure (fixed storage inside the source).
  [[nodiscard]] virtual const char* last_error() const noexcept = 0;
};

// The magnetometer state of a driver sample (its SampleFlag bits) for the conditioner.
[[nodiscard]] core::MagState mag_state(std::uint32_t sample_flags) noexcept;
// The driver's sample as the conditioner takes it.
[[nodiscard]] core::SensorSample sensor_sample(const drivers::ImuSample& s) noexcept;

// A paced simulated device this far behind real time has stalled (the estimators' default
// dt_max_s: shorter delays are latency, longer ones lose samples as a real chip would) [ns].
inline constexpr std::int64_t kPaceStallNs = 100'000'000;

struct LoopOptions {
  std::int64_t output_period_ns = 20'000'000;     // telemetry decimation (by sample timestamps)
  // Mount rotation, calibration, magnetometer hold, frozen-sensor detection (SampleConditioner;
  // conditioner.frozen_samples = 0 turns the detection off: the default here, `ahrs run` sets
  // core::frozen_samples_for_rate()). While frozen the estimator is held (core::FrozenGuard).
  core::ConditionerConfig conditioner{};
  // Frozen sensor: the chip reset the loop asks for (ImuSource::reset_device) when a freeze is seen,
  // and again while it lasts, at least frozen_reset_backoff_min_ns of sample time apart, doubling
  // up to frozen_reset_backoff_max_ns while resets do not help (back to the minimum once the data
  // moved for frozen_reset_forget_ns). false: no reset.
  bool frozen_reset = true;
  std::int64_t frozen_reset_backoff_min_ns = 1'000'000'000;
  std::int64_t frozen_reset_backoff_max_ns = 64'000'000'000;
  std::int64_t frozen_reset_forget_ns = 10'000'000'000;
  // Which attitude the outputs carry (core::report_config of the estimator's parameters).
  core::ReportConfig report{};
  std::int64_t duration_ns = 0;            // 0 = no limit (sample time since the first sample)
  std::int64_t wait_timeout_ns = 100'000'000;  // data-ready wait slice (signals are seen in between)
  // The run stops (the source is dead) after max_consecutive_timeouts * wait_timeout_ns without a
  // data-ready event (slices shortened during a recovery count by their length).
  std::uint32_t max_consecutive_timeouts = 20;
  // Wait slice while the source is recovering (0 = 2 nominal periods, at least 1 ms, at most
  // wait_timeout_ns): the driver's recovery deadlines are 1..100 ms apart.
  std::int64_t recovery_wait_ns = 0;
  // Read / data-ready failures in a row that stop the run: at least this many, lasting at least
  // failure_budget_ns (loop clock; failures x nominal_period_ns when that is longer).
  std::uint32_t max_consecutive_failures = 50;
  std::int64_t failure_budget_ns = 1'000'000'000;
  std::int64_t nominal_period_ns = 5'000'000;   // sample period, for gap detection only
  std::int64_t reopen_backoff_min_ns = 100'000'000;
  std::int64_t reopen_backoff_max_ns = 2'000'000'000;
  // Pacing of simulated devices in real time: when set, each sample waits until
  // pace_clock time start + (t_sample - t_first). Null: as fast as possible. A loop that falls
  // behind by more than kPaceStallNs (SIGSTOP, a starved CPU) moves the loop clock (the simulated
  // chip's) on by as much: the chip's samples of that time are never read, as on a real chip.
  hal::Clock* pace_clock = nullptr;
  bool latency = false;                    // measure data-ready -> write latency
  // Re-initialise the estimator on the first sample after the driver reconfigured a reset chip
  // (kSampleReconfigured): the motion during the recovery was not seen (see loop.cpp).
  bool reinit_after_reset = true;
  // The live view's slot (set_report_slot) is written on this schedule of sample time, from the
  // first sample on, independent of the telemetry rate (every sample when the sample period is longer).
  std::int64_t publish_period_ns = 20'000'000;
};

// Latency histogram, 1 us buckets up to 20 ms, fixed storage.
class LatencyHistogram {
 public:
  static constexpr std::size_t kBuckets = 20000;
  void add(std::int64_t ns) noexcept;
  [[nodiscard]] std::uint64_t count() const noexcept { return count_; }
  // Value at quantile q in [0, 1] [ns] (bucket upper edge; max for 1.0).
  [[nodiscard]] std::int64_t quantile_ns(double q) const noexcept;
  [[nodiscard]] std::int64_t max_ns() const noexcept { return max_; }
  [[nodiscard]] std::int64_t min_ns() const noexcept { return count_ ? min_ : 0; }
  [[nodiscard]] std::uint64_t over_range() const noexcept { return over_; }

 private:
  std::array<std::uint32_t, kBuckets> buckets_{};
  std::uint64_t count_ = 0;
  std::uint64_t over_ = 0;
  std::int64_t max_ = 0;
  std::int64_t min_ = INT64_MAX;
};

struct LoopStats {
  std::uint64_t events = 0;            // data-ready events
  std::uint64_t samples = 0;           // samples read and stepped through the estimator
  std::uint64_t duplicates = 0;        // same timestamp as the previous sample: not stepped
  std::uint64_t register_duplicates = 0;  // driver flagged identical registers at a new time: stepped
  std::uint64_t non_monotonic = 0;     // timestamp went backwards: not stepped
  std::uint64_t gyro_inconsistent =
      0;  // samples whose gyro disagreed with the accelerometer (core::GyroConsistency): not used
  std::uint64_t mag_invalid = 0;  // samples the driver flagged kSampleMagInvalid (no AK8963 value: 6-axis)
  std::uint64_t mag_zero = 0;  // fresh magnetometer samples of exactly 0, 0, 0 (dead or absent: 6-axis)
  std::uint64_t missed_events = 0;     // data-ready reported missed periods/edges
  std::uint64_t late_events = 0;       // data-ready delivered late
  std::uint64_t pace_stalls =
      0;  // --realtime simulated devices: the loop fell behind real time (late_events too)
  std::uint64_t gaps = 0;              // timestamp gaps > 1.5 nominal periods
  std::uint64_t gap_samples = 0;       // samples missing in those gaps (estimated from dt)
  std::uint64_t timeouts = 0;          // data-ready waits that ended without an event
  std::uint64_t service_reads = 0;     // ImuSource::service() calls after those timeouts
  std::uint64_t service_samples = 0;   //   ... that returned a sample (device alive, no data-ready edge)
  std::uint64_t service_failures = 0;  //   ... that returned a failure
  std::uint64_t recoveries = 0;        // times the source entered recovery (seen by the loop)
  std::uint64_t reconfigured = 0;      // samples flagged kSampleReconfigured (first after a recovery)
  std::uint64_t estimator_resets = 0;  // estimator re-initialised after a reconfiguration
  std::uint64_t frozen_episodes = 0;   // frozen-sensor episodes (identical gyro + accel reads)
  std::uint64_t frozen_samples = 0;    //   ... samples held in them (the estimator not stepped)
  std::uint64_t frozen_resets = 0;     //   ... chip resets tried (ImuSource::reset_device)
  std::uint64_t frozen_resumes = 0;    //   ... data moved again: the estimator re-initialised
  std::int64_t max_gap_ns = 0;         // largest timestamp step between stepped samples
  std::uint64_t drdy_failures = 0;
  std::uint64_t read_failures = 0;     // driver read returned a failure
  std::uint64_t no_data = 0;           // driver had no new sample for an event
  std::uint64_t outputs = 0;           // telemetry slots (decimated samples)
  std::uint64_t messages = 0;          // MAVLink frames + NMEA sentences + text lines encoded
  std::uint64_t messages_suppressed = 0;  // ... not sent: a value was not finite (MessageOut::suppressed)
  std::uint64_t bytes_written = 0;
  std::uint64_t bytes_dropped = 0;  // not accepted by the device (short write, device gone), or
                                    // accepted into a buffer the device refused to the end
  std::uint64_t short_writes = 0;
  std::uint64_t output_waits = 0;      // waits for a full output that is waited for (set_output_blocking)
  std::uint64_t write_failures = 0;    // write reported a failure (device gone, I/O error)
  std::uint64_t reopen_attempts = 0;
  std::uint64_t reopens = 0;           // successful reopen after a failure
  std::uint64_t hup_reopens = 0;       // SIGHUP-requested reopens
  char output_error[160] = {};         // the output's first write failure ("" = none)
  std::uint64_t record_failures = 0;   // recorder / estimate writer calls that lost rows
  bool record_stopped = false;         // a lost row ended the run (RecordErrorPolicy::Stop)
  std::uint64_t est_flag_counts[core::kOutputFlagCount] = {};  // per OutputFlag bit: steps with it set
  core::Vec3f gyro_bias_rads{};  // the estimator's gyro bias at the last sample [rad/s]
  std::uint64_t mag_learned = 0;  // learned magnetometer fits applied (set_mag_learner)
  std::int64_t first_t_ns = 0;
  std::int64_t last_t_ns = 0;
  std::int64_t wall_start_ns = 0;      // loop clock at start and end
  std::int64_t wall_end_ns = 0;
  bool stopped_by_signal = false;
  bool source_finished = false;
  bool duration_reached = false;
  bool failed = false;                 // stopped by consecutive failures
  char failure[320] = {};
};

// Flags the signal handlers set; run() polls them.
struct LoopSignals {
  volatile std::sig_atomic_t stop = 0;
  volatile std::sig_atomic_t hup = 0;
};

// What a failed write of --record / --estimates does to the run: the loop goes on (the writer keeps
// its file whole-lined and counts the rows it drops; attitude keeps streaming) or ends (failed).
enum class RecordErrorPolicy : std::uint8_t { Continue, Stop };

// Called for every stepped sample (tests and the accuracy summary); must not allocate.
class SampleObserver {
 public:
  virtual ~SampleObserver() = default;
  // `s`: the estimator's input (body frame), `out`: what it made of it.
  virtual void on_sample(const core::ConditionedSample& s, const core::Output& out) noexcept = 0;
};

class RunLoop final : private MessageOut {
 public:
  // Fails (ok() false, error() says why) when opt.conditioner is not usable.
  RunLoop(const LoopOptions& opt, hal::Clock& clock, hal::DataReady& drdy, ImuSource& imu,
          core::Estimator& estimator) noexcept;
  [[nodiscard]] bool ok() const noexcept { return config_error_[0] == '\0'; }
  [[nodiscard]] const char* error() const noexcept { return config_error_; }

  // The encoders of each output slot, in order (at most kMaxEncoders; they must outlive run()).
  void set_encoders(std::span<Encoder* const> encoders) noexcept;
  void set_sink(hal::ByteSink* sink) noexcept { sink_ = sink; }
  // One more output (--output beyond the first: its own encoders, sink and rate; real-time, never
  // waited for). It must outlive run(). False when kMaxOutputs - 1 are already added.
  bool add_output(OutputChannel* ch) noexcept;
  [[nodiscard]] std::span<OutputChannel* const> outputs() const noexcept {
    return {channels_.data(), n_channels_};
  }
  // The first output's counters (the sink of set_sink: LoopStats, or the sink's fanout() for a socket).
  [[nodiscard]] OutputCounters primary_counters() const noexcept;
  // true: a full output is waited for (wait_writable, a stop signal ends the wait) and gets every
  // byte: for a pipe, FIFO or file on a virtual clock, where waiting delays nothing real. false
  // (default): real-time, never waited for: what the device does not take is dropped, counted,
  // and said on the report stream (set_record_errors) when it starts and at most every 10 s of
  // sample time after; the output's first write failure is said once.
  void set_output_blocking(bool block) noexcept { block_output_ = block; }
  void set_recorder(io::ReplayCsvWriter* w) noexcept { record_ = w; }
  void set_estimates(io::EstimateCsvWriter* w) noexcept { estimates_ = w; }
  // The first failed write of each writer is reported at once on `report` (null: not reported);
  // the telemetry output's failure and drops too.
  void set_record_errors(RecordErrorPolicy policy, std::FILE* report) noexcept {
    record_policy_ = policy;
    record_report_ = report;
  }
  void set_observer(SampleObserver* o) noexcept { observer_ = o; }
  // The online magnetometer fit (--learn-calibration; null: none). Stepped after the estimator on
  // every sample with the raw field and the estimator's flags; a fit it accepts replaces the
  // conditioner's magnetometer correction from the next sample on (LoopStats::mag_learned).
  void set_mag_learner(core::MagLearner* l) noexcept { learner_ = l; }
  // The slot the live view reads (null: none). The loop writes the report and its counters into
  // it every publish_period_ns of sample time: a seqlock write, no wait, no heap.
  void set_report_slot(ReportSlot* slot) noexcept { slot_ = slot; }

  // Runs until a stop signal, the duration, the end of the source, or persistent failure.
  void run(LoopSignals& signals) noexcept;

  [[nodiscard]] const LoopStats& stats() const noexcept { return stats_; }
  [[nodiscard]] const LoopOptions& options() const noexcept { return opt_; }
  [[nodiscard]] const core::SampleConditioner& conditioner() const noexcept { return conditioner_; }
  // Which attitude the reports carry from the next sample on (a declination set live over MAVLink).
  void set_report_config(const core::ReportConfig& rc) noexcept { opt_.report = rc; }
  [[nodiscard]] const LatencyHistogram& latency() const noexcept { return latency_; }
  [[nodiscard]] const core::Output& last_output() const noexcept { return last_out_; }
  [[nodiscard]] const core::AttitudeReport& last_report() const noexcept { return last_report_; }

 private:
  // State of run() between events (waits, failures in a row, recovery).
  struct RunState {
    std::int64_t quiet_budget_ns = 0;
    std::int64_t quiet_ns = 0;  // waited without an event since the last one (or the start)
    std::int64_t quiet_slices_ns = 0;
    std::int64_t quiet_since_ns = 0;
    std::uint32_t consecutive_timeouts = 0;
    std::uint32_t consecutive_failures = 0;
    std::int64_t failing_since_ns = 0;  // loop clock at the first failure of the current run of them
    bool was_recovering = false;
    bool suspect = false;  // the last read or service call failed
  };
  bool persistent_failure(RunState& st) noexcept;
  void fail_quiet(const RunState& st, hal::Status service_status) noexcept;
  bool on_timeout(RunState& st, std::int64_t slice_ns, drivers::ImuSample& sample) noexcept;
  bool on_event(RunState& st, hal::Status ws, const hal::DataReadyEvent& ev, drivers::ImuSample& sample) noexcept;
  void process(const hal::DataReadyEvent& ev, const drivers::ImuSample& s) noexcept;
  void pace(std::int64_t t_ns) noexcept;                                  // --realtime pacing of a simulated device
  void count_time(const core::ConditionedSample& c, std::int64_t t_ns) noexcept;  // gaps; the first sample's origin
  void emit(const hal::DataReadyEvent& ev, const core::AttitudeReport& r) noexcept;
  bool emit_channels(const drivers::ImuSample& s, const core::Output& out, bool report_made) noexcept;
  void frozen(std::int64_t t_ns) noexcept;
  void publish(const drivers::ImuSample& s, const core::Output& out, bool report_made) noexcept;
  void message(std::span<const std::uint8_t> bytes) noexcept override;
  void suppressed() noexcept override { ++stats_.messages_suppressed; }
  void service_sink(bool hup) noexcept;
  void output_dropped(std::size_t n, bool quiet) noexcept;
  void output_failed() noexcept;
  void finish_output() noexcept;
  void report_line(const char* line) noexcept;
  void sink_reopened() noexcept;
  void fail(const char* what, const char* detail) noexcept;
  void write_records(double t_s, const drivers::ImuSample& s, const core::Output& out) noexcept;
  void flush_records() noexcept;
  void record_failed(const io::CsvOutput& w, const char* option) noexcept;
  void mag_zero_seen(std::int64_t t_ns) noexcept;
  void learn(const core::SensorSample& raw, const core::ConditionedSample& c, const core::Output& out,
             double t_s) noexcept;

  LoopOptions opt_;
  hal::Clock& clock_;
  hal::DataReady& drdy_;
  ImuSource& imu_;
  core::Estimator& est_;
  core::SampleConditioner conditioner_{};
  core::ConditionedSample cond_{};  // the conditioner's product of the current sample
  core::GyroConsistency gyro_check_{};  // a gyro that disagrees with the accelerometer is not used
  core::FrozenGuard frozen_guard_{};
  std::int64_t next_frozen_reset_ns_ = 0;  // sample time before which no frozen reset is tried
  std::int64_t frozen_backoff_ns_ = 0;
  std::int64_t frozen_last_ns_ = 0;  // sample time of the last frozen sample
  std::array<Encoder*, kMaxEncoders> encoders_{};
  std::size_t n_encoders_ = 0;
  std::array<OutputChannel*, kMaxOutputs> channels_{};  // the outputs after the first
  std::size_t n_channels_ = 0;
  char config_error_[160] = {};
  hal::ByteSink* sink_ = nullptr;
  io::ReplayCsvWriter* record_ = nullptr;
  io::EstimateCsvWriter* estimates_ = nullptr;
  SampleObserver* observer_ = nullptr;
  core::MagLearner* learner_ = nullptr;
  ReportSlot* slot_ = nullptr;
  LiveFrame frame_{};                  // what publish() writes into slot_ (a member: no stack copy per call)
  std::int64_t next_publish_ns_ = 0;
  RecordErrorPolicy record_policy_ = RecordErrorPolicy::Continue;
  std::FILE* record_report_ = stderr;
  bool record_reported_ = false;     // --record's first failure printed
  bool estimates_reported_ = false;  // --estimates' first failure printed
  bool mag_zero_reported_ = false;   // the first all-zero magnetometer sample printed
  std::int64_t records_flushed_ns_ = 0;  // sample time of the last flush of the writers

  LoopStats stats_{};
  LatencyHistogram latency_{};
  core::Output last_out_{};
  core::AttitudeReport last_report_{};
  std::int64_t origin_ns_ = 0;
  bool have_prev_ = false;
  std::int64_t next_output_ns_ = 0;
  std::int64_t pace_start_ns_ = 0;
  // sink state
  bool sink_down_ = false;
  std::uint64_t sink_seen_ = 0;  // the sink's fanout()->clients_seen at the last slot (sockets)
  bool block_output_ = false;
  const LoopSignals* signals_ = nullptr;  // run()'s, for the waits of a blocking output
  bool drop_reported_ = false;            // a drop line was said (rate-limited after)
  std::int64_t drop_report_t_ns_ = 0;     // sample time of the last drop line
  std::uint64_t dropped_at_report_ = 0;   // bytes_dropped at the last drop line
  std::int64_t reopen_at_ns_ = 0;
  std::int64_t backoff_ns_ = 0;
};

}  // namespace ahrs::firmware::run
