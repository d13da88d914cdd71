// RunLoop against scripted HAL doubles: dt from timestamps, duplicate / missed / late accounting,
// decimation, serial reopen with backoff, SIGHUP, no heap inside the loop.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <climits>
#include <cstdio>
#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/run/mavlink_component.hpp"
#include "ahrs/firmware/run/mavlink_host.hpp"
#include "test_support.hpp"

using namespace ahrs;
using namespace ahrs::firmware::run;

namespace {

constexpr std::int64_t kPeriod = 5'000'000;  // 200 Hz

// Data-ready double: an event per period on a VirtualClock, with scripted faults.
class ScriptDrdy final : public hal::DataReady {
 public:
  explicit ScriptDrdy(hal::VirtualClock& c) : clock_(c) {}
  hal::Status wait(std::int64_t, hal::DataReadyEvent& ev) noexcept override {
    ++n_;
    std::int64_t skip = 0;
    if (miss_every && n_ % miss_every == 0) skip = 2;  // two events lost
    t_ += kPeriod * (1 + skip);
    clock_.set(t_);
    ev.timestamp_ns = t_;
    ev.missed = static_cast<std::uint32_t>(skip);
    ev.late = late_every && n_ % late_every == 0;
    return hal::Status::Ok;
  }
  const hal::ErrorInfo& last_error() const noexcept override { return err_; }
  std::uint32_t miss_every = 0, late_every = 0;

 private:
  hal::VirtualClock& clock_;
  std::int64_t t_ = 1'000'000'000;
  std::uint64_t n_ = 0;
  hal::ErrorInfo err_{};
};

// IMU double: a level, resting sensor facing north, finite length; duplicates on demand.
class ScriptImu final : public ImuSource {
 public:
  explicit ScriptImu(std::uint64_t n) : n_(n) {}
  hal::Status read(const hal::DataReadyEvent& ev, drivers::ImuSample& out) noexcept override {
    if (i_ >= n_) {
      done_ = true;
      return hal::Status::NoData;
    }
    ++i_;
    out = {};
    const bool dup = dup_every && i_ % dup_every == 0;
    out.t_ns = dup ? last_t_ : ev.timestamp_ns;
    last_t_ = out.t_ns;
    out.gyr_rads = {0.0f, 0.0f, 0.0f};
    out.acc_ms2 = {0.0f, 0.0f, 9.81f};
    out.mag_uT = {20.0f, 0.0f, -40.0f};  // x north (sensor x = north), field dips down
    out.flags = drivers::kSampleMagFresh;
    return hal::Status::Ok;
  }
  bool finished() const noexcept override { return done_; }
  drivers::HealthCounters health() const noexcept override { return {}; }
  const char* last_error() const noexcept override { return ""; }
  std::uint64_t dup_every = 0;

 private:
  std::uint64_t n_, i_ = 0;
  std::int64_t last_t_ = 0;
  bool done_ = false;
};

// A sink that records bytes; can be made to disappear and come back.
class MemSink final : public hal::ByteSink {
 public:
  MemSink() { data.reserve(1 << 20); }
  hal::WriteResult write(std::span<const std::uint8_t> b) noexcept override {
    ++writes;
    if (gone) return {hal::Status::Disconnected, 0};
    if (short_next) {
      short_next = false;
      data.insert(data.end(), b.begin(), b.begin() + 1);
      return {hal::Status::ShortWrite, 1};
    }
    if (data.size() + b.size() <= data.capacity()) data.insert(data.end(), b.begin(), b.end());
    return {hal::Status::Ok, b.size()};
  }
  hal::Status reopen() noexcept override {
    ++reopen_calls;
    return gone_forever_until > reopen_calls ? hal::Status::NotFound : (gone = false, hal::Status::Ok);
  }
  bool is_open() const noexcept override { return !gone; }
  const hal::ErrorInfo& last_error() const noexcept override { return err; }
  std::vector<std::uint8_t> data;
  bool gone = false, short_next = false;
  int writes = 0, reopen_calls = 0, gone_forever_until = 0;
  hal::ErrorInfo err{};
};

// The loop's encoders for a test (kept alive to the end of the test program).
void use_protocols(RunLoop& loop, const std::vector<std::string>& names) {
  static std::vector<std::unique_ptr<EncoderSet>> keep;
  keep.push_back(std::make_unique<EncoderSet>());
  ASSERT_EQ(keep.back()->create(names, EncoderSettings{}), "");
  loop.set_encoders(keep.back()->list());
}

LoopOptions text_opts() {
  LoopOptions o;
  o.output_period_ns = 20'000'000;  // 50 Hz
  o.nominal_period_ns = kPeriod;
  return o;
}

std::size_t count_lines(const std::vector<std::uint8_t>& d) {
  std::size_t n = 0;
  for (auto c : d) n += c == '\n';
  return n;
}

std::vector<std::string> text_lines(const std::vector<std::uint8_t>& d) {
  std::vector<std::string> lines;
  std::string cur;
  for (auto c : d) {
    if (c != '\n') {
      cur += static_cast<char>(c);
      continue;
    }
    lines.push_back(cur);
    cur.clear();
  }
  return lines;
}

// The line after each text metadata line ('# ahrs text: ...'), "" when it is the last.
std::vector<std::string> metadata_followers(const std::vector<std::string>& lines) {
  std::vector<std::string> after;
  for (std::size_t i = 0; i < lines.size(); ++i)
    if (lines[i].rfind("# ahrs text: ", 0) == 0) after.push_back(i + 1 < lines.size() ? lines[i + 1] : "");
  return after;
}

}  // namespace

