// Every injected fault: the exact status and counter, and recovery within a stated number of cycles.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <string>

#include "rig.hpp"

namespace ahrs::drivers {
namespace {
namespace m = mpu9250;
using hal::Status;
using m::Register;
using test::Path;
using test::Rig;
using test::warm_up;

// Cycles until the next Ok sample; the sample is returned in `s`.
int cycles_to_ok(Rig& r, ImuSample& s, int limit, int* errors = nullptr, Status* first_error = nullptr) {
  for (int i = 1; i <= limit; ++i) {
    const Status st = r.step(s);
    if (st == Status::Ok) return i;
    if (st != Status::NoData && st != Status::Timeout) {
      if (errors != nullptr) ++*errors;
      if (first_error != nullptr && *first_error == Status::Ok) *first_error = st;
    }
  }
  return -1;
}

TEST(Faults, FailingTransferOnTheBurstRegister) {
  for (Path p : {Path::I2cMaster, Path::SpiMaster}) {
    for (Status fs : {Status::BusError, Status::Nack}) {
      SCOPED_TRACE(std::string(test::path_name(p)) + " " + std::string(hal::to_string(fs)));
      Rig r(p);
      ASSERT_EQ(r.drv.start(), Status::Ok);
      warm_up(r);
      r.sim.faults().fail_register = m::addr(Register::GYRO_ZOUT_L);
      r.sim.faults().fail_status = fs;
      for (int i = 0; i < 5; ++i) {
        ImuSample s;
        EXPECT_EQ(r.step(s), fs);
      }
      EXPECT_EQ(r.drv.health().bus_errors, 5u);
      EXPECT_NE(std::strstr(r.drv.last_error().message, "INT_STATUS (0x3A)"), nullptr) << r.drv.last_error().message;
      r.sim.faults().fail_register = -1;
      ImuSample s;
      EXPECT_EQ(cycles_to_ok(r, s, 1), 1);  // recovery: the next cycle
      EXPECT_EQ(r.drv.health().resets, 0u);
    }
  }
}

TEST(Faults, EveryNthTransferFails) {
  for (Path p : {Path::I2cMaster, Path::SpiMaster, Path::I2cBypass}) {
    SCOPED_TRACE(test::path_name(p));
    Rig r(p);
    ASSERT_EQ(r.drv.start(), Status::Ok);
    warm_up(r);
    const auto base = r.sim.counters().injected_failures;
    r.sim.faults().fail_every_nth = 13;
    int ok = 0, bad = 0;
    for (int i = 0; i < 1000; ++i) {
      ImuSample s;
      const Status st = r.step(s);
      if (st == Status::Ok) ++ok;
      else if (st == Status::BusError) ++bad;
    }
    const auto injected = r.sim.counters().injected_failures - base;
    EXPECT_GT(injected, 100u);
    EXPECT_EQ(r.drv.health().bus_errors, injected);  // every failed transfer counted once
    EXPECT_EQ(ok + bad, 1000);
    EXPECT_GT(ok, 700);
    EXPECT_EQ(r.drv.health().resets, 0u);
  }
}

// A flaky bus during start-up: every configuration transfer is retried (up to 2 more times), so
// start() succeeds; every failure is counted.
TEST(Faults, StartUpSurvivesEveryNthTransferFailing) {
  for (Path p : {Path::I2cMaster, Path::SpiMaster, Path::I2cBypass}) {
    for (std::uint32_t nth : {5u, 7u, 13u}) {
      SCOPED_TRACE(std::string(test::path_name(p)) + " every " + std::to_string(nth));
      Rig r(p);
      r.sim.faults().fail_every_nth = nth;
      ASSERT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
      EXPECT_GT(r.drv.health().bus_errors, 0u);
      EXPECT_EQ(r.drv.asa(), r.sim.config().asa);
      EXPECT_EQ(r.sim.counters().ak_mode_violations, 0u);
      r.sim.faults().fail_every_nth = 0;
      warm_up(r, 20);
    }
  }
}

TEST(Faults, DeviceNotAnswering) {
  Rig r(Path::I2cMaster);
  ASSERT_EQ(r.drv.start(), Status::Ok);
  warm_up(r, 10);
  r.sim.faults().nack_all = true;
  ImuSample s;
  EXPECT_EQ(r.step(s), Status::Nack);
  EXPECT_EQ(r.drv.health().bus_errors, 1u);
  r.sim.faults().nack_all = false;
  EXPECT_EQ(cycles_to_ok(r, s, 1), 1);
}

// Recovery bound at 200 Hz, stated: a chip that resets mid-run delivers again within 130 cycles
// (650 ms): up to 100 ms of the chip's own reset, then H_RESET 100 ms + SIGNAL_PATH_RESET 100 ms
// + wake 10 ms + the AK8963 script (9 SLV4 transfers, one per cycle) and the read-back.
constexpr int kResetRecoveryCycles = 130;

TEST(Faults, ChipResetMidRunIsDetectedAndReconfigured) {
  for (Path p : {Path::I2cMaster, Path::SpiMaster, Path::I2cBypass, Path::NoMag}) {
    for (bool with_mag : {true, false}) {
      SCOPED_TRACE(std::string(test::path_name(p)) + (with_mag ? " +mag reset" : " mpu only"));
      Mpu9250Config cfg;
      Rig r(p, cfg);
      ASSERT_EQ(r.drv.start(), Status::Ok);
      warm_up(r, 100);
      r.sim.inject_power_on_reset(with_mag);
      ImuSample s;
      const int n = cycles_to_ok(r, s, 400);
      std::printf("[%s%s] chip reset -> first sample after %d cycles (bus errors %u)\n", test::path_name(p),
                  with_mag ? " +mag" : "", n, r.drv.health().bus_errors);
      ASSERT_GT(n, 0);
      EXPECT_LE(n, kResetRecoveryCycles);
      EXPECT_TRUE(s.flags & kSampleReconfigured);
      EXPECT_EQ(r.drv.health().resets, 1u);
      EXPECT_EQ(r.drv.health().bad_register, 1u);
      // Correct data again, and the magnetometer fresh again.
      const auto tol = test::tolerance(cfg, r.sim.config());
      int fresh = 0;
      for (int i = 0; i < 100; ++i) {
        ASSERT_EQ(r.step(s), Status::Ok) << r.drv.last_error().message;
        EXPECT_FALSE(s.flags & kSampleReconfigured);
        for (std::size_t k = 0; k < 3; ++k) EXPECT_NEAR(s.gyr_rads[k], r.sim.current().gyr_rads[k], tol.gyr_rads);
        fresh += (s.flags & kSampleMagFresh) != 0;
      }
      if (p != Path::NoMag) { EXPECT_GT(fresh, 40); }
      EXPECT_EQ(r.drv.health().resets, 1u);
      EXPECT_EQ(r.sim.counters().ak_mode_violations, 0u);
    }
  }
}

TEST(Faults, StuckFromTheStartIsFlaggedToo) {
  Rig r(Path::SpiMaster);
  r.sim.faults().stuck_data = true;
  ASSERT_EQ(r.drv.start(), Status::Ok);
  ImuSample s;
  ASSERT_EQ(r.step(s), Status::Ok);
  int flagged = 0;
  for (int i = 0; i < 20; ++i) {
    ASSERT_EQ(r.step(s), Status::Ok);
    flagged += (s.flags & kSampleDuplicate) != 0;
  }
  EXPECT_EQ(flagged, 20);
  EXPECT_EQ(r.drv.health().resets, 0u);
}

TEST(Faults, StuckDataIsFlaggedAsDuplicate) {
  Rig r(Path::SpiMaster);
  ASSERT_EQ(r.drv.start(), Status::Ok);
  warm_up(r);
  r.sim.faults().stuck_data = true;
  int flagged = 0;
  for (int i = 0; i < 10; ++i) {
    ImuSample s;
    ASSERT_EQ(r.step(s), Status::Ok);
    flagged += (s.flags & kSampleDuplicate) != 0;
  }
  EXPECT_EQ(flagged, 10);
  EXPECT_EQ(r.drv.health().duplicates, 10u);
  r.sim.faults().stuck_data = false;
  ImuSample s;
  ASSERT_EQ(r.step(s), Status::Ok);
  EXPECT_FALSE(s.flags & kSampleDuplicate);
  EXPECT_EQ(r.drv.health().duplicates, 10u);
}

TEST(Faults, MagOverflowNeverReachesTheOutputAsFresh) {
  for (Path p : {Path::I2cMaster, Path::SpiMaster, Path::I2cBypass}) {
    SCOPED_TRACE(test::path_name(p));
    Rig r(p);
    ASSERT_EQ(r.drv.start(), Status::Ok);
    warm_up(r);
    ImuSample s;
    std::array<float, 3> last{};
    do {
      ASSERT_EQ(r.step(s), Status::Ok);
    } while (!(s.flags & kSampleMagFresh));
    last = s.mag_uT;
    r.sim.faults().mag_overflow = true;
    int overflow_flags = 0;
    for (int i = 0; i < 200; ++i) {
      ASSERT_EQ(r.step(s), Status::Ok);
      EXPECT_FALSE(s.flags & kSampleMagFresh);
      EXPECT_TRUE(s.flags & kSampleMagStale);
      EXPECT_EQ(s.mag_uT, last);  // the last valid value is held
      overflow_flags += (s.flags & kSampleMagOverflow) != 0;
    }
    EXPECT_EQ(static_cast<std::uint32_t>(overflow_flags), r.drv.health().mag_overflows);
    EXPECT_NEAR(overflow_flags, 100, 2);  // every 100 Hz measurement of the 1 s
    EXPECT_EQ(r.drv.health().resets, 0u);  // the AK8963 is alive: no reconfiguration
    r.sim.faults().mag_overflow = false;
    int n = 0;
    do {
      ASSERT_EQ(r.step(s), Status::Ok);
      ++n;
    } while (!(s.flags & kSampleMagFresh) && n < 10);
    EXPECT_LE(n, 3);  // fresh again with the next measurement (10 ms = 2 cycles)
  }
}

TEST(Faults, MissingAndLateDataReady) {
  Rig r(Path::I2cMaster);
  ASSERT_EQ(r.drv.start(), Status::Ok);
  warm_up(r);
  r.dr.faults().miss_every_nth = 7;
  r.dr.faults().late_every_nth = 5;
  int flagged = 0, late = 0, ok = 0;
  for (int i = 0; i < 600; ++i) {
    ImuSample s;
    hal::DataReadyEvent ev;
    ASSERT_EQ(r.step(s, &ev), Status::Ok);
    ++ok;
    flagged += (s.flags & kSampleDataReadyMissed) != 0;
    late += ev.late;
  }
  EXPECT_EQ(static_cast<std::uint32_t>(flagged), r.drv.health().data_ready_missed);
  EXPECT_GT(flagged, 80);
  EXPECT_GT(late, 100);
  EXPECT_EQ(ok, 600);
}

// Issue #20: with every edge lost (drdy-miss:1) a wait used to run through the whole source and
// return Disconnected ("end of the source"); it ends after its timeout of chip time, as when the pin
// does not move, so the loop's data-ready timeout fires.
TEST(Faults, EveryDataReadyEdgeLostEndsTheWaitInATimeout) {
  Rig r(Path::I2cMaster);
  ASSERT_EQ(r.drv.start(), Status::Ok);
  warm_up(r);
  r.dr.faults().miss_every_nth = 1;
  for (int k = 0; k < 3; ++k) {
    const std::int64_t t0 = r.clock.now_ns();
    const std::uint32_t lost0 = r.dr.injected_missed();
    hal::DataReadyEvent ev;
    ASSERT_EQ(r.dr.wait(20'000'000, ev), Status::Timeout)
        << "wait " << k << ": " << r.dr.last_error().message;
    const std::int64_t waited = r.clock.now_ns() - t0;
    EXPECT_GT(waited, 20'000'000) << "wait " << k;
    EXPECT_LE(waited, 35'000'000) << "wait " << k << ": two sample periods past the timeout at most";
    EXPECT_GE(r.dr.injected_missed() - lost0, 5u) << "the edges of 20 ms at 200 Hz were lost";
    EXPECT_LE(r.dr.injected_missed() - lost0, 7u);
  }
  EXPECT_EQ(r.dr.missed_in_timeouts(), r.dr.injected_missed()) << "each lost edge is counted in the timeouts";
}

TEST(Faults, MagNackCountedThenRecovered) {
  for (Path p : {Path::SpiMaster, Path::I2cBypass}) {
    SCOPED_TRACE(test::path_name(p));
    Mpu9250Config cfg;
    Rig r(p, cfg);
    ASSERT_EQ(r.drv.start(), Status::Ok);
    warm_up(r);
    r.sim.faults().mag_nack = true;
    ImuSample s;
    for (int i = 0; i < 30; ++i) {  // 150 ms < the 200 ms silence timeout: IMU data continue
      ASSERT_EQ(r.step(s), Status::Ok);
      EXPECT_FALSE(s.flags & kSampleMagFresh);
      EXPECT_TRUE(s.flags & kSampleMagStale);
    }
    if (p == Path::SpiMaster) { EXPECT_GE(r.drv.health().mag_nacks, 1u); }  // SLV0_NACK seen by the health slot
    if (p == Path::I2cBypass) { EXPECT_GE(r.drv.health().bus_errors, 1u); }  // the bypass read NACKed
    // After the silence timeout the AK8963 alone is set up again; it does not answer, so the
    // driver streams 6-axis (kSampleMagInvalid) and retries it later. The IMU never pauses.
    const auto tol = test::tolerance(cfg, r.sim.config());
    int invalid = 0;
    for (int i = 0; i < 200; ++i) {
      ASSERT_EQ(r.step(s), Status::Ok) << "cycle " << i << ": " << r.drv.last_error().message;
      EXPECT_FALSE(s.flags & kSampleReconfigured);
      EXPECT_NEAR(s.gyr_rads[0], r.sim.current().gyr_rads[0], tol.gyr_rads);
      if (s.flags & kSampleMagInvalid) ++invalid;
    }
    EXPECT_GT(invalid, 100);
    EXPECT_TRUE(r.drv.mag_suspended());
    EXPECT_EQ(r.drv.health().resets, 0u) << "the IMU was reset for a magnetometer fault";
    EXPECT_EQ(r.drv.health().mag_resets, 1u);
    EXPECT_NE(std::strstr(r.drv.last_error().message, "acknowledge"), nullptr) << r.drv.last_error().message;
    r.sim.faults().mag_nack = false;
    // Retried after mag_retry_ns (5 s = 1000 cycles), the AK8963 alone.
    int cycles = 0, fresh = 0;
    while (cycles < 1000 + 2 * kResetRecoveryCycles && fresh == 0) {
      ++cycles;
      ASSERT_EQ(r.step(s), Status::Ok);
      if (s.flags & kSampleMagFresh) ++fresh;
    }
    EXPECT_EQ(fresh, 1) << "no fresh magnetometer sample within " << cycles << " cycles";
    EXPECT_FALSE(r.drv.mag_suspended());
    EXPECT_EQ(r.drv.health().resets, 0u);
    EXPECT_EQ(r.drv.health().mag_resets, 2u);
  }
}

TEST(Faults, FifoOverflowResetsAndRealigns) {
  for (Path p : {Path::I2cMaster, Path::SpiMaster}) {
    SCOPED_TRACE(test::path_name(p));
    Mpu9250Config cfg;
    cfg.fifo = true;
    Rig r(p, cfg);
    ASSERT_EQ(r.drv.start(), Status::Ok);
    warm_up(r);
    for (int i = 0; i < 60; ++i) {  // the loop stalls for 300 ms: the FIFO fills up
      std::int64_t t = 0;
      ASSERT_EQ(r.sim.advance(t), Status::Ok);
      r.clock.set(t);
    }
    ImuSample s;
    EXPECT_EQ(r.step(s), Status::NoData);
    EXPECT_EQ(r.drv.health().fifo_overflows, 1u);
    EXPECT_EQ(r.sim.fifo_count(), 0u);
    const Status again = r.step(s);
    ASSERT_EQ(again, Status::Ok) << "fifo " << r.sim.fifo_count() << " ovf " << r.drv.health().fifo_overflows
                                 << " mis " << r.drv.health().fifo_misaligned << " " << r.drv.last_error().message;  // realigned at the next sample
    EXPECT_TRUE(s.flags & kSampleFifoOverflow);
    const auto tol = test::tolerance(cfg, r.sim.config());
    for (int i = 0; i < 50; ++i) {
      ASSERT_EQ(r.step(s), Status::Ok) << i << " fifo " << r.sim.fifo_count() << " ovf " << r.drv.health().fifo_overflows
                                       << " mis " << r.drv.health().fifo_misaligned << " resets " << r.drv.health().resets
                                       << " " << r.drv.last_error().message;
      for (std::size_t k = 0; k < 3; ++k) EXPECT_NEAR(s.acc_ms2[k], r.sim.current().acc_ms2[k], tol.acc_ms2);
    }
    // Misalignment (a byte taken behind the driver's back) is caught by the count check.
    std::uint8_t b = 0;
    std::int64_t t = 0;
    ASSERT_EQ(r.sim.advance(t), Status::Ok);
    r.clock.set(t);
    ASSERT_EQ(r.bus.read(m::addr(Register::FIFO_R_W), std::span<std::uint8_t>(&b, 1)), Status::Ok);
    EXPECT_EQ(r.step(s), Status::NoData);
    EXPECT_EQ(r.drv.health().fifo_misaligned, 1u);
    ASSERT_EQ(r.step(s), Status::Ok);
    // A stuck overflow bit (D13) causes no false overflow: the driver uses the count.
    r.sim.faults().fifo_overflow_bit_stuck = true;
    for (int i = 0; i < 100; ++i) ASSERT_EQ(r.step(s), Status::Ok);
    EXPECT_EQ(r.drv.health().fifo_overflows, 1u);
  }
}

}  // namespace
}  // namespace ahrs::drivers
