// The timed loop of `ahrs run`. No heap, no exceptions, every anomaly counted.
#include "ahrs/firmware/run/loop.hpp"

#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "ahrs/firmware/io/csv_writers.hpp"

namespace ahrs::firmware::run {

core::MagState mag_state(std::uint32_t f) noexcept {
  if ((f & (drivers::kSampleMagOverflow | drivers::kSampleMagInvalid)) != 0) return core::MagState::Invalid;
  if ((f & drivers::kSampleMagStale) != 0) return core::MagState::Held;
  if ((f & drivers::kSampleMagFresh) != 0) return core::MagState::Fresh;
  return core::MagState::Invalid;
}

core::SensorSample sensor_sample(const drivers::ImuSample& s) noexcept {
  core::SensorSample c;
  c.t_ns = s.t_ns;
  c.gyr_rads = s.gyr_rads;
  c.acc_ms2 = s.acc_ms2;
  c.mag_uT = s.mag_uT;
  c.temp_degC = s.temp_degC;
  c.mag = mag_state(s.flags);
  // A saturated axis (at the configured full scale) is not the true value: the estimator must not
  // use it, nor learn a bias from it.
  c.gyr_valid = (s.flags & drivers::kSampleGyrSaturated) == 0;
  c.acc_valid = (s.flags & drivers::kSampleAccSaturated) == 0;
  return c;
}

// ---- latency histogram ----------------------------------------------------------------------

void LatencyHistogram::add(std::int64_t ns) noexcept {
  if (ns < 0) ns = 0;
  ++count_;
  if (ns > max_) max_ = ns;
  if (ns < min_) min_ = ns;
  const std::int64_t us = ns / 1000;
  if (us >= static_cast<std::int64_t>(kBuckets)) {
    ++over_;
    return;
  }
  ++buckets_[static_cast<std::size_t>(us)];
}

std::int64_t LatencyHistogram::quantile_ns(double q) const noexcept {
  if (count_ == 0) return 0;
  if (q >= 1.0) return max_;
  const auto target = static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(count_)));
  std::uint64_t acc = 0;
  for (std::size_t i = 0; i < kBuckets; ++i) {
    acc += buckets_[i];
    if (acc >= target && acc > 0) {
      const std::int64_t upper = static_cast<std::int64_t>(i + 1) * 1000;
      return upper < max_ ? upper : max_;
    }
  }
  return max_;  // in the over-range part
}

// ---- loop -----------------------------------------------------------------------------------

RunLoop::RunLoop(const LoopOptions& opt, hal::Clock& clock, hal::DataReady& drdy, ImuSource& imu,
                 core::Estimator& estimator) noexcept
    : opt_(opt), clock_(clock), drdy_(drdy), imu_(imu), est_(estimator) {
  backoff_ns_ = opt_.reopen_backoff_min_ns;
  const char* err = conditioner_.configure(opt_.conditioner);
  if (err[0] != '\0') std::snprintf(config_error_, sizeof config_error_, "%s", err);
  frozen_guard_.configure(opt_.conditioner.frozen_samples);
  frozen_backoff_ns_ = opt_.frozen_reset_backoff_min_ns;
}

void RunLoop::set_encoders(std::span<Encoder* const> encoders) noexcept {
  n_encoders_ = 0;
  for (Encoder* e : encoders)
    if (e != nullptr && n_encoders_ < encoders_.size()) encoders_[n_encoders_++] = e;
}

bool RunLoop::add_output(OutputChannel* ch) noexcept {
  if (ch == nullptr || n_channels_ + 1 >= kMaxOutputs) return false;
  channels_[n_channels_++] = ch;
  return true;
}

OutputCounters RunLoop::primary_counters() const noexcept {
  OutputCounters c;
  c.slots = stats_.outputs;
  c.messages = stats_.messages;
  c.suppressed = stats_.messages_suppressed;
  c.bytes = stats_.bytes_written;
  c.dropped = stats_.bytes_dropped;
  c.write_failures = stats_.write_failures;
  c.reopens = stats_.reopens;
  if (sink_ == nullptr) return c;
  if (sink_->fanout() != nullptr) {
    // A socket counts per receiver; what was dropped while it was down is the loop's count.
    const std::uint64_t loop_dropped = c.dropped;
    merge_sink_counters(sink_, c);
    c.dropped += loop_dropped;
  } else {
    c.clients = sink_->is_open() && !sink_down_ ? 1u : 0u;
  }
  return c;
}