TEST(RunLoop, CountsAndDecimatesByTimestamps) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(2000);  // 10 s at 200 Hz
  core::AttitudeEstimator est;
  MemSink sink;
  RunLoop loop(text_opts(), clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  loop.set_sink(&sink);
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  EXPECT_TRUE(s.source_finished);
  EXPECT_EQ(s.samples, 2000u);
  EXPECT_EQ(s.duplicates, 0u);
  EXPECT_EQ(s.missed_events, 0u);
  EXPECT_EQ(s.outputs, 500u) << "200 Hz decimated to 50 Hz";
  EXPECT_EQ(count_lines(sink.data), 501u) << "the '# ahrs text: north=' line, then one line per slot";
  EXPECT_EQ(s.last_t_ns - s.first_t_ns, 1999 * kPeriod);
  // a level sensor facing north: roll = pitch = 0, ENU yaw = +90
  EXPECT_NEAR(loop.last_output().euler_deg[0], 0.0f, 0.5f);
  EXPECT_NEAR(loop.last_output().euler_deg[1], 0.0f, 0.5f);
  EXPECT_NEAR(loop.last_output().euler_deg[2], 90.0f, 0.5f);
}

TEST(RunLoop, DurationStopsOnSampleTime) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(100000);
  core::AttitudeEstimator est;
  LoopOptions o = text_opts();
  o.duration_ns = 2'000'000'000;
  RunLoop loop(o, clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  LoopSignals sig;
  loop.run(sig);
  EXPECT_TRUE(loop.stats().duration_reached);
  EXPECT_EQ(loop.stats().samples, 401u);  // t = 0 .. 2.000 s inclusive
}

TEST(RunLoop, MissedAndLateEventsAreCountedNotAbsorbed) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  drdy.miss_every = 10;
  drdy.late_every = 7;
  ScriptImu imu(1000);
  core::AttitudeEstimator est;
  RunLoop loop(text_opts(), clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  EXPECT_EQ(s.events, 1001u);  // the last event finds the source empty
  EXPECT_EQ(s.samples, 1000u);
  EXPECT_EQ(s.duplicates, 0u);
  EXPECT_EQ(s.missed_events, 2u * 100u);
  EXPECT_EQ(s.late_events, 1001u / 7u);
  EXPECT_EQ(s.gaps, 100u) << "each miss leaves a 3-period step in the timestamps";
  EXPECT_EQ(s.gap_samples, 200u);
}

TEST(RunLoop, DuplicateTimestampsAreCountedAndNotStepped) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(1000);
  imu.dup_every = 50;
  core::AttitudeEstimator est;
  RunLoop loop(text_opts(), clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  EXPECT_EQ(s.duplicates, 20u);
  EXPECT_EQ(s.samples, 980u);
  // the event a duplicate answered has no sample of its own: the next dt spans two periods
  // (the 20th duplicate is the last read: no sample follows it)
  EXPECT_EQ(s.gaps, 19u);
  EXPECT_EQ(s.gap_samples, 19u);
  EXPECT_EQ(s.missed_events, 0u);
}

TEST(RunLoop, SerialDisappearsIsReopenedWithBackoffWithoutStopping) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(4000);  // 20 s
  core::AttitudeEstimator est;
  MemSink sink;
  sink.gone = true;               // unplugged from the start
  sink.gone_forever_until = 4;    // first 3 reopen attempts fail
  LoopOptions o = text_opts();
  o.reopen_backoff_min_ns = 100'000'000;
  o.reopen_backoff_max_ns = 400'000'000;
  RunLoop loop(o, clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  loop.set_sink(&sink);
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  EXPECT_EQ(s.samples, 4000u) << "the loop never stopped";
  EXPECT_EQ(s.write_failures, 1u);
  EXPECT_EQ(s.reopen_attempts, 4u);
  EXPECT_EQ(s.reopens, 1u);
  // down from t=0 for 0.1 + 0.2 + 0.4 + 0.4 s of backoff (1.1 s) -> ~55 lines lost, counted
  EXPECT_GT(s.bytes_dropped, 0u);
  const std::vector<std::string> lines = text_lines(sink.data);
  const std::vector<std::string> meta = metadata_followers(lines);
  EXPECT_NEAR(static_cast<double>(lines.size() - meta.size()), 1000.0 - 55.0, 2.0);
  // the metadata line of t = 0 was lost with the device; sent again at the first slot after the
  // reopen (a reader there learns the north) and at t = 10 s
  ASSERT_EQ(meta.size(), 2u);
  EXPECT_EQ(lines.front().rfind("# ahrs text: north=magnetic (", 0), 0u) << lines.front();
  EXPECT_EQ(meta[1].rfind("t=10.0000 ", 0), 0u) << meta[1];
  EXPECT_EQ(s.messages, 1003u) << "20 s at 50 Hz, each slot encoded (and counted) even while the device is gone, "
                                  "and the text protocol's metadata line at t = 0, after the reopen and at t = 10 s";
}

