// The timed loop of `ahrs run`. No heap, no exceptions, every anomaly counted.
#include "ahrs/firmware/run/loop.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>

#include "ahrs/firmware/tools/replay_csv.hpp"

namespace ahrs::firmware::run {

namespace {
constexpr float kPiF = 3.14159265358979f;
constexpr float kRadToDegF = 180.0f / kPiF;
constexpr std::int64_t kNsPerS = 1'000'000'000;
}  // namespace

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
                 core::AttitudeEstimator& estimator) noexcept
    : opt_(opt), clock_(clock), drdy_(drdy), imu_(imu), est_(estimator), mavlink_(opt.sysid, opt.compid) {
  backoff_ns_ = opt_.reopen_backoff_min_ns;
}

void RunLoop::fail(const char* what, const char* detail) noexcept {
  stats_.failed = true;
  std::snprintf(stats_.failure, sizeof stats_.failure, "%s: %s", what, detail);
}

void RunLoop::run(LoopSignals& signals) noexcept {
  stats_.wall_start_ns = clock_.now_ns();
  if (opt_.pace_clock) pace_start_ns_ = opt_.pace_clock->now_ns();
  std::uint32_t consecutive_timeouts = 0;
  std::uint32_t consecutive_failures = 0;
  hal::DataReadyEvent ev{};
  drivers::ImuSample sample{};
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
    const hal::Status ws = drdy_.wait(opt_.wait_timeout_ns, ev);
    if (ws == hal::Status::Timeout || ws == hal::Status::NoData) {
      // NoData: a signal interrupted the wait; Timeout: nothing in this slice.
      if (ws == hal::Status::Timeout) {
        ++stats_.timeouts;
        if (++consecutive_timeouts >= opt_.max_consecutive_timeouts) {
          if (imu_.finished()) {
            stats_.source_finished = true;
          } else {
            char msg[120];
            std::snprintf(msg, sizeof msg, "no data-ready event for %u waits of %lld ms", consecutive_timeouts,
                          static_cast<long long>(opt_.wait_timeout_ns / 1'000'000));
            fail("data-ready", msg);
          }
          break;
        }
      }
      continue;
    }
    consecutive_timeouts = 0;
    if (ws != hal::Status::Ok) {
      if (imu_.finished()) {  // a simulated chip's data-ready ends with its source
        stats_.source_finished = true;
        break;
      }
      ++stats_.drdy_failures;
      if (++consecutive_failures >= opt_.max_consecutive_failures) {
        fail("data-ready", drdy_.last_error().message);
        break;
      }
      continue;
    }
    ++stats_.events;
    stats_.missed_events += ev.missed;
    if (ev.late) ++stats_.late_events;
    const hal::Status rs = imu_.read(ev, sample);
    if (rs == hal::Status::NoData) {
      ++stats_.no_data;
      if (imu_.finished()) {
        stats_.source_finished = true;
        break;
      }
      continue;
    }
    if (rs != hal::Status::Ok) {
      ++stats_.read_failures;
      if (++consecutive_failures >= opt_.max_consecutive_failures) {
        fail("device", imu_.last_error());
        break;
      }
      continue;
    }
    consecutive_failures = 0;
    process(ev, sample);
    if (opt_.duration_ns > 0 && stats_.samples > 0 && stats_.last_t_ns - stats_.first_t_ns >= opt_.duration_ns) {
      stats_.duration_reached = true;
      break;
    }
  }
  if (record_ && !record_->flush()) ++stats_.record_failures;
  if (estimates_ && !estimates_->flush()) ++stats_.record_failures;
  if (sink_ && sink_->is_open()) (void)sink_->flush();
  stats_.wall_end_ns = clock_.now_ns();
}