void RunLoop::fail(const char* what, const char* detail) noexcept {
  stats_.failed = true;
  std::snprintf(stats_.failure, sizeof stats_.failure, "%s: %s", what, detail);
}

// Persistent failure: max_consecutive_failures in a row that also span failure_budget_ns (by the
// loop clock, or by failures x nominal period when the clock does not move). A chip in its
// 100 ms reset fails every read on I2C: at 1 kHz that is 100 failures, and must not end the run.
bool RunLoop::persistent_failure(RunState& st) noexcept {
  const std::int64_t now = clock_.now_ns();
  if (st.consecutive_failures++ == 0) st.failing_since_ns = now;
  if (st.consecutive_failures < opt_.max_consecutive_failures) return false;
  std::int64_t span = now - st.failing_since_ns;
  const std::int64_t by_count = static_cast<std::int64_t>(st.consecutive_failures) * opt_.nominal_period_ns;
  if (span < by_count) span = by_count;
  return span >= opt_.failure_budget_ns;
}

// The source stayed quiet for the whole budget: say why, as far as the last service call tells.
void RunLoop::fail_quiet(const RunState& st, hal::Status service_status) noexcept {
  char msg[180];
  const int n = std::snprintf(msg, sizeof msg, "no data-ready event for %lld ms (%u waits)",
                              static_cast<long long>(st.quiet_ns / 1'000'000), st.consecutive_timeouts);
  const std::size_t at = n > 0 && static_cast<std::size_t>(n) < sizeof msg ? static_cast<std::size_t>(n) : 0;
  if (imu_.recovering())
    std::snprintf(msg + at, sizeof msg - at, "; the device did not come back from a reset");
  else if (service_status == hal::Status::Ok)
    std::snprintf(msg + at, sizeof msg - at, "; the device answers reads: the data-ready line gives no edges");
  else if (service_status != hal::Status::NoData)
    std::snprintf(msg + at, sizeof msg - at, "; the device does not answer either");
  const char* detail = imu_.last_error();
  if (service_status != hal::Status::Ok && detail != nullptr && detail[0] != '\0') {
    char full[sizeof stats_.failure - 24];
    std::snprintf(full, sizeof full, "%s (last device error: %s)", msg, detail);
    fail("data-ready", full);
  } else {
    fail("data-ready", msg);
  }
}

// A data-ready wait of `slice_ns` timed out. False: the run ends (the source is dead or finished).
bool RunLoop::on_timeout(RunState& st, std::int64_t slice_ns, drivers::ImuSample& sample) noexcept {
  ++stats_.timeouts;
  ++st.consecutive_timeouts;
  st.quiet_slices_ns += slice_ns;
  // waited: by the clock when it moves (a slice can outlast its timeout), else by the slices
  st.quiet_ns = clock_.now_ns() - st.quiet_since_ns;
  if (st.quiet_ns < st.quiet_slices_ns) st.quiet_ns = st.quiet_slices_ns;
  // No edge: a chip that reset has lost its INT configuration. The driver notices the
  // reset and runs its recovery only when it is called, so call it now.
  ++stats_.service_reads;
  const hal::Status ss = imu_.service(clock_.now_ns(), sample);
  if (ss == hal::Status::Ok) ++stats_.service_samples;
  else if (ss != hal::Status::NoData) ++stats_.service_failures;
  st.suspect = ss != hal::Status::Ok && ss != hal::Status::NoData;
  if (imu_.recovering() && !st.was_recovering) {
    ++stats_.recoveries;
    st.was_recovering = true;
  }
  // Dead: the quiet budget spent AND at least max_consecutive_timeouts waits (at low sample rates a
  // wait lasts a period: the driver's recovery advances one step per service call and needs them).
  if (st.quiet_ns < st.quiet_budget_ns || st.consecutive_timeouts < opt_.max_consecutive_timeouts) return true;
  if (imu_.finished()) stats_.source_finished = true;
  else fail_quiet(st, ss);
  return false;
}

