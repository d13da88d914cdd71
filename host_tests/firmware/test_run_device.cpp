// The whole path in-process: simulated MPU-9250 (synthetic motion, SPI and I2C) -> driver ->
// RunLoop -> encoders + recorders. No heap inside the loop for a long run; data-ready faults
// injected in the simulated chip are counted exactly.
#include <gtest/gtest.h>

#include <bit>

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/rotation.hpp"
#include "ahrs/drivers/sim_mpu9250.hpp"
#include "ahrs/firmware/io/csv_writers.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "ahrs/firmware/run/devices.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/run/pipeline.hpp"
#include "ahrs/firmware/run/telemetry.hpp"
#include "test_support.hpp"

using namespace ahrs;
using namespace ahrs::firmware::run;

namespace {
class CountingSink final : public hal::ByteSink {
 public:
  hal::WriteResult write(std::span<const std::uint8_t> b) noexcept override {
    bytes += b.size();
    ++writes;
    return {hal::Status::Ok, b.size()};
  }
  hal::Status reopen() noexcept override { return hal::Status::Ok; }
  bool is_open() const noexcept override { return true; }
  const hal::ErrorInfo& last_error() const noexcept override { return err; }
  std::size_t bytes = 0, writes = 0;
  hal::ErrorInfo err{};
};

// The program's loop options for cfg (pipeline.hpp), and its encoders (kept to the end of the test program).
LoopOptions options_for(const RunConfig& cfg, const DeviceStack& dev) { return loop_options(cfg, dev); }

void use_protocols(RunLoop& loop, const RunConfig& cfg) {
  static std::vector<std::unique_ptr<EncoderSet>> keep;
  keep.push_back(std::make_unique<EncoderSet>());
  ASSERT_EQ(keep.back()->create(cfg.protocols.names, encoder_settings(cfg)), "");
  loop.set_encoders(keep.back()->list());
}
}  // namespace

class RunDevice : public ::testing::TestWithParam<const char*> {};

TEST_P(RunDevice, LongSimulatedRunAllocatesNothingInTheLoop) {
  RunConfig cfg;
  ASSERT_EQ(parse_device(GetParam(), cfg.device), "");
  ASSERT_EQ(parse_protocols("mavlink,nmea,text", cfg.protocols), "");
  cfg.duration_s = 300.0;  // 5 minutes at 200 Hz = 60000 samples
  DeviceStack dev;
  ASSERT_EQ(open_device(cfg, dev), "");
  const std::string est_path = ::testing::TempDir() + "/fw_noheap_est.csv";
  const std::string rec_path = ::testing::TempDir() + "/fw_noheap_rec.csv";
  firmware::io::EstimateCsvWriter est;
  firmware::io::ReplayCsvWriter rec;
  std::string err;
  ASSERT_TRUE(est.open(est_path, err)) << err;
  ASSERT_TRUE(rec.open(rec_path, false, err)) << err;
  ASSERT_TRUE(est.header());
  ASSERT_TRUE(rec.header());
  core::AnyEstimator estimator(cfg.estimator);
  CountingSink sink;
  LoopOptions lo = options_for(cfg, dev);
  lo.latency = true;
  RunLoop loop(lo, *dev.loop_clock, *dev.drdy, *dev.imu, estimator);
  use_protocols(loop, cfg);
  loop.set_sink(&sink);
  loop.set_estimates(&est);
  loop.set_recorder(&rec);
  LoopSignals sig;
  {
    test::HeapGuard guard;
    loop.run(sig);
    EXPECT_EQ(guard.allocations(), 0u) << "heap allocations inside RunLoop::run()";
  }
  const LoopStats& s = loop.stats();
  EXPECT_TRUE(s.duration_reached);
  EXPECT_EQ(s.samples, 60001u);
  EXPECT_EQ(s.missed_events, 0u);
  EXPECT_EQ(s.read_failures, 0u);
  EXPECT_EQ(s.outputs, 15001u) << "50 Hz out of 200 Hz";
  EXPECT_EQ(s.bytes_written, sink.bytes);
  EXPECT_GT(sink.bytes, 15000u * 100u);
  ASSERT_TRUE(est.close());
  ASSERT_TRUE(rec.close());
  EXPECT_EQ(est.rows_written(), 60001u);
  EXPECT_EQ(rec.rows_written(), 60001u);
  std::remove(est_path.c_str());
  std::remove(rec_path.c_str());
}

INSTANTIATE_TEST_SUITE_P(Buses, RunDevice, ::testing::Values("sim-spi:synthetic", "sim-i2c:synthetic"));