void RunLoop::process(const hal::DataReadyEvent& ev, const drivers::ImuSample& s) noexcept {
  // Duplicates and time going backwards are counted and not stepped: a repeated sample carries no
  // new information and a non-positive dt has no meaning.
  if (have_prev_ && s.t_ns == prev_t_ns_) {
    ++stats_.duplicates;
    return;
  }
  // Registers identical to the previous read at a new data-ready time: counted (and flagged in the
  // recording), but stepped: it is the chip's value for this instant (identical counts happen at
  // rest), and skipping it would stretch dt over two periods. A stuck chip shows as a run of these.
  if (have_prev_ && (s.flags & drivers::kSampleDuplicate) != 0) ++stats_.register_duplicates;
  if (have_prev_ && s.t_ns < prev_t_ns_) {
    ++stats_.non_monotonic;
    return;
  }
  if (opt_.pace_clock && have_prev_) {
    (void)opt_.pace_clock->sleep_until(pace_start_ns_ + (s.t_ns - stats_.first_t_ns));
  }
  core::Sample in{};
  if (have_prev_) {
    const std::int64_t dt_ns = s.t_ns - prev_t_ns_;
    in.dt_s = static_cast<float>(static_cast<double>(dt_ns) * 1e-9);
    if (opt_.nominal_period_ns > 0 && dt_ns * 2 > opt_.nominal_period_ns * 3) {
      ++stats_.gaps;
      stats_.gap_samples += static_cast<std::uint64_t>((dt_ns + opt_.nominal_period_ns / 2) / opt_.nominal_period_ns - 1);
    }
  } else {
    stats_.first_t_ns = s.t_ns;
    // t_s = 0 at the first sample, or the source's own time base when the source has one (a
    // recording replayed through the simulated chip keeps the recording's t_s).
    std::int64_t src_ns = 0;
    origin_ns_ = imu_.source_time_ns(src_ns) ? s.t_ns - src_ns : s.t_ns;
    next_output_ns_ = s.t_ns;
    next_heartbeat_ns_ = s.t_ns;
  }
  in.gyr_rads = s.gyr_rads;
  in.acc_ms2 = s.acc_ms2;
  in.mag_uT = s.mag_uT;
  // The AK8963 measures at 100 Hz: between measurements the driver repeats the last value and
  // flags it stale. mag_hold feeds that held value to the estimator on every sample (zero-order
  // hold, as a recording at the full rate does); otherwise only fresh samples update.
  const bool mag_valid = (s.flags & (drivers::kSampleMagOverflow | drivers::kSampleMagInvalid)) == 0;
  in.mag_fresh = mag_valid && (opt_.mag_hold ? ((s.flags & (drivers::kSampleMagFresh | drivers::kSampleMagStale)) != 0)
                                             : ((s.flags & drivers::kSampleMagFresh) != 0 &&
                                                (s.flags & drivers::kSampleMagStale) == 0));
  const core::Output out = est_.step(in);
  last_out_ = out;
  prev_t_ns_ = s.t_ns;
  have_prev_ = true;
  ++stats_.samples;
  stats_.last_t_ns = s.t_ns;
  for (std::size_t b = 0; b < 6; ++b)
    if (out.flags & (1u << b)) ++stats_.est_flag_counts[b];

  const double t_s = static_cast<double>(s.t_ns - origin_ns_) * 1e-9;
  if (record_ && !record_->write_row(t_s, s.gyr_rads, s.acc_ms2, s.mag_uT, s.flags)) ++stats_.record_failures;
  if (estimates_ && !estimates_->write_row(t_s, out)) ++stats_.record_failures;
  if (observer_) observer_->on_sample(s, out);

  if (s.t_ns >= next_output_ns_) {
    // Absolute schedule on sample time: next slot = first slot after this sample (no drift,
    // no burst after a gap).
    const std::int64_t behind = s.t_ns - next_output_ns_;
    next_output_ns_ += (behind / opt_.output_period_ns + 1) * opt_.output_period_ns;
    emit(ev, s, out);
  }
}