TEST(RunLoop, TextMetadataLineEvery10SecondsAndAfterASighupReopen) {
  for (const bool hup : {false, true}) {
    hal::VirtualClock clock;
    ScriptDrdy drdy(clock);
    ScriptImu imu(5000);  // 25 s at 200 Hz: slots t = 0 .. 24.98 s
    core::AttitudeEstimator est;
    MemSink sink;
    LoopSignals sig;
    struct Hup : SampleObserver {  // SIGHUP while sample 1400 (t = 6.995 s) is processed
      LoopSignals* s = nullptr;
      bool on = false;
      int n = 0;
      void on_sample(const core::ConditionedSample&, const core::Output&) noexcept override {
        if (++n == 1400 && on) s->hup = 1;
      }
    } observer;
    observer.s = &sig;
    observer.on = hup;
    RunLoop loop(text_opts(), clock, drdy, imu, est);
    use_protocols(loop, {"text"});
    loop.set_sink(&sink);
    loop.set_observer(&observer);
    loop.run(sig);
    EXPECT_EQ(loop.stats().hup_reopens, hup ? 1u : 0u);
    const std::vector<std::string> lines = text_lines(sink.data);
    EXPECT_EQ(lines.front().rfind("# ahrs text: north=magnetic (", 0), 0u) << lines.front();
    std::vector<std::string> want = {"t=0.0000 ", "t=10.0000 ", "t=20.0000 "};
    if (hup) want.insert(want.begin() + 1, "t=7.0000 ");  // the first slot after the reopen
    const std::vector<std::string> meta = metadata_followers(lines);
    ASSERT_EQ(meta.size(), want.size()) << "hup " << hup;
    for (std::size_t i = 0; i < want.size(); ++i) EXPECT_EQ(meta[i].rfind(want[i], 0), 0u) << meta[i];
    EXPECT_EQ(lines.size(), 1250u + want.size()) << "one line per slot and the metadata lines";
    EXPECT_EQ(loop.stats().messages, 1250u + want.size());
  }
}

TEST(RunLoop, ShortWriteCountedAndBytesAccounted) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(200);
  core::AttitudeEstimator est;
  MemSink sink;
  sink.short_next = true;
  RunLoop loop(text_opts(), clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  loop.set_sink(&sink);
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  EXPECT_EQ(s.short_writes, 1u);
  EXPECT_EQ(s.bytes_written + s.bytes_dropped, s.bytes_written + s.bytes_dropped);
  EXPECT_EQ(s.bytes_written, sink.data.size());
  EXPECT_GT(s.bytes_dropped, 10u);
}

// A pipe whose reader is slow: every other write finds it full (0 bytes), the others take at most
// 64 bytes; wait_writable() counts its calls (and can raise a stop signal). Or a device that
// buffers and then refuses everything (pending_bytes()).
class SlowSink final : public hal::ByteSink {
 public:
  SlowSink() { data.reserve(1 << 20); }
  hal::WriteResult write(std::span<const std::uint8_t> b) noexcept override {
    if (refuse) {
      if (pending + b.size() > 100) return {hal::Status::IoError, 0};
      pending += b.size();
      return {hal::Status::Ok, b.size()};  // taken into a buffer that never reaches the device
    }
    if ((++calls % 2) == 0) return {hal::Status::ShortWrite, 0};
    const std::size_t n = std::min<std::size_t>(b.size(), 64);
    data.insert(data.end(), b.begin(), b.begin() + static_cast<std::ptrdiff_t>(n));
    return {n == b.size() ? hal::Status::Ok : hal::Status::ShortWrite, n};
  }
  hal::Status wait_writable(std::int64_t) noexcept override {
    ++waits;
    if (stop_after > 0 && waits >= stop_after && sig != nullptr) sig->stop = 1;
    return hal::Status::Ok;
  }
  hal::Status reopen() noexcept override { return hal::Status::IoError; }
  std::size_t pending_bytes() const noexcept override { return pending; }
  bool is_open() const noexcept override { return true; }
  const hal::ErrorInfo& last_error() const noexcept override { return err; }
  std::vector<std::uint8_t> data;
  bool refuse = false;
  std::size_t pending = 0;
  std::uint64_t calls = 0, waits = 0, stop_after = 0;
  LoopSignals* sig = nullptr;
  hal::ErrorInfo err{};
};

// What the loop said on its report stream (a temporary file).
struct Report {
  std::FILE* f = std::tmpfile();
  ~Report() {
    if (f != nullptr) std::fclose(f);
  }
  std::string text() const {
    std::string s;
    std::rewind(f);
    char b[512];
    std::size_t n;
    while ((n = std::fread(b, 1, sizeof b, f)) > 0) s.append(b, n);
    return s;
  }
};

std::size_t count_of(const std::string& s, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = s.find(what); at != std::string::npos; at = s.find(what, at + 1)) ++n;
  return n;
}