// A data-ready event (or a failed wait, `ws`). False: the run ends.
bool RunLoop::on_event(RunState& st, hal::Status ws, const hal::DataReadyEvent& ev, drivers::ImuSample& sample) noexcept {
  st.quiet_ns = 0;
  st.quiet_slices_ns = 0;
  st.quiet_since_ns = clock_.now_ns();
  st.consecutive_timeouts = 0;
  if (ws != hal::Status::Ok) {
    if (imu_.finished()) {  // a simulated chip's data-ready ends with its source
      stats_.source_finished = true;
      return false;
    }
    ++stats_.drdy_failures;
    if (!persistent_failure(st)) return true;
    fail("data-ready", drdy_.last_error().message);
    return false;
  }
  ++stats_.events;
  stats_.missed_events += ev.missed;
  if (ev.late) ++stats_.late_events;
  const hal::Status rs = imu_.read(ev, sample);
  st.suspect = rs != hal::Status::Ok && rs != hal::Status::NoData;
  if (rs == hal::Status::NoData) {
    ++stats_.no_data;
    if (!imu_.finished()) return true;
    stats_.source_finished = true;
    return false;
  }
  if (rs != hal::Status::Ok) {
    ++stats_.read_failures;
    if (!persistent_failure(st)) return true;
    fail("device", imu_.last_error());
    return false;
  }
  st.consecutive_failures = 0;
  process(ev, sample);
  if (stats_.record_stopped) return false;
  if (opt_.duration_ns > 0 && stats_.samples > 0 && stats_.last_t_ns - stats_.first_t_ns >= opt_.duration_ns) {
    stats_.duration_reached = true;
    return false;
  }
  return true;
}

void RunLoop::run(LoopSignals& signals) noexcept {
  stats_.wall_start_ns = clock_.now_ns();
  if (opt_.pace_clock) pace_start_ns_ = opt_.pace_clock->now_ns();
  RunState st;
  // Dead-source budget: this much waiting without a data-ready event stops the run.
  st.quiet_budget_ns =
      opt_.wait_timeout_ns * static_cast<std::int64_t>(opt_.max_consecutive_timeouts > 0 ? opt_.max_consecutive_timeouts : 1);
  std::int64_t recovery_slice_ns = opt_.recovery_wait_ns;
  if (recovery_slice_ns <= 0) {
    recovery_slice_ns = 2 * opt_.nominal_period_ns;
    if (recovery_slice_ns < 1'000'000) recovery_slice_ns = 1'000'000;
  }
  if (recovery_slice_ns > opt_.wait_timeout_ns) recovery_slice_ns = opt_.wait_timeout_ns;
  st.quiet_since_ns = stats_.wall_start_ns;
  hal::DataReadyEvent ev{};
  drivers::ImuSample sample{};
  signals_ = &signals;
  while (true) {
    if (signals.stop) {
      stats_.stopped_by_signal = true;
      break;
    }
    const bool hup = signals.hup != 0;
    if (hup) signals.hup = 0;
    service_sink(hup);
    if (imu_.finished()) {
      stats_.source_finished = true;
      break;
    }
    const bool recovering = imu_.recovering();
    if (recovering && !st.was_recovering) ++stats_.recoveries;
    st.was_recovering = recovering;
    // Short slices while the device is recovering, or after a failed read (a chip that NACKs may
    // be in its reset: the next call tells, and it sends no edge to wake the loop).
    const std::int64_t slice_ns = recovering || st.suspect ? recovery_slice_ns : opt_.wait_timeout_ns;
    const hal::Status ws = drdy_.wait(slice_ns, ev);
    // NoData: a signal interrupted the wait; Timeout: nothing in this slice.
    if (ws == hal::Status::NoData) continue;
    if (!(ws == hal::Status::Timeout ? on_timeout(st, slice_ns, sample) : on_event(st, ws, ev, sample))) break;
  }
  flush_records();
  finish_output();
  signals_ = nullptr;
  stats_.wall_end_ns = clock_.now_ns();
}

// --realtime on a simulated device: wait for the sample's due time on the real clock.
void RunLoop::pace(std::int64_t t_ns) noexcept {
  const std::int64_t due_ns = pace_start_ns_ + (t_ns - stats_.first_t_ns);
  (void)opt_.pace_clock->sleep_until(due_ns);
  // Fallen behind real time by more than kPaceStallNs (SIGSTOP, a starved CPU): a real chip
  // would have gone on sampling meanwhile, so the simulated one does too. This sample is late;
  // the loop clock (the simulated chip's, virtual) catches up, and the chip's samples of that
  // time pass unseen: its data-ready reports them missed, the estimator sees the gap (a stall).
  const std::int64_t behind_ns = opt_.pace_clock->now_ns() - due_ns;
  if (behind_ns > kPaceStallNs) {
    ++stats_.late_events;
    ++stats_.pace_stalls;
    (void)clock_.sleep_until(clock_.now_ns() + behind_ns);
  }
}

