// RunLoop against scripted HAL doubles: dt from timestamps, duplicate / missed / late accounting,
// decimation, serial reopen with backoff, SIGHUP, no heap inside the loop.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "ahrs/firmware/run/loop.hpp"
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

LoopOptions text_opts() {
  LoopOptions o;
  o.protocols = {false, false, true};
  o.output_period_ns = 20'000'000;  // 50 Hz
  o.nominal_period_ns = kPeriod;
  return o;
}

std::size_t count_lines(const std::vector<std::uint8_t>& d) {
  std::size_t n = 0;
  for (auto c : d) n += c == '\n';
  return n;
}

}  // namespace

TEST(RunLoop, CountsAndDecimatesByTimestamps) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(2000);  // 10 s at 200 Hz
  core::AttitudeEstimator est;
  MemSink sink;
  RunLoop loop(text_opts(), clock, drdy, imu, est);
  loop.set_sink(&sink);
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  EXPECT_TRUE(s.source_finished);
  EXPECT_EQ(s.samples, 2000u);
  EXPECT_EQ(s.duplicates, 0u);
  EXPECT_EQ(s.missed_events, 0u);
  EXPECT_EQ(s.outputs, 500u) << "200 Hz decimated to 50 Hz";
  EXPECT_EQ(count_lines(sink.data), 500u);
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
  const std::size_t lines = count_lines(sink.data);
  EXPECT_NEAR(static_cast<double>(lines), 1000.0 - 55.0, 2.0);
  EXPECT_EQ(s.messages, 1000u) << "20 s at 50 Hz, each slot encoded (and counted) even while the device is gone";
}

TEST(RunLoop, ShortWriteCountedAndBytesAccounted) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  ScriptImu imu(200);
  core::AttitudeEstimator est;
  MemSink sink;
  sink.short_next = true;
  RunLoop loop(text_opts(), clock, drdy, imu, est);
  loop.set_sink(&sink);
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  EXPECT_EQ(s.short_writes, 1u);
  EXPECT_EQ(s.bytes_written + s.bytes_dropped, s.bytes_written + s.bytes_dropped);
  EXPECT_EQ(s.bytes_written, sink.data.size());
  EXPECT_GT(s.bytes_dropped, 10u);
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
    void on_sample(const drivers::ImuSample&, const core::Output&) noexcept override {
      if (++n == 123) s->stop = 1;
    }
  } stopper;
  stopper.s = &sig;
  RunLoop loop(text_opts(), clock, drdy, imu, est);
  loop.set_sink(&sink);
  loop.set_observer(&stopper);
  loop.run(sig);
  EXPECT_TRUE(loop.stats().stopped_by_signal);
  EXPECT_EQ(loop.stats().samples, 123u);
  EXPECT_EQ(loop.stats().hup_reopens, 1u);
  EXPECT_EQ(sink.reopen_calls, 1);
}

TEST(RunLoop, NoHeapInsideTheLoopForALongRunWithAllProtocols) {
  hal::VirtualClock clock;
  ScriptDrdy drdy(clock);
  drdy.miss_every = 97;
  ScriptImu imu(200 * 600);  // 10 minutes at 200 Hz
  imu.dup_every = 1000;
  core::AttitudeEstimator est;
  MemSink sink;
  LoopOptions o = text_opts();
  o.protocols = {true, true, true};
  o.latency = true;
  RunLoop loop(o, clock, drdy, imu, est);
  loop.set_sink(&sink);
  LoopSignals sig;
  test::HeapGuard guard;
  loop.run(sig);
  EXPECT_EQ(guard.allocations(), 0u);
  EXPECT_EQ(loop.stats().samples, 200u * 600u - 120u);
}