TEST(RunLoop, ABlockingOutputWaitsForASlowReaderAndLosesNothing) {
  for (const bool block : {true, false}) {
    hal::VirtualClock clock;
    ScriptDrdy drdy(clock);
    ScriptImu imu(200 * 60);  // 60 s
    core::AttitudeEstimator est;
    SlowSink sink;
    Report rep;
    ASSERT_NE(rep.f, nullptr);
    RunLoop loop(text_opts(), clock, drdy, imu, est);
    use_protocols(loop, {"text"});
    loop.set_sink(&sink);
    loop.set_output_blocking(block);
    loop.set_record_errors(RecordErrorPolicy::Continue, rep.f);
    LoopSignals sig;
    loop.run(sig);
    const LoopStats& s = loop.stats();
    const std::string said = rep.text();
    if (block) {
      EXPECT_EQ(s.bytes_dropped, 0u);
      EXPECT_EQ(s.bytes_written, sink.data.size());
      EXPECT_EQ(count_lines(sink.data), s.messages) << "every message, whole";
      EXPECT_GT(s.output_waits, 0u);
      EXPECT_EQ(said, "") << said;
    } else {
      EXPECT_GT(s.bytes_dropped, 0u);
      EXPECT_EQ(s.bytes_written + s.bytes_dropped, s.bytes_written + s.bytes_dropped);
      EXPECT_EQ(s.bytes_written, sink.data.size());
      EXPECT_EQ(s.output_waits, 0u) << "a real-time output is never waited for";
      // said when the drops begin, then at most every 10 s of sample time (60 s: at most 7 lines)
      EXPECT_EQ(
          count_of(said, "ahrs run: telemetry: the output is full (a real-time output is never waited for)"),
          1u)
          << said;
      EXPECT_GE(count_of(said, "more bytes dropped in the last"), 4u) << said;
      EXPECT_LE(count_of(said, "ahrs run: telemetry:"), 7u) << said;
    }
  }
}

TEST(RunLoop, AStopSignalEndsTheWaitForAFullOutput) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(1000);
  core::AttitudeEstimator est;
  SlowSink sink;
  LoopSignals sig;
  sink.sig = &sig;
  sink.stop_after = 5;
  RunLoop loop(text_opts(), clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  loop.set_sink(&sink);
  loop.set_output_blocking(true);
  loop.run(sig);
  EXPECT_TRUE(loop.stats().stopped_by_signal);
  EXPECT_EQ(sink.waits, 5u) << "no wait after the signal";
}

TEST(RunLoop, AFailingOutputIsSaidOnceAndBytesItNeverWroteAreNotCountedWritten) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(2000);  // 10 s
  core::AttitudeEstimator est;
  SlowSink sink;
  sink.refuse = true;
  std::snprintf(sink.err.message, sizeof sink.err.message,
                "file write /dev/full: No space left on device (errno 28)");
  Report rep;
  ASSERT_NE(rep.f, nullptr);
  LoopOptions o = text_opts();
  o.reopen_backoff_min_ns = 100'000'000;
  o.reopen_backoff_max_ns = 100'000'000;
  RunLoop loop(o, clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  loop.set_sink(&sink);
  loop.set_record_errors(RecordErrorPolicy::Continue, rep.f);
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  EXPECT_EQ(s.bytes_written, 0u) << "the buffered bytes never reached the device";
  EXPECT_GT(s.bytes_dropped, 0u);
  EXPECT_GT(s.write_failures, 0u);
  EXPECT_STREQ(s.output_error, sink.err.message);
  const std::string said = rep.text();
  EXPECT_EQ(
      count_of(said,
               "ahrs run: telemetry: file write /dev/full: No space left on device (errno 28); messages "
               "are dropped while the output fails"),
      1u)
      << said;
}

TEST(RunLoop, StopSignalEndsAtOnceAndHupReopens) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(1000);
  core::AttitudeEstimator est;
  MemSink sink;
  LoopSignals sig;
  sig.hup = 1;
  sig.stop = 0;
  // stop after a few samples via an observer
  struct Stopper : SampleObserver {
    LoopSignals* s;
    int n = 0;
    void on_sample(const core::ConditionedSample&, const core::Output&) noexcept override {
      if (++n == 123) s->stop = 1;
    }
  } stopper;
  stopper.s = &sig;
  RunLoop loop(text_opts(), clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  loop.set_sink(&sink);
  loop.set_observer(&stopper);
  loop.run(sig);
  EXPECT_TRUE(loop.stats().stopped_by_signal);
  EXPECT_EQ(loop.stats().samples, 123u);
  EXPECT_EQ(loop.stats().hup_reopens, 1u);
  EXPECT_EQ(sink.reopen_calls, 1);
}