// The sample's time: gaps counted; the first sample sets the time origin and the schedules.
void RunLoop::count_time(const core::ConditionedSample& c, std::int64_t t_ns) noexcept {
  if (have_prev_) {
    if (c.dt_ns > stats_.max_gap_ns) stats_.max_gap_ns = c.dt_ns;
    if (opt_.nominal_period_ns > 0 && c.dt_ns * 2 > opt_.nominal_period_ns * 3) {
      ++stats_.gaps;
      stats_.gap_samples += static_cast<std::uint64_t>((c.dt_ns + opt_.nominal_period_ns / 2) / opt_.nominal_period_ns - 1);
    }
    return;
  }
  stats_.first_t_ns = t_ns;
  // t_s = 0 at the first sample, or the source's own time base when the source has one (a
  // recording replayed through the simulated chip keeps the recording's t_s).
  std::int64_t src_ns = 0;
  origin_ns_ = imu_.source_time_ns(src_ns) ? t_ns - src_ns : t_ns;
  next_output_ns_ = t_ns;
  next_publish_ns_ = t_ns;
  for (std::size_t i = 0; i < n_channels_; ++i) channels_[i]->start(t_ns);
}

void RunLoop::process(const hal::DataReadyEvent& ev, const drivers::ImuSample& s) noexcept {
  // Duplicates and time going backwards are counted and not stepped (the conditioner says which):
  // a repeated sample carries no new information and a non-positive dt has no meaning.
  core::ConditionedSample& c = cond_;  // a member: no per-sample initialisation
  const core::SensorSample raw = sensor_sample(s);
  const core::Conditioned verdict = conditioner_.condition(raw, c);
  if (verdict == core::Conditioned::Duplicate) {
    ++stats_.duplicates;
    return;
  }
  // Registers identical to the previous read at a new data-ready time: counted (and flagged in the
  // recording), but stepped: it is the chip's value for this instant (identical counts happen at
  // rest), and skipping it would stretch dt over two periods. A stuck chip shows as a run of these.
  if (have_prev_ && (s.flags & drivers::kSampleDuplicate) != 0) ++stats_.register_duplicates;
  if ((s.flags & drivers::kSampleReconfigured) != 0) {
    ++stats_.reconfigured;
    // The chip was found reset and configured again: the samples of the recovery (a few hundred
    // ms) are lost, and the EKF does not predict over a gap longer than dt_max_s, so it would carry
    // an attitude that missed that motion and converge back slowly (synthetic motion, 0.4-0.6 s
    // gap at 4 s: 7-15 deg RMS attitude error from 6 to 10 s instead of 4.5-5). Start again from
    // this sample. The gyro bias is a property of the sensor, not of the chip's configuration:
    // reinitialise() keeps what the estimator learned of it.
    if (opt_.reinit_after_reset) {
      est_.reinitialise();
      ++stats_.estimator_resets;
    }
  }
  if (verdict == core::Conditioned::Backwards) {
    ++stats_.non_monotonic;
    return;
  }
  if (opt_.pace_clock && have_prev_) pace(s.t_ns);
  count_time(c, s.t_ns);
  // A gyro that disagrees with the accelerometer (an offset of hundreds of deg/s that does not
  // saturate the chip): not used, flagged gyro_invalid (the attitude is not valid), counted.
  if (gyro_check_.step(c.in.gyr_rads, c.in.acc_ms2, c.first ? 0.0f : c.in.dt_s)) {
    c.in.gyr_valid = false;
    ++stats_.gyro_inconsistent;
  }
  if (c.in.mag_fresh && c.in.mag_uT[0] == 0.0f && c.in.mag_uT[1] == 0.0f && c.in.mag_uT[2] == 0.0f)
    mag_zero_seen(s.t_ns);
  if ((s.flags & drivers::kSampleMagInvalid) != 0) ++stats_.mag_invalid;
  const core::Output out = frozen_guard_.step(est_, c);
  if (frozen_guard_.frozen()) frozen(s.t_ns);
  if (frozen_guard_.resumed()) ++stats_.frozen_resumes;
  last_out_ = out;
  have_prev_ = true;
  ++stats_.samples;
  stats_.last_t_ns = s.t_ns;
  stats_.gyro_bias_rads = out.gyro_bias_rads;
  for (std::size_t b = 0; b < core::kOutputFlagCount; ++b)
    if (out.flags & (1u << b)) ++stats_.est_flag_counts[b];

  const double t_s = static_cast<double>(s.t_ns - origin_ns_) * 1e-9;
  write_records(t_s, s, out);
  if (observer_) observer_->on_sample(c, out);
  if (learner_ != nullptr) learn(raw, c, out, t_s);

  bool report_made = false;
  if (s.t_ns >= next_output_ns_) {
    // Absolute schedule on sample time: next slot = first slot after this sample (no drift,
    // no burst after a gap).
    const std::int64_t behind = s.t_ns - next_output_ns_;
    next_output_ns_ += (behind / opt_.output_period_ns + 1) * opt_.output_period_ns;
    last_report_ = core::make_attitude_report(out, c, s.flags, origin_ns_, opt_.report);
    report_made = true;
    emit(ev, last_report_);
  }
  if (n_channels_ > 0) report_made = emit_channels(s, out, report_made);
  if (slot_ != nullptr && s.t_ns >= next_publish_ns_) publish(s, out, report_made);
}

