// What real boards taught PX4, ArduPilot and the kernel (issue #27), each against the simulated
// chip's model of it (docs/driver.md): the AK8963 recovered alone, its slow soft reset, the aux
// bus hung by a reset mid-transfer, SPI read clock above the trace limit, FIFO frames corrupt
// beyond a queue depth, an MPU-6500 sold as MPU-9250.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>

#include "rig.hpp"

namespace ahrs::drivers {
namespace {
namespace m = mpu9250;
using hal::Status;
using test::Path;
using test::Rig;
using test::warm_up;

// The AK8963 loses its supply at 2 s and gets it back at 6 s: the IMU never stops (every cycle
// delivers a sample: no gap at all), the samples say 6-axis meanwhile, the chip is never reset.
TEST(Board, DeadMagnetometerIsRecoveredAloneWhileTheImuStreams) {
  for (Path p : {Path::SpiMaster, Path::I2cMaster, Path::I2cBypass}) {
    SCOPED_TRACE(test::path_name(p));
    Mpu9250Config cfg;
    SyntheticMotionParams sp;
    sp.duration_s = 30.0;
    Rig r(p, cfg, sp);
    ASSERT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
    warm_up(r, 400);
    r.sim.inject_mag_power(false);
    const auto tol = test::tolerance(cfg, r.sim.config());
    int invalid = 0, fresh_after = 0;
    for (int i = 0; i < 3000; ++i) {  // 15 s at 200 Hz
      if (i == 800) r.sim.inject_mag_power(true);
      ImuSample s;
      ASSERT_EQ(r.step(s), Status::Ok) << "cycle " << i << ": " << r.drv.last_error().message;
      EXPECT_NEAR(s.gyr_rads[1], r.sim.current().gyr_rads[1], tol.gyr_rads);
      EXPECT_NEAR(s.acc_ms2[2], r.sim.current().acc_ms2[2], tol.acc_ms2);
      EXPECT_FALSE(s.flags & kSampleReconfigured);
      if (s.flags & kSampleMagInvalid) ++invalid;
      if (i > 800 && (s.flags & kSampleMagFresh)) ++fresh_after;
    }
    EXPECT_GT(invalid, 100) << "no 6-axis samples while the magnetometer was dead";
    EXPECT_GT(fresh_after, 500) << "the magnetometer did not come back: " << r.drv.last_error().message
                                << " state " << static_cast<int>(r.drv.magnetometer().state());
    EXPECT_EQ(r.drv.health().resets, 0u);
    EXPECT_GE(r.drv.health().mag_resets, 2u);
    EXPECT_FALSE(r.drv.mag_suspended());
  }
}

// The AK8963 answers only 50 ms after its soft reset (sim ak_reset_time_ns): WIA is read again
// until it does. Beyond the 1 s deadline start() fails and says why.
TEST(Board, SlowAk8963SoftResetIsWaitedFor) {
  for (Path p : {Path::SpiMaster, Path::I2cBypass}) {
    SCOPED_TRACE(test::path_name(p));
    SimConfig sc;
    sc.ak_reset_time_ns = 50'000'000;
    Rig r(p, {}, {}, sc);
    ASSERT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
    EXPECT_GE(r.drv.magnetometer().wia_retries(), 4u);
    warm_up(r, 100);
    SimConfig slow;
    slow.ak_reset_time_ns = 1'500'000'000;
    Rig q(p, {}, {}, slow);
    EXPECT_NE(q.drv.start(), Status::Ok);
    EXPECT_NE(std::strstr(q.drv.last_error().message, "acknowledge"), nullptr) << q.drv.last_error().message;
  }
}

// The simulated chip: H_RESET while the internal master runs leaves the AK8963 holding the aux
// bus (reference §6.1); I2C_MST_RST with the master idle frees it.
TEST(Board, SimulatedAuxBusHangsWhenAResetCutsATransfer) {
  Rig r(Path::SpiMaster);
  ASSERT_EQ(r.drv.start(), Status::Ok);
  warm_up(r, 20);
  ASSERT_EQ(r.bus.write(m::addr(m::Register::PWR_MGMT_1), m::PWR_MGMT_1::H_RESET), Status::Ok);
  EXPECT_TRUE(r.sim.aux_hung());
  EXPECT_EQ(r.sim.counters().aux_hangs, 1u);
  r.clock.set(r.clock.now_ns() + 200'000'000);
  ASSERT_EQ(r.bus.write(m::addr(m::Register::USER_CTRL), m::USER_CTRL::I2C_MST_RST), Status::Ok);
  EXPECT_FALSE(r.sim.aux_hung());
}

// The driver's own reset (here asked for, as the loop does for frozen data) stops the master and
// waits before H_RESET: the magnetometer comes back with the IMU.
TEST(Board, DriverResetLeavesTheAuxBusUsable) {
  for (bool fifo : {false, true}) {
    SCOPED_TRACE(fifo ? "fifo" : "registers");
    Mpu9250Config cfg;
    cfg.fifo = fifo;
    Rig r(Path::SpiMaster, cfg);
    ASSERT_EQ(r.drv.start(), Status::Ok);
    warm_up(r, 50);
    ASSERT_TRUE(r.drv.request_reset("test"));
    int fresh = 0;
    for (int i = 0; i < 400; ++i) {
      ImuSample s;
      if (r.step(s) == Status::Ok && (s.flags & kSampleMagFresh)) ++fresh;
    }
    EXPECT_EQ(r.sim.counters().aux_hangs, 0u);
    EXPECT_GT(fresh, 100) << r.drv.last_error().message;
    EXPECT_FALSE(r.drv.mag_suspended());
  }
}

struct SpiRun {
  std::uint32_t corrupted = 0;  // by the simulated trace
  std::uint32_t caught = 0;     // by the driver
  int delivered = 0;
};

// 60 s at 200 Hz over a trace good for 12 MHz, read at `hz`. Every delivered sample must be the
// truth within quantisation.
SpiRun spi_run(std::uint32_t hz, bool fifo) {
  Mpu9250Config cfg;
  cfg.fifo = fifo;
  SyntheticMotionParams sp;
  sp.duration_s = 61.0;
  SimConfig sc;
  sc.spi_max_hz = 12'000'000;
  sc.host_spi_read_hz = hz;
  Rig r(Path::SpiMaster, cfg, sp, sc);
  EXPECT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
  const auto tol = test::tolerance(cfg, r.sim.config());
  SpiRun out;
  for (int i = 0; i < 12000; ++i) {
    ImuSample s;
    if (r.step(s) != Status::Ok) continue;
    ++out.delivered;
    if (fifo) {
      EXPECT_LT(std::fabs(std::hypot(s.acc_ms2[0], s.acc_ms2[1], s.acc_ms2[2]) - 9.81f), 6.0f)
          << "sample " << i;
      EXPECT_NEAR(s.temp_degC, r.sim.config().temperature_degC, 0.01f) << "sample " << i;
      continue;
    }
    for (std::size_t k = 0; k < 3; ++k) {
      EXPECT_NEAR(s.gyr_rads[k], r.sim.current().gyr_rads[k], tol.gyr_rads) << "sample " << i;
      EXPECT_NEAR(s.acc_ms2[k], r.sim.current().acc_ms2[k], tol.acc_ms2) << "sample " << i;
      if (s.flags & kSampleMagFresh) {
        EXPECT_NEAR(s.mag_uT[k], r.sim.last_mag_truth_uT()[k], tol.mag_uT) << "sample " << i;
      }
    }
  }
  out.corrupted = r.sim.counters().spi_corrupted_reads;
  out.caught = r.drv.health().corrupt_reads;
  return out;
}

TEST(Board, SpiReadClockWithinTheTraceLimitReadsNoCorruptSample) {
  for (bool fifo : {false, true}) {
    const SpiRun a = spi_run(10'000'000, fifo);
    EXPECT_EQ(a.corrupted, 0u);
    EXPECT_EQ(a.caught, 0u);
    EXPECT_GE(a.delivered, 11990);
  }
}

TEST(Board, SpiReadClockAboveTheTraceLimitIsCaughtNotDelivered) {
  for (bool fifo : {false, true}) {
    SCOPED_TRACE(fifo ? "fifo" : "registers");
    const SpiRun b = spi_run(20'000'000, fifo);
    EXPECT_GT(b.corrupted, 100u);
    // Slips in FIFO_COUNT reads are caught as misaligned counts (FIFO reset), not counted here.
    EXPECT_GT(b.caught, b.corrupted / 3) << "most timing slips reach ST2 (the last byte)";
    EXPECT_LE(b.caught, b.corrupted);
  }
}

// More than 8 frames queued: the chip writes frames shifted by a byte. The driver's frame checks
// (temperature vs TEMP_OUT, ST2) find them, reset the FIFO and count them.
TEST(Board, FifoFramesCorruptBeyondAQueueDepthAreCaught) {
  Mpu9250Config cfg;
  cfg.fifo = true;
  SimConfig sc;
  sc.fifo_corrupt_above_frames = 8;
  Rig r(Path::SpiMaster, cfg, {}, sc);
  ASSERT_EQ(r.drv.start(), Status::Ok);
  warm_up(r, 20);
  for (int round = 0; round < 5; ++round) {
    for (int i = 0; i < 15; ++i) {  // the loop stalls for 75 ms: 15 frames queue up
      std::int64_t t = 0;
      ASSERT_EQ(r.sim.advance(t), Status::Ok);
      r.clock.set(t);
    }
    for (int i = 0; i < 40; ++i) {
      ImuSample s;
      const Status st = r.step(s);
      if (st != Status::Ok) continue;
      EXPECT_NEAR(s.temp_degC, r.sim.config().temperature_degC, 0.01f);
      EXPECT_LT(std::fabs(std::hypot(s.acc_ms2[0], s.acc_ms2[1], s.acc_ms2[2]) - 9.81f), 6.0f);
      while (r.drv.backlog() > 0) {
        if (r.drv.read(r.clock.now_ns(), s) != Status::Ok) continue;
        EXPECT_NEAR(s.temp_degC, r.sim.config().temperature_degC, 0.01f);
      }
    }
  }
  EXPECT_GT(r.sim.counters().fifo_corrupt_frames, 0u);
  EXPECT_GE(r.drv.health().corrupt_reads, 5u);
  EXPECT_EQ(r.drv.health().corrupt_reads, r.drv.health().fifo_misaligned);
}

// WHO_AM_I 0x70: an MPU-6500 (no AK8963) runs as accelerometer + gyro, every sample 6-axis.
TEST(Board, Mpu6500RunsSixAxis) {
  for (Path p : {Path::SpiMaster, Path::I2cMaster}) {
    SCOPED_TRACE(test::path_name(p));
    SimConfig sc;
    sc.who_am_i = m::kWhoAmIMpu6500;
    Rig r(p, {}, {}, sc);
    ASSERT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
    EXPECT_TRUE(r.drv.six_axis());
    EXPECT_FALSE(r.drv.mag_suspended());
    EXPECT_FALSE(r.sim.peek(m::Register::USER_CTRL) & m::USER_CTRL::I2C_MST_EN);
    const auto tol = test::tolerance({}, r.sim.config());
    for (int i = 0; i < 400; ++i) {
      ImuSample s;
      ASSERT_EQ(r.step(s), Status::Ok);
      EXPECT_TRUE(s.flags & kSampleMagInvalid);
      EXPECT_FALSE(s.flags & kSampleMagFresh);
      EXPECT_NEAR(s.gyr_rads[2], r.sim.current().gyr_rads[2], tol.gyr_rads);
    }
    EXPECT_EQ(r.drv.health().mag_resets, 0u);
  }
}

}  // namespace
}  // namespace ahrs::drivers