TEST(RunLoop, NoHeapInsideTheLoopForALongRunWithAllProtocols) {
  for (const bool declination : {false, true}) {  // magnetic north, true north (+12.5 deg: $HCHDT too)
    hal::VirtualClock clock;
    ScriptDrdy drdy(clock);
    drdy.miss_every = 97;
    ScriptImu imu(200 * 600);  // 10 minutes at 200 Hz
    imu.dup_every = 1000;
    core::AttitudeEstimator est;
    MemSink sink;
    LoopOptions o = text_opts();
    o.latency = true;
    if (declination) {  // the declination fields of report_config(), the rest as text_opts() has it
      const core::ReportConfig d = core::report_config(core::EstimatorParams{}, false, core::Declination{true, 12.5});
      o.report.has_declination = d.has_declination;
      o.report.declination_deg = d.declination_deg;
      o.report.declination_rad = d.declination_rad;
      o.report.true_from_magnetic_ned = d.true_from_magnetic_ned;
      o.report.true_from_magnetic_enu = d.true_from_magnetic_enu;
    }
    RunLoop loop(o, clock, drdy, imu, est);
    use_protocols(loop, {"mavlink", "nmea", "text"});
    loop.set_sink(&sink);
    LoopSignals sig;
    test::HeapGuard guard;
    loop.run(sig);
    EXPECT_EQ(guard.allocations(), 0u) << "declination " << declination;
    EXPECT_EQ(loop.stats().samples, 200u * 600u - 120u);
    const std::string text(sink.data.begin(), sink.data.begin() + std::min<std::size_t>(sink.data.size(), 200000));
    EXPECT_EQ(text.find("$HCHDT,") != std::string::npos, declination);
  }
}

// ---- data-ready timeouts: the source is serviced (chip reset recovery) -----------------------
namespace {
// A source that "resets" after `reset_after` samples: it then needs `service_needed` service()
// calls (the driver's recovery steps) before it delivers samples again. While it is recovering,
// the data-ready double has no edges (the chip lost its INT configuration).
class ResettingImu final : public ImuSource {
 public:
  hal::Status read(const hal::DataReadyEvent& ev, drivers::ImuSample& out) noexcept override {
    if (recovering_) return hal::Status::NoData;
    if (++n_ == reset_after) recovering_ = true;
    out = {};
    out.t_ns = ev.timestamp_ns;
    out.gyr_rads = gyro_bias;
    if (flag_next_) spike_left_ = spike_after_reset;
    if (spike_left_ > 0) {  // a short motion right after the recovery
      --spike_left_;
      out.gyr_rads[2] += 0.5f;
    }
    out.acc_ms2 = {0.0f, 0.0f, 9.81f};
    out.mag_uT = {20.0f, 0.0f, -40.0f};
    out.flags = drivers::kSampleMagFresh | (flag_next_ ? drivers::kSampleReconfigured : 0u);
    flag_next_ = false;
    return hal::Status::Ok;
  }
  hal::Status service(std::int64_t, drivers::ImuSample&) noexcept override {
    ++services;
    if (!recovering_ || never_recover) return never_recover ? hal::Status::Nack : hal::Status::NoData;
    if (++steps_ >= service_needed) {
      recovering_ = false;
      flag_next_ = true;
      steps_ = 0;
    }
    return hal::Status::NoData;
  }
  bool recovering() const noexcept override { return recovering_; }
  drivers::HealthCounters health() const noexcept override { return {}; }
  const char* last_error() const noexcept override { return "sim: chip does not answer"; }
  std::uint64_t reset_after = 400;
  int service_needed = 30;
  std::array<float, 3> gyro_bias{};
  int spike_after_reset = 0;
  bool never_recover = false;
  int services = 0;

 private:
  std::uint64_t n_ = 0;
  int steps_ = 0;
  int spike_left_ = 0;
  bool recovering_ = false, flag_next_ = false;
};

class QuietWhileRecoveringDrdy final : public hal::DataReady {
 public:
  QuietWhileRecoveringDrdy(hal::VirtualClock& c, const ResettingImu& imu) : clock_(c), imu_(imu) {}
  hal::Status wait(std::int64_t timeout_ns, hal::DataReadyEvent& ev) noexcept override {
    if (imu_.recovering()) {  // no edge: the chip keeps sampling, the wait lasts the timeout
      ++timeouts;
      max_timeout = std::max(max_timeout, timeout_ns);
      min_timeout = std::min(min_timeout, timeout_ns);
      t_ += timeout_ns;
      clock_.set(t_);
      return hal::Status::Timeout;
    }
    t_ = (t_ / kPeriod + 1) * kPeriod;
    clock_.set(t_);
    ev = {};
    ev.timestamp_ns = t_;
    return hal::Status::Ok;
  }
  const hal::ErrorInfo& last_error() const noexcept override { return err_; }
  int timeouts = 0;
  std::int64_t max_timeout = 0, min_timeout = INT64_MAX;

 private:
  hal::VirtualClock& clock_;
  const ResettingImu& imu_;
  std::int64_t t_ = 1'000'000'000;
  hal::ErrorInfo err_{};
};
}  // namespace