// The online magnetometer fit: the raw (sensor-frame, uncalibrated) field, what the estimator made
// of it; an accepted fit corrects the field from the next sample on.
void RunLoop::learn(const core::SensorSample& raw, const core::ConditionedSample& c, const core::Output& out,
                    double t_s) noexcept {
  learner_->step(t_s, c.first ? 0.0f : c.in.dt_s, raw.mag_uT, raw.mag == core::MagState::Fresh, raw.acc_ms2,
                 raw.gyr_rads, out.flags);
  core::Vec3f off{};
  core::Mat3f m{};
  if (learner_->take_update(off, m) && conditioner_.set_mag_calibration(off, m)) ++stats_.mag_learned;
}

// A frozen sample (held by the guard): counted; a chip reset is asked for at the first one of an
// episode and again while the freeze lasts, with a backoff that doubles while resets do not help.
void RunLoop::frozen(std::int64_t t_ns) noexcept {
  ++stats_.frozen_samples;
  if (frozen_guard_.episode_started()) {
    ++stats_.frozen_episodes;
    // The data moved for a while since the last freeze: resets are worth trying at once again.
    if (stats_.frozen_episodes > 1 && t_ns - frozen_last_ns_ >= opt_.frozen_reset_forget_ns) {
      frozen_backoff_ns_ = opt_.frozen_reset_backoff_min_ns;
      next_frozen_reset_ns_ = t_ns;
    }
  }
  frozen_last_ns_ = t_ns;
  if (!opt_.frozen_reset || t_ns < next_frozen_reset_ns_) return;
  if (!imu_.reset_device("sensor data frozen (gyro and accelerometer registers identical)")) return;
  ++stats_.frozen_resets;
  next_frozen_reset_ns_ = t_ns + frozen_backoff_ns_;
  frozen_backoff_ns_ = frozen_backoff_ns_ * 2 > opt_.frozen_reset_backoff_max_ns
                           ? opt_.frozen_reset_backoff_max_ns
                           : frozen_backoff_ns_ * 2;
}

namespace {
void live_output(LiveOutput& l, const OutputCounters& c) noexcept {
  l.bytes = c.bytes;
  l.messages = c.messages;
  l.dropped = c.dropped;
  l.clients = c.clients;
  l.clients_dropped = static_cast<std::uint32_t>(c.clients_dropped);
}
}  // namespace

// The live view's frame: this sample's report (the telemetry's when it made one) and the counters;
// one seqlock write (no wait for readers, no heap). Same absolute schedule as the telemetry.
void RunLoop::publish(const drivers::ImuSample& s, const core::Output& out, bool report_made) noexcept {
  if (opt_.publish_period_ns > 0) {
    const std::int64_t behind = s.t_ns - next_publish_ns_;
    next_publish_ns_ += (behind / opt_.publish_period_ns + 1) * opt_.publish_period_ns;
  }
  LiveFrame& f = frame_;
  f.report = report_made ? last_report_ : core::make_attitude_report(out, cond_, s.flags, origin_ns_, opt_.report);
  f.samples = stats_.samples;
  f.missed_events = stats_.missed_events;
  f.late_events = stats_.late_events;
  f.gaps = stats_.gaps;
  f.read_failures = stats_.read_failures;
  // Each step has at most one of: no fresh field (stale), an unusable one (rejected), a disturbed one.
  const auto count = [this](std::uint32_t flag) { return stats_.est_flag_counts[std::countr_zero(flag)]; };
  const std::uint64_t stale = count(core::kFlagMagStale);
  const std::uint64_t rejected = count(core::kFlagMagRejected) + count(core::kFlagMagDisturbed);
  f.mag_rejected = rejected;
  f.mag_used = stats_.samples > stale + rejected ? stats_.samples - stale - rejected : 0;
  f.outputs = stats_.outputs;
  f.bytes_dropped = stats_.bytes_dropped;
  f.span_ns = s.t_ns - stats_.first_t_ns;
  const drivers::HealthCounters h = imu_.health();
  f.bus_errors = h.bus_errors;
  f.drdy_missed_driver = h.data_ready_missed;
  f.resets = h.resets;
  f.mag_overflows = h.mag_overflows;
  if (learner_ != nullptr) {
    const core::MagLearnerStatus& ls = learner_->status();
    f.mag_learn = 1u + static_cast<std::uint32_t>(ls.state);
    f.mag_learn_coverage = ls.fit.coverage;
    f.mag_learn_residual_uT = ls.applied.residual_uT;
    f.mag_learn_field_uT = ls.applied.field_uT;
    f.mag_learn_dip_deg = ls.applied.dip_deg;
    f.mag_learn_age_s = ls.age_s;
  }
  f.n_outputs = 0;
  if (sink_ != nullptr) live_output(f.per_output[f.n_outputs++], primary_counters());
  for (std::size_t i = 0; i < n_channels_ && f.n_outputs < f.per_output.size(); ++i)
    live_output(f.per_output[f.n_outputs++], channels_[i]->counters());
  slot_->write(f);
}

