// The whole path in-process: simulated MPU-9250 (synthetic motion, SPI and I2C) -> driver ->
// RunLoop -> encoders + recorders. No heap inside the loop for a long run; data-ready faults
// injected in the simulated chip are counted exactly.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "ahrs/drivers/sim_mpu9250.hpp"
#include "ahrs/firmware/run/devices.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/tools/replay_csv.hpp"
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

LoopOptions options_for(const RunConfig& cfg, const DeviceStack& dev) {
  LoopOptions lo;
  lo.protocols = cfg.protocols;
  lo.output_period_ns = static_cast<std::int64_t>(1e9 / cfg.output_rate_hz);
  lo.nominal_period_ns = static_cast<std::int64_t>(1e9 / dev.sample_rate_hz);
  lo.duration_ns = static_cast<std::int64_t>(cfg.duration_s * 1e9);
  return lo;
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
  firmware::tools::EstimateCsvWriter est;
  firmware::tools::ReplayCsvWriter rec;
  std::string err;
  ASSERT_TRUE(est.open(est_path, err)) << err;
  ASSERT_TRUE(rec.open(rec_path, false, err)) << err;
  ASSERT_TRUE(est.header());
  ASSERT_TRUE(rec.header());
  core::AttitudeEstimator estimator(cfg.estimator);
  CountingSink sink;
  LoopOptions lo = options_for(cfg, dev);
  lo.latency = true;
  RunLoop loop(lo, *dev.loop_clock, *dev.drdy, *dev.imu, estimator);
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
  cfg.protocols = {false, false, true};
  cfg.duration_s = 10.0;
  cfg.inject = "drdy-miss:10,drdy-late:7";
  DeviceStack dev;
  ASSERT_EQ(open_device(cfg, dev), "");
  ASSERT_NE(dev.sim_drdy, nullptr);
  core::AttitudeEstimator estimator(cfg.estimator);
  LoopOptions lo = options_for(cfg, dev);
  RunLoop loop(lo, *dev.loop_clock, *dev.drdy, *dev.imu, estimator);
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