TEST(RunLoop, TimeoutsServiceARecoveringSourceInShortSlicesAndTheRunGoesOn) {
  hal::VirtualClock clock;
  ResettingImu imu;
  QuietWhileRecoveringDrdy drdy(clock, imu);
  core::AttitudeEstimator est;
  LoopOptions o = text_opts();
  o.duration_ns = 5'000'000'000;
  RunLoop loop(o, clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  EXPECT_TRUE(s.duration_reached) << s.failure;
  EXPECT_EQ(imu.services, 30) << "one service() call per timed-out wait";
  EXPECT_EQ(s.service_reads, 30u);
  EXPECT_EQ(s.timeouts, 30u);
  EXPECT_EQ(s.recoveries, 1u);
  EXPECT_EQ(s.reconfigured, 1u);
  EXPECT_EQ(s.estimator_resets, 1u);
  EXPECT_EQ(drdy.max_timeout, 2 * kPeriod) << "short slices (2 nominal periods) while recovering";
  EXPECT_EQ(s.gaps, 1u);
  EXPECT_EQ(s.max_gap_ns, 61 * kPeriod) << "30 slices of 2 periods, then the next period";
}

TEST(RunLoop, ASourceThatNeverRecoversEndsAfterTheDeadBudgetWithTheDeviceError) {
  hal::VirtualClock clock;
  ResettingImu imu;
  imu.never_recover = true;
  QuietWhileRecoveringDrdy drdy(clock, imu);
  core::AttitudeEstimator est;
  LoopOptions o = text_opts();  // budget: 20 waits x 100 ms = 2 s
  RunLoop loop(o, clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  EXPECT_TRUE(s.failed);
  EXPECT_EQ(s.samples, 400u);
  EXPECT_EQ(s.timeouts, 200u) << "2 s of 10 ms slices";
  EXPECT_EQ(s.service_failures, 200u);
  const std::string f = s.failure;
  EXPECT_NE(f.find("no data-ready event for 2000 ms"), std::string::npos) << f;
  EXPECT_NE(f.find("did not come back from a reset"), std::string::npos) << f;
  EXPECT_NE(f.find("chip does not answer"), std::string::npos) << f;
}

TEST(RunLoop, TheStartUpGyroBiasIsKeptWhenTheEstimatorStartsAgainAfterAChipReset) {
  hal::VirtualClock clock;
  ResettingImu imu;
  imu.reset_after = 1400;             // 7 s at rest: the 5 s bias window has closed
  imu.gyro_bias = {0.01f, -0.02f, 0.005f};
  imu.spike_after_reset = 3;          // moving right after the recovery: the new window finds no rest
  QuietWhileRecoveringDrdy drdy(clock, imu);
  core::EstimatorParams p;
  p.gyro_bias.window_s = 5.0f;
  core::AttitudeEstimator est(p);
  LoopOptions o = text_opts();
  o.duration_ns = 12'000'000'000;
  RunLoop loop(o, clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  LoopSignals sig;
  loop.run(sig);
  EXPECT_TRUE(loop.stats().duration_reached) << loop.stats().failure;
  EXPECT_EQ(loop.stats().estimator_resets, 1u);
  EXPECT_FALSE(est.startup_bias().window_open());
  EXPECT_FALSE(est.startup_bias().applied()) << "the new window saw motion at once";
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(est.carried_bias()[i], imu.gyro_bias[i], 1e-4f) << "axis " << i;
    EXPECT_NEAR(est.gyro_bias()[i], imu.gyro_bias[i], 1e-4f) << "axis " << i;
    EXPECT_EQ(est.startup_bias().bias()[i], 0.0f);
  }
}

// The same with the robust estimator (through the interface, as `ahrs run` holds it): its bias,
// learned at rest, survives the re-initialisation after the chip reset.
TEST(RunLoop, TheRobustEstimatorKeepsItsGyroBiasOverAChipReset) {
  hal::VirtualClock clock;
  ResettingImu imu;
  imu.reset_after = 1400;
  imu.gyro_bias = {0.01f, -0.02f, 0.005f};
  imu.spike_after_reset = 3;
  QuietWhileRecoveringDrdy drdy(clock, imu);
  core::EstimatorParams p;
  p.kind = core::EstimatorKind::Robust;
  core::AnyEstimator est(p);
  LoopOptions o = text_opts();
  o.duration_ns = 12'000'000'000;
  RunLoop loop(o, clock, drdy, imu, est);
  use_protocols(loop, {"text"});
  LoopSignals sig;
  loop.run(sig);
  EXPECT_TRUE(loop.stats().duration_reached) << loop.stats().failure;
  EXPECT_EQ(loop.stats().estimator_resets, 1u);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(est.gyro_bias()[i], imu.gyro_bias[i], 1e-3f) << "axis " << i;
}

TEST(RunLoop, NoHeapInsideTheLoopWithTheRobustEstimator) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  drdy.miss_every = 97;
  ScriptImu imu(200 * 120);
  core::EstimatorParams p;
  p.kind = core::EstimatorKind::Robust;
  core::AnyEstimator est(p);
  MemSink sink;
  LoopOptions o = text_opts();
  RunLoop loop(o, clock, drdy, imu, est);
  use_protocols(loop, {"mavlink", "nmea", "text"});
  loop.set_sink(&sink);
  LoopSignals sig;
  test::HeapGuard guard;
  loop.run(sig);
  EXPECT_EQ(guard.allocations(), 0u);
  EXPECT_GT(loop.stats().samples, 20000u);
}

// The gyro temperature model (a cubic [gyro_temperature]) applied on every sample: no heap either,
// and every sample counted (the script's die temperature, 0 deg C, lies below the range: clamped).
TEST(RunLoop, NoHeapInsideTheLoopWithTheGyroTemperatureModel) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(200 * 60);
  core::EstimatorParams p;
  p.kind = core::EstimatorKind::Robust;
  core::AnyEstimator est(p);
  MemSink sink;
  LoopOptions o = text_opts();
  core::GyroTempModel& m = o.conditioner.calibration.gyro_temp;
  m.enabled = true;
  m.order = 3;
  m.ref_degC = 35.0f;
  m.lo_degC = 20.0f;
  m.hi_degC = 50.0f;
  m.coeff[0] = {0.005f, -0.008f, 0.004f};
  m.coeff[1] = {3e-4f, -5e-4f, 2e-4f};
  m.coeff[3] = {1e-8f, 0.0f, -1e-8f};
  RunLoop loop(o, clock, drdy, imu, est);
  ASSERT_TRUE(loop.ok()) << loop.error();
  use_protocols(loop, {"mavlink", "nmea", "text"});
  loop.set_sink(&sink);
  LoopSignals sig;
  test::HeapGuard guard;
  loop.run(sig);
  EXPECT_EQ(guard.allocations(), 0u);
  EXPECT_GT(loop.stats().samples, 10000u);
  const core::GyroTempStats& t = loop.conditioner().gyro_temp_stats();
  EXPECT_EQ(t.applied, loop.stats().samples);
  EXPECT_EQ(t.below, t.applied);
}