// A magnetometer sample of exactly 0, 0, 0 (a real AK8963 always has noise: dead, not connected, a
// recording without one): counted, and said once as it happens (fixed buffer, one fputs).
void RunLoop::mag_zero_seen(std::int64_t t_ns) noexcept {
  ++stats_.mag_zero;
  if (mag_zero_reported_ || record_report_ == nullptr) return;
  mag_zero_reported_ = true;
  char msg[320];
  std::snprintf(msg, sizeof msg,
                "ahrs run: warning: the magnetometer reads exactly 0, 0, 0 (first at t = %.3f s): dead, not "
                "connected or not recorded; the estimator runs 6-axis without a heading while it does (flags "
                "mag_rejected and no_heading; the summary counts the samples)\n",
                static_cast<double>(t_ns - stats_.first_t_ns) * 1e-9);
  std::fputs(msg, record_report_);
  std::fflush(record_report_);
}

// ---- recorders ------------------------------------------------------------------------------

namespace {
// The writers' blocks go to the file at least this often (sample time), so that a failing disk is
// seen within this time also at low sample rates.
constexpr std::int64_t kRecordFlushNs = 200'000'000;

// errno text without the heap (glibc's table; strerror() may translate).
const char* errno_text(int e) noexcept {
#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 32))
  const char* d = strerrordesc_np(e);
  return d != nullptr ? d : "unknown error";
#else
  return std::strerror(e);
#endif
}
const char* errno_name([[maybe_unused]] int e) noexcept {
#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 32))
  const char* n = strerrorname_np(e);
  return n != nullptr ? n : "?";
#else
  return "?";
#endif
}
}  // namespace

void RunLoop::write_records(double t_s, const drivers::ImuSample& s, const core::Output& out) noexcept {
  // The recording keeps what the chip delivered (sensor frame, before calibration), so that it
  // replays like the chip.
  if (record_ && !record_->write_row(t_s, s.gyr_rads, s.acc_ms2, s.mag_uT, s.flags)) record_failed(*record_, "--record");
  if (estimates_ && !estimates_->write_row(t_s, out)) record_failed(*estimates_, "--estimates");
  if (stats_.samples == 1) records_flushed_ns_ = s.t_ns;
  if (s.t_ns - records_flushed_ns_ >= kRecordFlushNs) {
    records_flushed_ns_ = s.t_ns;
    flush_records();
  }
}

void RunLoop::flush_records() noexcept {
  if (record_ && !record_->flush()) record_failed(*record_, "--record");
  if (estimates_ && !estimates_->flush()) record_failed(*estimates_, "--estimates");
}

// A writer lost rows: counted; the first time for each writer, said at once (fixed buffer, one
// fputs); with RecordErrorPolicy::Stop the run ends.
void RunLoop::record_failed(const io::CsvOutput& w, const char* option) noexcept {
  ++stats_.record_failures;
  bool& reported = &w == static_cast<const io::CsvOutput*>(record_) ? record_reported_ : estimates_reported_;
  const bool stop = record_policy_ == RecordErrorPolicy::Stop;
  const bool say = !reported && record_report_ != nullptr;
  if (!say && (!stop || stats_.record_stopped)) return;
  char detail[sizeof stats_.failure - 16];
  const int e = w.error_number();
  std::snprintf(detail, sizeof detail, "%s %s: write failed: %s (%s) after %zu rows, %zu rows dropped%s",
                option, w.path(), e != 0 ? errno_text(e) : "row not accepted", e != 0 ? errno_name(e) : "-",
                w.rows_written(), w.rows_dropped(),
                w.torn()
                    ? (w.compressed() ? "; the .gz stream is cut at the failed write, nothing more is written"
                                      : "; the file ends in a partial line, nothing more is written")
                    : "");
  if (say) {
    reported = true;
    char msg[sizeof detail + 128];
    std::snprintf(msg, sizeof msg, "ahrs run: %s; %s\n", detail,
                  stop ? "the run stops (--on-record-error stop)"
                       : "the run goes on, rows are dropped while writes fail (--on-record-error stop ends it)");
    std::fputs(msg, record_report_);
    std::fflush(record_report_);
  }
  if (stop && !stats_.record_stopped) {
    stats_.record_stopped = true;
    fail("recording", detail);
  }
}