TEST(RunDeviceFaults, InjectedDataReadyMissesAndLateEventsAreCountedExactly) {
  RunConfig cfg;
  ASSERT_EQ(parse_device("sim-spi:synthetic", cfg.device), "");
  cfg.protocols.names = {"text"};
  cfg.duration_s = 10.0;
  cfg.inject = "drdy-miss:10,drdy-late:7";
  DeviceStack dev;
  ASSERT_EQ(open_device(cfg, dev), "");
  ASSERT_NE(dev.sim_drdy, nullptr);
  core::AnyEstimator estimator(cfg.estimator);
  LoopOptions lo = options_for(cfg, dev);
  RunLoop loop(lo, *dev.loop_clock, *dev.drdy, *dev.imu, estimator);
  use_protocols(loop, cfg);
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  // 10 s at 200 Hz: 2001 chip samples from t = 0; every 10th data-ready edge is lost.
  const std::uint64_t ticks = s.samples + s.missed_events;
  EXPECT_EQ(s.events, s.samples);
  EXPECT_EQ(s.duplicates, 0u);
  EXPECT_NEAR(static_cast<double>(s.missed_events), static_cast<double>(ticks) / 10.0, 1.0);
  EXPECT_EQ(s.gaps, s.missed_events) << "each lost edge leaves a two-period step in the timestamps";
  EXPECT_EQ(s.gap_samples, s.missed_events);
  EXPECT_GT(s.late_events, 0u);
  EXPECT_EQ(dev.imu->health().data_ready_missed, s.missed_events) << "the driver saw the same misses";
}

namespace {
// A real-time pace clock that loses `stall_ns` once, at sample `at` (as SIGSTOP would): the loop's
// sleep_until() jumps, like VirtualClock's, and the observer makes the jump.
struct StallingPace final : SampleObserver {
  hal::VirtualClock pace{0};
  std::uint64_t n = 0, at = 0;
  std::int64_t stall_ns = 0;
  void on_sample(const core::ConditionedSample&, const core::Output&) noexcept override {
    if (++n == at) pace.advance(stall_ns);
  }
};
}  // namespace

TEST(RunDeviceFaults, ARealTimeRunThatStallsLosesTheChipsSamplesAndSaysSo) {
  RunConfig cfg;
  ASSERT_EQ(parse_device("sim-spi:synthetic", cfg.device), "");
  cfg.protocols.names = {"text"};
  cfg.duration_s = 10.0;
  DeviceStack dev;
  ASSERT_EQ(open_device(cfg, dev), "");
  core::AnyEstimator estimator(cfg.estimator);
  StallingPace stall;
  stall.at = 1000;  // t = 4.995 s
  stall.stall_ns = 3'000'000'000;
  LoopOptions lo = options_for(cfg, dev);
  lo.pace_clock = &stall.pace;
  RunLoop loop(lo, *dev.loop_clock, *dev.drdy, *dev.imu, estimator);
  use_protocols(loop, cfg);
  loop.set_observer(&stall);
  LoopSignals sig;
  loop.run(sig);
  const LoopStats& s = loop.stats();
  // the chip went on sampling for the 3 s (600 samples at 200 Hz): missed, one late event, one gap
  EXPECT_EQ(s.pace_stalls, 1u);
  EXPECT_EQ(s.late_events, 1u);
  EXPECT_NEAR(static_cast<double>(s.missed_events), 600.0, 2.0);
  EXPECT_EQ(s.gaps, 1u);
  EXPECT_EQ(s.missed_events, s.gap_samples);
  EXPECT_EQ(s.samples + s.missed_events, 2001u);
  EXPECT_EQ(s.est_flag_counts[std::countr_zero(static_cast<unsigned>(core::kFlagStall))], 1u)
      << "the estimator saw the gap";
  EXPECT_TRUE(s.duration_reached);
}

// Issue #20: `--inject drdy-miss:1` (every edge lost) ended with "end of the source" and exit 0; the
// README documents a data-ready line without edges as FAILED data-ready, the device answering reads.
TEST(RunDeviceFaults, EveryDataReadyEdgeLostEndsTheRunWithTheDataReadyFailure) {
  for (const char* device : {"sim-spi:synthetic", "sim-i2c:synthetic"}) {
    RunConfig cfg;
    ASSERT_EQ(parse_device(device, cfg.device), "");
    cfg.protocols.names = {"text"};
    cfg.duration_s = 10.0;
    cfg.inject = "drdy-miss:1";
    DeviceStack dev;
    ASSERT_EQ(open_device(cfg, dev), "");
    core::AnyEstimator estimator(cfg.estimator);
    LoopOptions lo = options_for(cfg, dev);
    RunLoop loop(lo, *dev.loop_clock, *dev.drdy, *dev.imu, estimator);
    use_protocols(loop, cfg);
    LoopSignals sig;
    loop.run(sig);
    const LoopStats& s = loop.stats();
    EXPECT_TRUE(s.failed) << device;
    EXPECT_FALSE(s.source_finished) << device;
    EXPECT_EQ(s.events, 0u) << device;
    EXPECT_GE(s.timeouts, lo.max_consecutive_timeouts) << device;
    const std::string f = s.failure;
    EXPECT_EQ(f.rfind("data-ready: no data-ready event for ", 0), 0u) << device << ": " << f;
    EXPECT_NE(f.find("; the device answers reads: the data-ready line gives no edges"), std::string::npos)
        << device << ": " << f;
    EXPECT_LE(dev.sim->counters().samples, 3u * 200u)
        << device << ": stopped after the 2 s budget, not at the end";
  }
}