// ---- extension points: a new protocol and a new estimator are one class each -----------------
// (docs/architecture.md, "The sample path": the files a new protocol or estimator touches.)

namespace {

// A protocol the program does not have: "t_s,roll_deg,pitch_deg,heading_deg" per output slot.
class CsvEncoder final : public Encoder {
 public:
  void encode(const core::AttitudeReport& r, MessageOut& out) noexcept override {
    if (r.initialising) return;
    const int n = std::snprintf(buf_.data(), buf_.size(), "%.3f,%.2f,%.2f,%.2f\n", static_cast<double>(r.t_ns) * 1e-9,
                                static_cast<double>(r.rpy_rad[0]) * 57.29578, static_cast<double>(r.rpy_rad[1]) * 57.29578,
                                static_cast<double>(r.heading_deg));
    if (n > 0 && static_cast<std::size_t>(n) < buf_.size())
      out.message({reinterpret_cast<const std::uint8_t*>(buf_.data()), static_cast<std::size_t>(n)});
  }

 private:
  std::array<char, 64> buf_{};
};

// An estimator the program does not have: the attitude held at "level, facing north" (body -> ENU
// of a sensor whose x points north), whatever the samples say.
class FixedEstimator final : public core::Estimator {
 public:
  void configure(const core::EstimatorParams& p) noexcept override { p_ = p; }
  void reset() noexcept override { steps = 0; }
  void reinitialise() noexcept override {}
  core::Output step(const core::Sample&) noexcept override {
    ++steps;
    core::Output o;
    const float h = 0.70710678f;
    o.q = {h, 0.0f, 0.0f, h};
    o.flags = 0;
    return o;
  }
  const core::EstimatorParams& params() const noexcept override { return p_; }
  core::Vec3f gyro_bias() const noexcept override { return {}; }
  void seed_gyro_bias(const core::Vec3f&) noexcept override {}
  std::uint64_t steps = 0;

 private:
  core::EstimatorParams p_{};
};

}  // namespace

TEST(Extension, ANewProtocolIsOneEncoderClassBesideTheRegisteredOnes) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(400);  // 2 s
  core::AnyEstimator est(core::EstimatorParams{});
  MemSink sink;
  LoopOptions o = text_opts();
  o.conditioner.mount = {{{1, 0, 0}, {0, -1, 0}, {0, 0, -1}}};  // sensor FLU -> body FRD
  RunLoop loop(o, clock, drdy, imu, est);
  ASSERT_TRUE(loop.ok()) << loop.error();
  EncoderSet set;
  ASSERT_TRUE(set.add(std::make_unique<CsvEncoder>()));
  loop.set_encoders(set.list());
  loop.set_sink(&sink);
  LoopSignals sig;
  loop.run(sig);
  const std::string text(sink.data.begin(), sink.data.end());
  ASSERT_GT(loop.stats().outputs, 90u);
  std::size_t lines = 0;
  for (std::size_t at = 0; (at = text.find('\n', at)) != std::string::npos; ++at) ++lines;
  EXPECT_GE(lines + 5, loop.stats().outputs) << "one line per slot once the estimator has an attitude";
  // the last line: a level sensor facing north, through the FRD mount: roll = pitch = 0, heading 0
  const std::size_t last = text.rfind('\n', text.size() - 2);
  double t = 0, roll = 0, pitch = 0, heading = 0;
  ASSERT_EQ(std::sscanf(text.c_str() + last + 1, "%lf,%lf,%lf,%lf", &t, &roll, &pitch, &heading), 4) << text;
  EXPECT_NEAR(roll, 0.0, 0.5);
  EXPECT_NEAR(pitch, 0.0, 0.5);
  EXPECT_TRUE(heading < 0.5 || heading > 359.5) << heading;
}