// The outputs after the first whose slot is due (the report made once per sample). True when a
// report of this sample is in last_report_.
bool RunLoop::emit_channels(const drivers::ImuSample& s, const core::Output& out, bool report_made) noexcept {
  for (std::size_t i = 0; i < n_channels_; ++i) {
    if (!channels_[i]->due(s.t_ns)) continue;
    if (!report_made) {
      last_report_ = core::make_attitude_report(out, cond_, s.flags, origin_ns_, opt_.report);
      report_made = true;
    }
    channels_[i]->emit(last_report_);
  }
  return report_made;
}

void RunLoop::emit(const hal::DataReadyEvent& ev, const core::AttitudeReport& r) noexcept {
  ++stats_.outputs;
  // A socket's new receiver (a TCP client, a UDP peer) has seen nothing yet: as after a reopen.
  if (const hal::FanoutCounters* f = sink_ != nullptr ? sink_->fanout() : nullptr;
      f != nullptr && f->clients_seen != sink_seen_) {
    sink_seen_ = f->clients_seen;
    sink_reopened();
  }
  for (std::size_t i = 0; i < n_encoders_; ++i) encoders_[i]->encode(r, *this);
  if (opt_.latency) {
    const std::int64_t t_ns = r.t_ns + origin_ns_;
    if (opt_.pace_clock)
      latency_.add(opt_.pace_clock->now_ns() - (pace_start_ns_ + (t_ns - stats_.first_t_ns)));
    else
      latency_.add(clock_.now_ns() - ev.timestamp_ns);
  }
}

namespace {
constexpr std::int64_t kOutputWaitNs =
    100'000'000;  // a blocking output's wait slice (signals seen in between)
constexpr std::int64_t kDropReportNs = 10'000'000'000;  // drop lines at most this often (sample time)
}  // namespace

void RunLoop::message(std::span<const std::uint8_t> bytes) noexcept {
  const std::size_t n = bytes.size();
  if (n == 0) return;
  ++stats_.messages;
  if (!sink_) return;
  if (sink_down_) {
    output_dropped(n, false);
    return;
  }
  hal::WriteResult r = sink_->write(bytes);
  std::size_t done = r.written;
  // Waited for (a virtual clock): the rest goes when the reader has taken some; a stop signal ends it.
  while (block_output_ && r.status == hal::Status::ShortWrite && done < n &&
         !(signals_ != nullptr && signals_->stop)) {
    ++stats_.output_waits;
    const hal::Status ws = sink_->wait_writable(kOutputWaitNs);
    if (ws != hal::Status::Ok && ws != hal::Status::Timeout) {
      r.status = ws;
      break;
    }
    r = sink_->write(bytes.subspan(done));
    done += r.written;
  }
  stats_.bytes_written += done;
  if (r.status == hal::Status::Ok) return;
  if (r.status == hal::Status::ShortWrite) {
    ++stats_.short_writes;
    if (done < n) output_dropped(n - done, false);
    return;
  }
  if (done < n) output_dropped(n - done, true);
  ++stats_.write_failures;
  sink_down_ = true;
  reopen_at_ns_ = clock_.now_ns() + backoff_ns_;
  output_failed();
}

void RunLoop::report_line(const char* line) noexcept {
  if (record_report_ == nullptr) return;
  std::fputs(line, record_report_);
  std::fflush(record_report_);
}