TEST(RunDeviceFaults, BadDeviceSpecsFailWithAMessage) {
  RunConfig cfg;
  ASSERT_EQ(parse_device("sim-spi:/nonexistent/rec.csv.gz", cfg.device), "");
  DeviceStack dev;
  const std::string err = open_device(cfg, dev);
  EXPECT_NE(err.find("/nonexistent/rec.csv.gz"), std::string::npos) << err;
  RunConfig c2;
  c2.sample_rate_hz = 300.0;  // not 1000/(1+N)
  DeviceStack dev2;
  const std::string e2 = open_device(c2, dev2);
  EXPECT_NE(e2.find("not 1000/(1+N)"), std::string::npos) << e2;
  RunConfig c3;
  c3.inject = "drdy-miss:0";
  DeviceStack dev3;
  EXPECT_NE(open_device(c3, dev3).find("positive integer"), std::string::npos);
}

// ---- chip reset (brown-out) in the middle of a run ------------------------------------------
// The chip loses its INT configuration when it resets: with its own data-ready no edge comes, and
// only the loop's service() calls on the wait timeouts let the driver notice the reset and run its
// recovery. With a timer the reads go on anyway. Either way the run must recover and go on to the
// end of the duration, with the reset visible in the counters.
namespace {
struct ResetCase {
  const char* device;
  const char* drdy;  // "" = the simulated chip's own data-ready
};

// Attitude error (angle between estimate and truth, body -> ENU: the truth is turned by the mount
// like the samples) over samples after t_from.
class AngleError final : public SampleObserver {
 public:
  AngleError(const drivers::SimMpu9250& sim, std::int64_t t_from_ns, const core::Mat3f& mount)
      : sim_(sim), from_(t_from_ns), sensor_from_body_(core::quat_conj(core::quat_from_matrix(mount))) {}
  void on_sample(const core::ConditionedSample& s, const core::Output& out) noexcept override {
    if (first_ < 0) first_ = s.t_ns;
    const drivers::TruthSample& t = sim_.current();
    if (s.t_ns - first_ < from_ || !t.has_ref || (out.flags & core::kFlagInitialising)) return;
    const core::Quatf ref = core::quat_mul(t.ref_q, sensor_from_body_);
    double d = 0.0;
    for (std::size_t i = 0; i < 4; ++i) d += static_cast<double>(out.q[i]) * static_cast<double>(ref[i]);
    d = std::fabs(d) > 1.0 ? 1.0 : std::fabs(d);
    const double a = 2.0 * std::acos(d) * 180.0 / 3.141592653589793;
    sum2_ += a * a;
    ++n_;
  }
  double rms_deg() const { return n_ ? std::sqrt(sum2_ / static_cast<double>(n_)) : 0.0; }
  std::size_t n() const { return n_; }