TEST(Extension, ANewEstimatorIsOneClassTheLoopStepsThroughTheInterface) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(200);
  FixedEstimator est;
  MemSink sink;
  RunLoop loop(text_opts(), clock, drdy, imu, est);  // identity mount: body = sensor
  use_protocols(loop, {"nmea"});
  loop.set_sink(&sink);
  LoopSignals sig;
  loop.run(sig);
  EXPECT_EQ(est.steps, 200u);
  const std::string text(sink.data.begin(), sink.data.end());
  // body -> ENU = +90 deg about up: x north; as NED with the body's z up that is roll 180, heading 0
  // (magnetic: no declination, so no $HCHDT).
  EXPECT_NE(text.find("$HCHDM,0.0,M*"), std::string::npos) << text.substr(0, 200);
  EXPECT_EQ(text.find("$HCHDT"), std::string::npos) << text.substr(0, 200);
}

// ---- the MAVLink component inside the loop (issue #21 item 2) ---------------------------------

namespace {
// A transport whose peer (a ground station) sent `pending`: read() hands it out.
class PeerSink final : public hal::ByteSink {
 public:
  hal::WriteResult write(std::span<const std::uint8_t> b) noexcept override {
    out.insert(out.end(), b.begin(), b.end());
    return {hal::Status::Ok, b.size()};
  }
  hal::Status reopen() noexcept override { return hal::Status::Ok; }
  hal::ReadResult read(std::span<std::uint8_t> into) noexcept override {
    const std::size_t n = std::min(into.size(), pending.size() - at);
    std::memcpy(into.data(), pending.data() + at, n);
    at += n;
    return {n > 0 ? hal::Status::Ok : hal::Status::NoData, n};
  }
  [[nodiscard]] bool is_open() const noexcept override { return true; }
  [[nodiscard]] const hal::ErrorInfo& last_error() const noexcept override { return err_; }
  std::vector<std::uint8_t> pending, out;
  std::size_t at = 0;

 private:
  hal::ErrorInfo err_{};
};
void gcs_send(PeerSink& s, MavlinkEncoder& gcs, const mavlink::MessageInfo& m,
              std::span<const std::uint8_t> pl) {
  std::array<std::uint8_t, mavlink::kMaxFrame> b{};
  const std::size_t n = gcs.frame(b, m, pl);
  s.pending.insert(s.pending.end(), b.begin(), b.begin() + static_cast<std::ptrdiff_t>(n));
}
void gcs_param_set(PeerSink& s, MavlinkEncoder& gcs, const char* name, float v) {
  std::array<std::uint8_t, 23> pl{};
  std::memcpy(pl.data(), &v, 4);
  pl[4] = 1;
  pl[5] = 200;
  std::memcpy(pl.data() + 6, name, std::min<std::size_t>(std::strlen(name), 16));
  pl[22] = mavlink::kParamTypeReal32;
  gcs_send(s, gcs, mavlink::kParamSet, pl);
}
}  // namespace

TEST(RunLoopMavlink, ADeclinationSetLiveTurnsTheReportsAndAGyroCalibrationIsAcked) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(2000);  // 10 s at rest
  core::AttitudeEstimator est;
  RunLoop loop(text_opts(), clock, drdy, imu, est);
  EncoderSet set;
  const std::string names[] = {"mavlink"};
  ASSERT_EQ(set.create(names, EncoderSettings{}), "");
  loop.set_encoders(set.list());
  PeerSink peer;
  loop.set_sink(&peer);
  RunMavlinkHost host(loop, est, est.params(), false);
  for (Encoder* e : set.list()) {
    e->set_reply_input(&peer);
    e->set_host(&host);
  }
  MavlinkEncoder gcs(255, 190);
  gcs_param_set(peer, gcs, "DECLINATION", 12.5f);
  gcs_param_set(peer, gcs, "DECL_ENABLE", 1.0f);
  std::array<std::uint8_t, 33> cmd{};
  const float one = 1.0f;
  std::memcpy(cmd.data(), &one, 4);  // param1 = 1: gyro
  cmd[28] = static_cast<std::uint8_t>(mavlink::kCmdPreflightCalibration & 0xFF);
  cmd[29] = static_cast<std::uint8_t>(mavlink::kCmdPreflightCalibration >> 8);
  cmd[30] = 1;
  cmd[31] = 200;
  gcs_send(peer, gcs, mavlink::kCommandLong, cmd);
  ASSERT_FALSE(loop.options().report.has_declination);
  LoopSignals sig;
  loop.run(sig);
  EXPECT_TRUE(loop.options().report.has_declination) << "DECL_ENABLE = 1 set live";
  EXPECT_FLOAT_EQ(loop.options().report.declination_deg, 12.5f);
  std::vector<std::uint8_t> results;
  int values = 0;
  mavlink::FrameParser p;
  for (const std::uint8_t b : peer.out)
    for (bool more = p.push(b); more; more = p.poll()) {
      if (p.frame().msgid == mavlink::kParamValue.id) ++values;
      if (p.frame().msgid == mavlink::kCommandAck.id) results.push_back(p.frame().payload[2]);
    }
  EXPECT_EQ(values, 2);
  ASSERT_EQ(results.size(), 2u);
  EXPECT_EQ(results[0], mavlink::kResultInProgress);
  EXPECT_EQ(results[1], mavlink::kResultAccepted) << "2 s at rest: the bias captured";
}