// Bytes of messages the output did not take: counted; said when it starts, then at most every
// kDropReportNs of sample time with the count since the last line (`quiet`: counted only).
void RunLoop::output_dropped(std::size_t n, bool quiet) noexcept {
  stats_.bytes_dropped += n;
  const std::int64_t t = stats_.last_t_ns;
  if (quiet || (drop_reported_ && t - drop_report_t_ns_ < kDropReportNs)) return;
  char line[320];
  if (!drop_reported_) {
    std::snprintf(
        line, sizeof line,
        "ahrs run: telemetry: the output %s: %llu bytes of messages dropped; more are dropped while it "
        "does not take them (said at most every 10 s; counted in the summary)\n",
        sink_down_      ? "failed (it is reopened with back-off)"
        : block_output_ ? "is not taking bytes"
                        : "is full (a real-time output is never waited for)",
        static_cast<unsigned long long>(stats_.bytes_dropped));
  } else {
    std::snprintf(
        line, sizeof line,
        "ahrs run: telemetry: %llu more bytes dropped in the last %.1f s of sample time (%llu in all)\n",
        static_cast<unsigned long long>(stats_.bytes_dropped - dropped_at_report_),
        static_cast<double>(t - drop_report_t_ns_) * 1e-9,
        static_cast<unsigned long long>(stats_.bytes_dropped));
  }
  drop_reported_ = true;
  drop_report_t_ns_ = t;
  dropped_at_report_ = stats_.bytes_dropped;
  report_line(line);
}

// The output failed (not a full queue): the first failure is said at once, later ones counted.
void RunLoop::output_failed() noexcept {
  if (stats_.output_error[0] != '\0') return;
  const char* m = sink_->last_error().message;
  std::snprintf(stats_.output_error, sizeof stats_.output_error, "%s", m[0] != '\0' ? m : "write failed");
  char line[sizeof stats_.output_error + 160];
  std::snprintf(line, sizeof line,
                "ahrs run: telemetry: %s; messages are dropped while the output fails (it is reopened with "
                "back-off; failures and bytes dropped are counted in the summary)\n",
                stats_.output_error);
  drop_reported_ = true;
  drop_report_t_ns_ = stats_.last_t_ns;
  dropped_at_report_ = stats_.bytes_dropped;
  report_line(line);
}

// End of the run: what the output buffers goes out (waited for when the output is); bytes it
// still holds then were never written: counted as dropped, not as written.
void RunLoop::finish_output() noexcept {
  if (!sink_) return;
  if (sink_->is_open()) {
    hal::Status s = sink_->flush();
    while (block_output_ && s == hal::Status::ShortWrite && sink_->pending_bytes() > 0 &&
           !(signals_ != nullptr && signals_->stop)) {
      const hal::Status ws = sink_->wait_writable(kOutputWaitNs);
      if (ws != hal::Status::Ok && ws != hal::Status::Timeout) break;
      s = sink_->flush();
    }
  }
  const std::uint64_t left = sink_->pending_bytes();
  if (left == 0) return;
  const std::uint64_t moved = left < stats_.bytes_written ? left : stats_.bytes_written;
  stats_.bytes_written -= moved;
  stats_.bytes_dropped += moved;
}

// A reader on the reopened device has seen nothing yet: the encoders may send their start-up
// messages again (the text protocol's metadata line).
void RunLoop::sink_reopened() noexcept {
  for (std::size_t i = 0; i < n_encoders_; ++i) encoders_[i]->output_reopened();
}

void RunLoop::service_sink(bool hup) noexcept {
  bool any_down = false;
  for (std::size_t i = 0; i < n_channels_; ++i) any_down = any_down || channels_[i]->down();
  if (any_down) {
    const std::int64_t now = clock_.now_ns();
    for (std::size_t i = 0; i < n_channels_; ++i) channels_[i]->service(now);
  }
  if (!sink_) return;
  if (hup) {
    ++stats_.hup_reopens;
    if (sink_->reopen() == hal::Status::Ok) {
      sink_down_ = false;
      backoff_ns_ = opt_.reopen_backoff_min_ns;
      sink_reopened();
    } else {
      sink_down_ = true;
      reopen_at_ns_ = clock_.now_ns() + backoff_ns_;
    }
    flush_records();
    return;
  }
  if (!sink_down_) return;
  const std::int64_t now = clock_.now_ns();
  if (now < reopen_at_ns_) return;
  ++stats_.reopen_attempts;
  if (sink_->reopen() == hal::Status::Ok) {
    ++stats_.reopens;
    sink_down_ = false;
    backoff_ns_ = opt_.reopen_backoff_min_ns;
    sink_reopened();
  } else {
    backoff_ns_ = backoff_ns_ * 2 > opt_.reopen_backoff_max_ns ? opt_.reopen_backoff_max_ns : backoff_ns_ * 2;
    reopen_at_ns_ = now + backoff_ns_;
  }
}

}  // namespace ahrs::firmware::run