void RunLoop::emit(const hal::DataReadyEvent& ev, const drivers::ImuSample& s, const core::Output& out) noexcept {
  ++stats_.outputs;
  const bool initialising = (out.flags & core::kFlagInitialising) != 0;
  const std::int64_t rel_ns = s.t_ns - origin_ns_;
  if (opt_.protocols.mavlink && s.t_ns >= next_heartbeat_ns_) {
    const std::int64_t behind = s.t_ns - next_heartbeat_ns_;
    next_heartbeat_ns_ += (behind / opt_.heartbeat_period_ns + 1) * opt_.heartbeat_period_ns;
    const bool healthy = (out.flags & (core::kFlagGyroInvalid | core::kFlagAccRejected)) == 0;
    write_bytes(mav_buf_.data(), mavlink_.heartbeat(mav_buf_, healthy));
  }
  if (!initialising && (opt_.protocols.mavlink || opt_.protocols.nmea)) {
    Quatf q = out.q;
    if (opt_.attitude == AttitudeSource::Compensated && est_.params().kind == core::EstimatorKind::EkfComp) {
      // The compensator corrects Euler angles in the estimator's nav frame: rebuild the
      // quaternion from them (sensor -> nav), then express it in ENU.
      const Quatf qn = quat_from_euler_deg(out.euler_comp_deg);
      if (est_.params().ekf.frame == core::NavFrame::Ned) {
        // ENU <- NED is the rotation (x,y,z) -> (y,x,-z): quaternion (0, s, s, 0) with s = 1/sqrt2.
        constexpr float h = 0.70710678f;
        const Quatf e{0.0f, h, h, 0.0f};
        q = {e[0] * qn[0] - e[1] * qn[1] - e[2] * qn[2] - e[3] * qn[3],
             e[0] * qn[1] + e[1] * qn[0] + e[2] * qn[3] - e[3] * qn[2],
             e[0] * qn[2] - e[1] * qn[3] + e[2] * qn[0] + e[3] * qn[1],
             e[0] * qn[3] + e[1] * qn[2] - e[2] * qn[1] + e[3] * qn[0]};
      } else {
        q = qn;
      }
    }
    const BodyAttitude a = body_attitude(q, opt_.mount, s.gyr_rads);
    if (opt_.protocols.mavlink) {
      const auto ms = static_cast<std::uint32_t>(rel_ns / 1'000'000);
      write_bytes(mav_buf_.data(), mavlink_.attitude(mav_buf_, ms, a));
      write_bytes(mav_buf_.data(), mavlink_.attitude_quaternion(mav_buf_, ms, a));
      if (opt_.highres_imu) {
        ImuReport r;
        r.time_us = static_cast<std::uint64_t>(rel_ns / 1000);
        const Mat3f& m = opt_.mount;
        for (std::size_t i = 0; i < 3; ++i) {
          r.acc_ms2[i] = m[i][0] * s.acc_ms2[0] + m[i][1] * s.acc_ms2[1] + m[i][2] * s.acc_ms2[2];
          r.gyr_rads[i] = a.rate_rads[i];
          r.mag_uT[i] = m[i][0] * s.mag_uT[0] + m[i][1] * s.mag_uT[1] + m[i][2] * s.mag_uT[2];
        }
        // specific force in FRD: level reads (0, 0, -9.81), as flight controllers report it.
        r.temp_degC = s.temp_degC;
        write_bytes(mav_buf_.data(), mavlink_.highres_imu(mav_buf_, r));
      }
    }
    if (opt_.protocols.nmea) {
      const float hdg = heading_deg(a.yaw_rad);
      write_bytes(reinterpret_cast<const std::uint8_t*>(text_buf_.data()), nmea_hchdt(text_buf_, hdg));
      // dip: inclination of the field below the horizontal, mag_len: |B| (body frame, uT).
      const float mx = s.mag_uT[0], my = s.mag_uT[1], mz = s.mag_uT[2];
      const float mlen = std::sqrt(mx * mx + my * my + mz * mz);
      float dip = 0.0f;
      if (mlen > 0.0f) {
        // the field in ENU: R(q) * m; dip = asin(-m_up / |m|)
        const Mat3f r = matrix_from_quat(q);
        const float up = r[2][0] * mx + r[2][1] * my + r[2][2] * mz;
        dip = std::asin(-up / mlen) * kRadToDegF;
      }
      write_bytes(reinterpret_cast<const std::uint8_t*>(text_buf_.data()),
                  nmea_ptnthtm(text_buf_, hdg, a.pitch_rad * kRadToDegF, a.roll_rad * kRadToDegF, dip, mlen));
    }
  }
  if (opt_.protocols.text) {
    TextRecord r;
    r.t_s = static_cast<double>(rel_ns) * 1e-9;
    r.q_enu = out.q;
    r.euler_deg = out.euler_deg;
    r.euler_comp_deg = out.euler_comp_deg;
    r.est_flags = out.flags;
    r.sample_flags = s.flags;
    write_bytes(reinterpret_cast<const std::uint8_t*>(text_buf_.data()), text_line(text_buf_, r));
  }
  if (opt_.latency) {
    if (opt_.pace_clock)
      latency_.add(opt_.pace_clock->now_ns() - (pace_start_ns_ + (s.t_ns - stats_.first_t_ns)));
    else
      latency_.add(clock_.now_ns() - ev.timestamp_ns);
  }
}

void RunLoop::write_bytes(const std::uint8_t* data, std::size_t n) noexcept {
  if (n == 0) return;
  ++stats_.messages;
  if (!sink_) return;
  if (sink_down_) {
    stats_.bytes_dropped += n;
    return;
  }
  const hal::WriteResult r = sink_->write(std::span<const std::uint8_t>(data, n));
  stats_.bytes_written += r.written;
  if (r.status == hal::Status::Ok) return;
  stats_.bytes_dropped += n - r.written;
  if (r.status == hal::Status::ShortWrite) {
    ++stats_.short_writes;
    return;
  }
  ++stats_.write_failures;
  sink_down_ = true;
  reopen_at_ns_ = clock_.now_ns() + backoff_ns_;
}

void RunLoop::service_sink(bool hup) noexcept {
  if (!sink_) return;
  if (hup) {
    ++stats_.hup_reopens;
    if (sink_->reopen() == hal::Status::Ok) {
      sink_down_ = false;
      backoff_ns_ = opt_.reopen_backoff_min_ns;
    } else {
      sink_down_ = true;
      reopen_at_ns_ = clock_.now_ns() + backoff_ns_;
    }
    if (record_ && !record_->flush()) ++stats_.record_failures;
    if (estimates_ && !estimates_->flush()) ++stats_.record_failures;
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
  } else {
    backoff_ns_ = backoff_ns_ * 2 > opt_.reopen_backoff_max_ns ? opt_.reopen_backoff_max_ns : backoff_ns_ * 2;
    reopen_at_ns_ = now + backoff_ns_;
  }
}

}  // namespace ahrs::firmware::run