 private:
  const drivers::SimMpu9250& sim_;
  std::int64_t from_;
  core::Quatf sensor_from_body_;
  std::int64_t first_ = -1;
  double sum2_ = 0.0;
  std::size_t n_ = 0;
};

struct ResetRun {
  LoopStats stats{};
  drivers::HealthCounters health{};
  std::uint32_t sim_resets = 0;
  bool int_enabled_at_end = false;
  double rms_after_deg = 0.0;
  std::size_t scored = 0;
};

// dt_max_s > 0: the estimator's gap limit (robust and ekf) set to it.
ResetRun run_with_inject(const ResetCase& c, const std::string& inject, double duration_s, bool reinit = true,
                         float dt_max_s = 0.0f) {
  RunConfig cfg;
  EXPECT_EQ(parse_device(c.device, cfg.device), "");
  if (c.drdy[0] != '\0') {
    EXPECT_EQ(parse_drdy(c.drdy, cfg.drdy), "");
  }
  cfg.protocols.names = {"mavlink", "nmea", "text"};
  cfg.duration_s = duration_s;
  cfg.inject = inject;
  if (dt_max_s > 0.0f) cfg.estimator.robust.dt_max_s = cfg.estimator.ekf.dt_max_s = dt_max_s;
  DeviceStack dev;
  ResetRun r;
  const std::string err = open_device(cfg, dev);
  EXPECT_EQ(err, "");
  if (!err.empty()) return r;
  core::AnyEstimator estimator(cfg.estimator);
  CountingSink sink;
  LoopOptions lo = options_for(cfg, dev);
  lo.reinit_after_reset = reinit;
  RunLoop loop(lo, *dev.loop_clock, *dev.drdy, *dev.imu, estimator);
  use_protocols(loop, cfg);
  loop.set_sink(&sink);
  AngleError err_after(*dev.sim, 6'000'000'000, cfg.mount);  // from t = 6 s (a reset at 4 s is over by then)
  loop.set_observer(&err_after);
  LoopSignals sig;
  {
    test::HeapGuard guard;
    loop.run(sig);
    EXPECT_EQ(guard.allocations(), 0u) << "heap allocations inside RunLoop::run() during a recovery";
  }
  r.stats = loop.stats();
  r.health = dev.imu->health();
  r.sim_resets = dev.sim->counters().resets;
  r.int_enabled_at_end =
      (dev.sim->peek(drivers::mpu9250::Register::INT_ENABLE) & drivers::mpu9250::INT_ENABLE::RAW_RDY_EN) != 0;
  r.rms_after_deg = err_after.rms_deg();
  r.scored = err_after.n();
  return r;
}
}  // namespace

class RunDeviceReset : public ::testing::TestWithParam<ResetCase> {};

TEST_P(RunDeviceReset, ChipResetMidRunIsDetectedReconfiguredAndSamplesResume) {
  const ResetCase c = GetParam();
  const ResetRun r = run_with_inject(c, "reset-at:4", 10.0);
  const LoopStats& s = r.stats;
  EXPECT_TRUE(s.duration_reached) << "the run must go on to the end of --duration; failure: " << s.failure;
  EXPECT_FALSE(s.failed) << s.failure;
  EXPECT_GE(s.last_t_ns - s.first_t_ns, 10'000'000'000);
  EXPECT_GE(r.sim_resets, 1u);
  EXPECT_EQ(r.health.resets, 1u) << "the driver detected the reset once";
  EXPECT_EQ(s.reconfigured, 1u) << "one sample flagged kSampleReconfigured";
  EXPECT_EQ(s.estimator_resets, 1u);
  EXPECT_TRUE(r.int_enabled_at_end) << "INT_ENABLE.RAW_RDY_EN written again";
  // the recovery is one gap in the timestamps, bounded: < 0.6 s of samples (120 at 200 Hz)
  EXPECT_EQ(s.gaps, 1u);
  EXPECT_GT(s.gap_samples, 0u);
  EXPECT_LT(s.gap_samples, 120u);
  EXPECT_LT(s.max_gap_ns, 600'000'000);
  EXPECT_EQ(s.samples + s.gap_samples, 2001u) << "every chip sample is either stepped or counted as lost";
  if (c.drdy[0] == '\0') {
    // own data-ready: the pin went quiet, so the recovery ran from service() on timeouts
    EXPECT_GT(s.timeouts, 0u);
    EXPECT_EQ(s.service_reads, s.timeouts);
    EXPECT_EQ(s.recoveries, 1u);
  } else {
    EXPECT_EQ(s.timeouts, 0u) << "a timer keeps ticking through the reset";
  }
  // the estimator started again from the first sample after the recovery: back on the truth
  // (4.5-5 deg RMS from 6 to 10 s with the built-in parameters; the bound leaves room for retuning,
  // the comparison with the attitude carried over is the test below)
  ASSERT_GT(r.scored, 500u);
  EXPECT_LT(r.rms_after_deg, 8.0);
}

TEST_P(RunDeviceReset, TheEstimatorReinitialisesAfterTheResetWithOrWithoutTheLoopsCall) {
  const ResetCase c = GetParam();
  // The recovery's gap (0.4-0.6 s) is longer than dt_max_s: without the loop's re-initialisation
  // the estimator sees it as a stall and re-initialises itself (kFlagStall) from the same sample.
  // (Before the stall handling the estimator skipped the gap and carried its attitude across it,
  // which this test showed to be worse than the loop's re-initialisation. Predicting across the
  // gap with the rate before it, dt_max_s = 5, is what `carried` does: measured 3.3-4.1 deg here,
  // vs 4.5-5.0 re-initialised, on this smooth motion only; it is no answer to a stall of seconds.)
  const ResetRun on = run_with_inject(c, "reset-at:4", 10.0, true);
  const ResetRun off = run_with_inject(c, "reset-at:4", 10.0, false);
  EXPECT_EQ(on.stats.est_flag_counts[std::countr_zero(static_cast<unsigned>(core::kFlagStall))], 0u)
      << "the loop's re-initialisation comes first: no stall";
  EXPECT_EQ(off.stats.estimator_resets, 0u);
  EXPECT_EQ(off.stats.est_flag_counts[std::countr_zero(static_cast<unsigned>(core::kFlagStall))], 1u)
      << "one sample flagged stall";
  EXPECT_LT(off.rms_after_deg, 8.0);
  EXPECT_NEAR(off.rms_after_deg, on.rms_after_deg, 0.5)
      << "on " << on.rms_after_deg << " deg, off " << off.rms_after_deg;
}

TEST_P(RunDeviceReset, RepeatedResetsRecoverEachTime) {
  const ResetRun r = run_with_inject(GetParam(), "reset-at:2,reset-at:4.5,reset-at:7", 10.0);
  EXPECT_TRUE(r.stats.duration_reached) << r.stats.failure;
  EXPECT_EQ(r.health.resets, 3u);
  EXPECT_EQ(r.stats.reconfigured, 3u);
  EXPECT_EQ(r.stats.gaps, 3u);
  EXPECT_LT(r.stats.gap_samples, 3u * 120u);
}

TEST_P(RunDeviceReset, ADeadChipEndsTheRunWithAClearError) {
  const ResetCase c = GetParam();
  const ResetRun r = run_with_inject(c, "dead-at:4", 10.0);
  const LoopStats& s = r.stats;
  EXPECT_TRUE(s.failed);
  EXPECT_FALSE(s.duration_reached);
  EXPECT_EQ(s.samples, 800u) << "stepped until the chip died at t = 4 s";
  const std::string f = s.failure;
  if (c.drdy[0] == '\0') {
    EXPECT_NE(f.find("no data-ready event for 20"), std::string::npos) << f;
    EXPECT_NE(f.find("does not answer"), std::string::npos) << f;
  } else {
    EXPECT_EQ(f.rfind("device: ", 0), 0u) << f;
  }
  EXPECT_NE(f.find("injected failure"), std::string::npos) << "the driver's last error is quoted: " << f;
}

INSTANTIATE_TEST_SUITE_P(BusesAndDataReady, RunDeviceReset,
                         ::testing::Values(ResetCase{"sim-spi:synthetic", ""},
                                           ResetCase{"sim-i2c:synthetic", ""},
                                           ResetCase{"sim-spi:synthetic", "timer:200"},
                                           ResetCase{"sim-i2c:synthetic", "timer:200"}),
                         [](const ::testing::TestParamInfo<ResetCase>& i) {
                           std::string n = std::string(i.param.device).substr(4, 3) +
                                           (i.param.drdy[0] ? "_timer" : "_drdy");
                           return n;
                         });

TEST(RunDeviceFaults, ResetAndDeadSpecsAreChecked) {
  for (const char* bad :
       {"reset-at", "reset-at:0", "reset-at:-1", "reset-at:x", "dead-at:", "reset-at:3,reset-at:2"}) {
    RunConfig cfg;
    cfg.inject = bad;
    DeviceStack dev;
    const std::string e = open_device(cfg, dev);
    EXPECT_NE(e, "") << bad;
    EXPECT_EQ(e.rfind("--inject ", 0), 0u) << bad << ": " << e;
  }
  RunConfig ok;
  ok.inject = "reset-at:1.5,dead-at:9";
  DeviceStack dev;
  EXPECT_EQ(open_device(ok, dev), "");
}

// Issue #11: inputs are checked against what the chip can report at the configured full scale.
TEST(InputLimits, FollowTheConfiguredFullScale) {
  RunConfig cfg;
  core::EstimatorParams p{};
  const core::EstimatorParams builtin = p;
  cfg.gyro_range_dps = 2000;
  cfg.accel_range_g = 16;
  fit_input_limits(cfg, p);  // the largest ranges: the built-in limits stand
  EXPECT_EQ(p.robust.gyr_max_rads, builtin.robust.gyr_max_rads);
  EXPECT_EQ(p.robust.acc_max_ms2, builtin.robust.acc_max_ms2);
  EXPECT_EQ(p.robust.mag_max_uT, builtin.robust.mag_max_uT);
  cfg.gyro_range_dps = 250;
  cfg.accel_range_g = 2;
  fit_input_limits(cfg, p);
  EXPECT_NEAR(p.robust.gyr_max_rads, 1.15 * std::sqrt(3.0) * 250.0 * M_PI / 180.0, 1e-4);
  EXPECT_NEAR(p.robust.acc_max_ms2, 1.15 * std::sqrt(3.0) * 2.0 * 9.80665, 1e-3);
  // A gyro sample of 10 rad/s (possible at 2000 deg/s, not at 250) is flagged by every estimator.
  for (const auto kind : {core::EstimatorKind::Robust, core::EstimatorKind::Ekf}) {
    core::EstimatorParams q = p;
    q.kind = kind;
    core::AnyEstimator est(q);
    core::Sample s;
    s.dt_s = 0.005f;
    s.acc_ms2 = {0.0f, 0.0f, 9.81f};
    s.mag_uT = {20.0f, 0.0f, -40.0f};
    for (int i = 0; i < 400; ++i) (void)est.step(s);
    s.gyr_rads = {10.0f, 0.0f, 0.0f};
    EXPECT_NE(est.step(s).flags & core::kFlagGyroInvalid, 0u) << static_cast<int>(kind);
    s.gyr_rads = {5.0f, 0.0f, 0.0f};
    EXPECT_EQ(est.step(s).flags & core::kFlagGyroInvalid, 0u) << static_cast<int>(kind);
  }
}

// ---- a frozen sensor (#20): --inject stuck-at / stuck-data on the whole path -----------------------
namespace {
struct FrozenSample {
  std::int64_t t_ns;
  std::uint32_t flags;
  core::Vec3f bias;
};
// Per sample: time since the first one, flags, bias. The loop calls it before the encoders of that
// sample, so the sink tags each message with the sample it was made for.
class FlagTap final : public SampleObserver {
 public:
  void on_sample(const core::ConditionedSample& s, const core::Output& out) noexcept override {
    if (first_ < 0) first_ = s.t_ns;
    now = {s.t_ns - first_, out.flags, out.gyro_bias_rads};
    samples.push_back(now);
  }
  FrozenSample now{};
  std::vector<FrozenSample> samples;

 private:
  std::int64_t first_ = -1;
};
struct TaggedMessage {
  FrozenSample at;
  std::vector<std::uint8_t> bytes;
  [[nodiscard]] bool mavlink(std::uint32_t id) const {
    return bytes.size() > 10 && bytes[0] == 0xFD &&
           (bytes[7] | bytes[8] << 8 | bytes[9] << 16) == static_cast<int>(id);
  }
  [[nodiscard]] bool nmea() const { return !bytes.empty() && bytes[0] == '$'; }
  // An NMEA sentence that carries the heading (not $HCXDR / $HCROT: pitch, roll and the turn rate,
  // sent while the attitude is valid without a heading).
  [[nodiscard]] bool nmea_heading() const {
    const std::string_view s(reinterpret_cast<const char*>(bytes.data()), bytes.size());
    return nmea() && s.rfind("$HCXDR,", 0) != 0 && s.rfind("$HCROT,", 0) != 0;
  }
  [[nodiscard]] bool text() const { return bytes.size() > 2 && bytes[0] == 't' && bytes[1] == '='; }
};
class TapSink final : public hal::ByteSink {
 public:
  explicit TapSink(const FlagTap& tap) : tap_(tap) {}
  hal::WriteResult write(std::span<const std::uint8_t> b) noexcept override {
    messages.push_back({tap_.now, std::vector<std::uint8_t>(b.begin(), b.end())});
    return {hal::Status::Ok, b.size()};
  }
  hal::Status reopen() noexcept override { return hal::Status::Ok; }
  bool is_open() const noexcept override { return true; }
  const hal::ErrorInfo& last_error() const noexcept override { return err; }
  std::vector<TaggedMessage> messages;
  hal::ErrorInfo err{};

 private:
  const FlagTap& tap_;
};

struct FrozenRun {
  LoopStats stats{};
  drivers::HealthCounters health{};
  std::vector<FrozenSample> samples;
  std::vector<TaggedMessage> messages;
  double rms_after_deg = 0.0;
};

// `ahrs run` with the built-in parameters (robust) or another estimator kind.
FrozenRun run_frozen(const std::string& inject, double duration_s, std::int64_t score_from_ns,
                     core::EstimatorKind kind = core::EstimatorKind::Robust) {
  RunConfig cfg;
  cfg.estimator = firmware::io::default_params();
  cfg.estimator.kind = kind;
  EXPECT_EQ(parse_device("sim-spi:synthetic", cfg.device), "");
  cfg.protocols.names = {"mavlink", "nmea", "text"};
  cfg.duration_s = duration_s;
  cfg.inject = inject;
  DeviceStack dev;
  FrozenRun r;
  const std::string err = open_device(cfg, dev);
  EXPECT_EQ(err, "");
  if (!err.empty()) return r;
  core::AnyEstimator estimator(cfg.estimator);
  FlagTap tap;
  tap.samples.reserve(static_cast<std::size_t>(duration_s * 200.0) + 10);
  TapSink sink(tap);
  sink.messages.reserve(static_cast<std::size_t>(duration_s * 50.0 * 8.0));
  RunLoop loop(options_for(cfg, dev), *dev.loop_clock, *dev.drdy, *dev.imu, estimator);
  use_protocols(loop, cfg);
  loop.set_sink(&sink);
  // Both observers: the flag tap (the loop takes one observer: chain them).
  AngleError err_after(*dev.sim, score_from_ns, cfg.mount);
  struct Both final : SampleObserver {
    SampleObserver* a;
    SampleObserver* b;
    Both(SampleObserver* x, SampleObserver* y) : a(x), b(y) {}
    void on_sample(const core::ConditionedSample& s, const core::Output& o) noexcept override {
      a->on_sample(s, o);
      b->on_sample(s, o);
    }
  } both(&tap, &err_after);
  loop.set_observer(&both);
  LoopSignals sig;
  loop.run(sig);
  r.stats = loop.stats();
  r.health = dev.imu->health();
  r.samples = tap.samples;
  r.messages = std::move(sink.messages);
  r.rms_after_deg = err_after.rms_deg();
  return r;
}
constexpr std::int64_t kS = 1'000'000'000;
double sec(std::int64_t ns) { return static_cast<double>(ns) * 1e-9; }
}  // namespace

class FrozenSensorRun : public ::testing::TestWithParam<core::EstimatorKind> {};

TEST_P(FrozenSensorRun, StuckAtIsSeenWithinHalfASecondNothingValidIsSentTheChipIsResetAndTheOutputsComeBack) {
  const FrozenRun r = run_frozen("stuck-at:2", 8.0, 4 * kS, GetParam());
  ASSERT_FALSE(r.samples.empty());
  const LoopStats& s = r.stats;
  EXPECT_TRUE(s.duration_reached) << s.failure;
  // seen: the first sample flagged frozen within 0.5 s of the freeze (t = 2 s)
  std::int64_t t_frozen = -1, t_back = -1;
  core::Vec3f bias_before{}, bias_back{};
  for (const FrozenSample& x : r.samples) {
    if (x.t_ns < 2 * kS) bias_before = x.bias;
    if (t_frozen < 0 && (x.flags & core::kFlagSensorFrozen) != 0) t_frozen = x.t_ns;
    if (t_frozen >= 0 && t_back < 0 && core::attitude_valid(x.flags)) {
      t_back = x.t_ns;
      bias_back = x.bias;
    }
  }
  ASSERT_GE(t_frozen, 2 * kS);
  EXPECT_LE(t_frozen, 2 * kS + kS / 2)
      << "frozen flag " << sec(t_frozen - 2 * kS) * 1e3 << " ms after the freeze";
  ASSERT_GT(t_back, t_frozen) << "the outputs never came back";
  EXPECT_LT(t_back - t_frozen, kS) << "valid again " << sec(t_back - t_frozen) * 1e3
                                   << " ms after the detection";
  // counted: one episode, one reset tried (and done by the driver), data moved again once
  EXPECT_EQ(s.frozen_episodes, 1u);
  EXPECT_EQ(s.frozen_resets, 1u);
  EXPECT_EQ(r.health.resets, 1u);
  EXPECT_EQ(s.reconfigured, 1u);
  EXPECT_EQ(s.frozen_resumes, 1u);
  EXPECT_GT(s.frozen_samples, 0u);
  // the bias was not driven: within 0.1 deg/s of its value before the freeze when the outputs come
  // back (today the frozen gyro drives it to the 2 deg/s limit)
  for (std::size_t k = 0; k < 3; ++k)
    EXPECT_NEAR(bias_back[k] * 57.29578f, bias_before[k] * 57.29578f, 0.1f) << "axis " << k;
  // the outputs: nothing that carries an attitude or a heading while it is not valid
  int att_before = 0, att_after = 0, nmea_after = 0, critical = 0, frozen_text = 0;
  for (const TaggedMessage& m : r.messages) {
    const bool att = m.mavlink(30) || m.mavlink(31);
    if (m.nmea()) {
      EXPECT_TRUE(core::attitude_valid(m.at.flags)) << "NMEA sent at t " << sec(m.at.t_ns);
    }
    if (att || m.nmea_heading()) {
      EXPECT_TRUE(core::heading_valid(m.at.flags))
          << (att ? "ATTITUDE" : "NMEA") << " sent at t " << sec(m.at.t_ns) << " s with est flags 0x"
          << std::hex << m.at.flags;
      EXPECT_FALSE(m.at.t_ns >= t_frozen && m.at.t_ns < t_back) << "sent while frozen, t " << sec(m.at.t_ns);
    }
    if (att && m.at.t_ns < 2 * kS) ++att_before;
    if (att && m.at.t_ns >= t_back) ++att_after;
    if (m.nmea() && m.at.t_ns >= t_back) ++nmea_after;
    if (m.mavlink(0) && m.bytes.size() > 17 && m.bytes[10 + 7] == mavlink::kMavStateCritical) {
      ++critical;
      EXPECT_GE(m.at.t_ns, t_frozen);
      EXPECT_LT(m.at.t_ns, t_back);
    }
    if (m.text() && m.at.t_ns >= t_frozen && m.at.t_ns < t_back) {
      // the line is kept and says so: est= with the sensor_frozen bit
      const std::string line(m.bytes.begin(), m.bytes.end());
      const std::size_t e = line.find(" est=0x");
      ASSERT_NE(e, std::string::npos) << line;
      const unsigned long est = std::stoul(line.substr(e + 7), nullptr, 16);
      EXPECT_NE(est & core::kFlagSensorFrozen, 0u) << line;
      ++frozen_text;
    }
  }
  EXPECT_GT(att_before, 0);
  EXPECT_GT(att_after, 0) << "ATTITUDE back after the recovery";
  EXPECT_GT(nmea_after, 0) << "NMEA heading back after the recovery";
  EXPECT_GE(critical, 1) << "HEARTBEAT MAV_STATE_CRITICAL while frozen";
  EXPECT_GT(frozen_text, 0);
  // back on the truth after the recovery (4.5-5 deg RMS without a fault)
  EXPECT_LT(r.rms_after_deg, 8.0);
}

TEST_P(FrozenSensorRun, StuckFromTheStartNeverReportsAValidAttitudeAfterTheDetectionAndResetsBackOff) {
  const FrozenRun r = run_frozen("stuck-data", 20.0, 0, GetParam());
  EXPECT_TRUE(r.stats.duration_reached) << r.stats.failure;
  for (const TaggedMessage& m : r.messages)
    if (m.at.t_ns > kS / 4 && (m.mavlink(30) || m.mavlink(31) || m.nmea())) {
      ADD_FAILURE() << "an attitude or heading sent at t " << sec(m.at.t_ns) << " s from a frozen chip";
      break;
    }
  // a reset does not help (stuck-data is not cleared by one): retried 1, 2, 4, 8 s apart
  EXPECT_GE(r.stats.frozen_resets, 3u);
  EXPECT_LE(r.stats.frozen_resets, 6u);
  EXPECT_EQ(r.health.resets, r.stats.frozen_resets);
}

TEST_P(FrozenSensorRun, NoHeadingIsSentBeforeTheMagnetometerHasSetOne) {
  const FrozenRun r = run_frozen("", 1.0, 0, GetParam());
  ASSERT_FALSE(r.samples.empty());
  // the first sample has no magnetometer value: no heading (robust: kFlagNoHeading with roll and
  // pitch valid; the EKF's TRIAD needs the field: initialising)
  EXPECT_FALSE(core::heading_valid(r.samples.front().flags)) << std::hex << r.samples.front().flags;
  if (GetParam() == core::EstimatorKind::Robust) {
    EXPECT_NE(r.samples.front().flags & core::kFlagNoHeading, 0u);
  }
  int nmea = 0;
  for (const TaggedMessage& m : r.messages) {
    if (m.nmea_heading() || m.mavlink(30) || m.mavlink(31)) {
      EXPECT_EQ(m.at.flags & core::kFlagNoHeading, 0u)
          << "sent at t " << sec(m.at.t_ns) << " s before a heading";
      ++nmea;
    }
    if (m.nmea()) {
      // $PTNTHTM with the field: never dip 0.0 and |B| 0.0 (no field measured yet)
      const std::string sentence(m.bytes.begin(), m.bytes.end());
      EXPECT_EQ(sentence.find(",0.0,0.0*"), std::string::npos) << sentence;
    }
  }
  EXPECT_GT(nmea, 0);
}

INSTANTIATE_TEST_SUITE_P(Estimators, FrozenSensorRun,
                         ::testing::Values(core::EstimatorKind::Robust, core::EstimatorKind::EkfComp),
                         [](const ::testing::TestParamInfo<core::EstimatorKind>& i) {
                           return i.param == core::EstimatorKind::Robust ? std::string("robust")
                                                                         : std::string("ekf_comp");
                         });
