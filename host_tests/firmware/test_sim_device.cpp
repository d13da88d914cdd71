// The simulated device's pieces on their own: the --inject parser (accepted and rejected lists,
// with the messages), the SMPLRT_DIV choice for a rate, and the production adapter carrying no
// simulation (no source time, never finished).
#include <gtest/gtest.h>

#include <string>
#include <utility>

#include "ahrs/firmware/run/devices.hpp"
#include "ahrs/firmware/run/sim_device.hpp"

using namespace ahrs;
using namespace ahrs::firmware::run;

namespace {
const char* const kUsage =
    "expected drdy-miss:N, drdy-late:N, fail-every:N, stuck-data, stuck-at:SECONDS, mag-overflow, "
    "reset-at:SECONDS, dead-at:SECONDS, mag-dead-at:SECONDS, mag-back-at:SECONDS or "
    "pause-at:SECONDS:DURATION";
}

TEST(InjectSpec, EmptyListInjectsNothing) {
  FaultSpec f;
  EXPECT_EQ(parse_fault_spec("", 200.0, f), "");
  EXPECT_EQ(f.drdy.miss_every_nth, 0u);
  EXPECT_EQ(f.drdy.late_every_nth, 0u);
  EXPECT_EQ(f.chip.fail_every_nth, 0u);
  EXPECT_FALSE(f.chip.stuck_data);
  EXPECT_FALSE(f.chip.mag_overflow);
  EXPECT_EQ(f.schedule.n_resets, 0u);
  EXPECT_EQ(f.schedule.dead_tick, 0u);
}

TEST(InjectSpec, AcceptedItemsFillTheirFields) {
  FaultSpec f;
  ASSERT_EQ(parse_fault_spec("drdy-miss:10,drdy-late:7,fail-every:50,stuck-data,mag-overflow", 200.0, f), "");
  EXPECT_EQ(f.drdy.miss_every_nth, 10u);
  EXPECT_EQ(f.drdy.late_every_nth, 7u);
  EXPECT_EQ(f.chip.fail_every_nth, 50u);
  EXPECT_TRUE(f.chip.stuck_data);
  EXPECT_TRUE(f.chip.mag_overflow);
}

TEST(InjectSpec, ResetAndDeadTimesBecomeSampleTicks) {
  FaultSpec f;
  ASSERT_EQ(parse_fault_spec("reset-at:2,reset-at:4.5,dead-at:9", 200.0, f), "");
  ASSERT_EQ(f.schedule.n_resets, 2u);
  EXPECT_EQ(f.schedule.reset_ticks[0], 401u);  // tick 1 = t 0
  EXPECT_EQ(f.schedule.reset_ticks[1], 901u);
  EXPECT_EQ(f.schedule.dead_tick, 1801u);
  FaultSpec g;
  ASSERT_EQ(parse_fault_spec("reset-at:1", 100.0, g), "");
  EXPECT_EQ(g.schedule.reset_ticks[0], 101u);
}

TEST(InjectSpec, PauseTimesBecomeSampleTicksAndDurationsNanoseconds) {
  FaultSpec f;
  ASSERT_EQ(parse_fault_spec("pause-at:5:3,pause-at:12.5:0.25", 200.0, f), "");
  ASSERT_EQ(f.pauses.n, 2u);
  EXPECT_EQ(f.pauses.ticks[0], 1001u);  // tick 1 = t 0, as reset-at
  EXPECT_EQ(f.pauses.duration_ns[0], 3'000'000'000);
  EXPECT_EQ(f.pauses.ticks[1], 2501u);
  EXPECT_EQ(f.pauses.duration_ns[1], 250'000'000);
  EXPECT_EQ(f.pauses.next, 0u);
  EXPECT_EQ(f.schedule.n_resets, 0u);  // nothing else
  EXPECT_EQ(f.schedule.dead_tick, 0u);
}

TEST(InjectSpec, RejectedPausesSayWhy) {
  const std::string form =
      ": expected pause-at:SECONDS:DURATION (the loop stalls for DURATION seconds after the "
      "sample at SECONDS; both numbers > 0, DURATION at most 3600)";
  struct Case {
    const char* spec;
    std::string message;
  };
  const Case cases[] = {
      {"pause-at", std::string("--inject pause-at") + form},
      {"pause-at:5", std::string("--inject pause-at:5") + form},
      {"pause-at:5:", std::string("--inject pause-at:5:") + form},
      {"pause-at::3", std::string("--inject pause-at::3") + form},
      {"pause-at:5:3s", std::string("--inject pause-at:5:3s") + form},
      {"pause-at:5:3:1", std::string("--inject pause-at:5:3:1") + form},
      {"pause-at:5:nan", std::string("--inject pause-at:5:nan") + form},
      {"pause-at:0:3", "--inject pause-at:0:3: SECONDS must be a number > 0 (and below 1e6)"},
      {"pause-at:-1:3", "--inject pause-at:-1:3: SECONDS must be a number > 0 (and below 1e6)"},
      {"pause-at:5:0", "--inject pause-at:5:0: DURATION must be a number > 0 and at most 3600 [s]"},
      {"pause-at:5:-2", "--inject pause-at:5:-2: DURATION must be a number > 0 and at most 3600 [s]"},
      {"pause-at:5:4000", "--inject pause-at:5:4000: DURATION must be a number > 0 and at most 3600 [s]"},
      {"pause-at:5:1,pause-at:2:1", "--inject pause-at:2:1: pause-at times must increase"},
      {"pause-at:1:1,pause-at:2:1,pause-at:3:1,pause-at:4:1,pause-at:5:1,pause-at:6:1,pause-at:7:1,pause-at:"
       "8:1,"
       "pause-at:9:1",
       "--inject pause-at:9:1: at most 8 pause-at faults"},
  };
  for (const Case& c : cases) {
    FaultSpec f;
    EXPECT_EQ(parse_fault_spec(c.spec, 200.0, f), c.message) << c.spec;
  }
}

TEST(InjectSpec, StuckAtTimesBecomeSampleTicksAndStuckDataStaysFromTheStart) {
  FaultSpec f;
  ASSERT_EQ(parse_fault_spec("stuck-at:2,reset-at:3,stuck-at:7.5", 200.0, f), "");
  ASSERT_EQ(f.schedule.n_stuck, 2u);
  EXPECT_EQ(f.schedule.stuck_ticks[0], 401u);  // tick 1 = t 0
  EXPECT_EQ(f.schedule.stuck_ticks[1], 1501u);
  EXPECT_EQ(f.schedule.n_resets, 1u);
  EXPECT_FALSE(f.chip.stuck_data) << "stuck-at does not freeze from the start";
  EXPECT_FALSE(f.chip.stuck_until_reset) << "set by the schedule when the chip reaches the tick";
  FaultSpec g;
  EXPECT_EQ(parse_fault_spec("stuck-at:3,stuck-at:2", 200.0, g),
            "--inject stuck-at:2: stuck-at times must increase");
  FaultSpec h;
  std::string nine;
  for (int i = 1; i <= 9; ++i) nine += (i > 1 ? ",stuck-at:" : "stuck-at:") + std::to_string(i);
  EXPECT_EQ(parse_fault_spec(nine, 200.0, h), "--inject stuck-at:9: at most 8 stuck-at faults");
}

TEST(InjectSpec, RejectedItemsSayWhy) {
  struct Case {
    const char* spec;
    std::string message;
  };
  const Case cases[] = {
      {"drdy-miss:0", "--inject drdy-miss:0: N must be a positive integer"},
      {"drdy-late:-3", "--inject drdy-late:-3: N must be a positive integer"},
      {"fail-every:x", "--inject fail-every:x: N must be a positive integer"},
      {"drdy-miss", std::string("--inject 'drdy-miss': ") + kUsage},
      {"stuck-data:2", std::string("--inject 'stuck-data:2': ") + kUsage},
      {"bogus", std::string("--inject 'bogus': ") + kUsage},
      {"drdy-miss:3,,", std::string("--inject '': ") + kUsage},
      {"reset-at", "--inject reset-at: SECONDS must be a number > 0"},
      {"stuck-at", "--inject stuck-at: SECONDS must be a number > 0"},
      {"stuck-at:0", "--inject stuck-at:0: SECONDS must be a number > 0"},
      {"stuck-at:2x", "--inject stuck-at:2x: SECONDS must be a number > 0"},
      {"reset-at:0", "--inject reset-at:0: SECONDS must be a number > 0"},
      {"dead-at:-1", "--inject dead-at:-1: SECONDS must be a number > 0"},
      {"reset-at:2s", "--inject reset-at:2s: SECONDS must be a number > 0"},
      {"reset-at:1e7", "--inject reset-at:1e7: SECONDS must be a number > 0"},
      {"reset-at:4,reset-at:2", "--inject reset-at:2: reset-at times must increase"},
      {"reset-at:1,reset-at:2,reset-at:3,reset-at:4,reset-at:5,reset-at:6,reset-at:7,reset-at:8,reset-at:9",
       "--inject reset-at:9: at most 8 reset-at faults"},
  };
  for (const Case& c : cases) {
    FaultSpec f;
    EXPECT_EQ(parse_fault_spec(c.spec, 200.0, f), c.message) << c.spec;
  }
}

TEST(InjectSpec, DataReadyFaultsNeedTheSimulatedDataReady) {
  RunConfig cfg;
  ASSERT_EQ(parse_device("sim-spi:synthetic", cfg.device), "");
  cfg.drdy.kind = DrdyKind::Timer;
  cfg.drdy.timer_rate_hz = 200.0;
  cfg.inject = "drdy-late:5";
  DeviceStack dev;
  EXPECT_EQ(open_device(cfg, dev),
            "--inject drdy-*: needs the simulated chip's own data-ready (--drdy auto)");
  RunConfig real;
  ASSERT_EQ(parse_device("i2c:/dev/i2c-1:0x68", real.device), "");
  real.inject = "stuck-data";
  DeviceStack dev2;
  EXPECT_EQ(open_device(real, dev2), "--inject works on simulated devices only");
}

TEST(DeviceSampleRate, DividerFromTheDriverHelperAndTheSameMessages) {
  drivers::Mpu9250Config mc;
  EXPECT_EQ(set_sample_rate(200.0, true, mc), "");
  EXPECT_EQ(mc.smplrt_div, 4u);
  EXPECT_EQ(set_sample_rate(1000.0, true, mc), "");
  EXPECT_EQ(mc.smplrt_div, 0u);
  EXPECT_EQ(set_sample_rate(1000.0 / 256.0, true, mc), "");
  EXPECT_EQ(mc.smplrt_div, 255u);
  EXPECT_EQ(set_sample_rate(190.0, true, mc),
            "sample rate 190 Hz is not 1000/(1+N) Hz for an integer N (nearest: 200 Hz with SMPLRT_DIV 4)");
  EXPECT_EQ(set_sample_rate(3.0, true, mc), "sample rate 3 Hz is below the chip's 1000/256 Hz");
  EXPECT_EQ(set_sample_rate(3.0, false, mc), "sample rate 3 Hz is below the chip's 1000/256 Hz");
  // A recording keeps its rate: the nearest divider, no error.
  EXPECT_EQ(set_sample_rate(190.0, false, mc), "");
  EXPECT_EQ(mc.smplrt_div, 4u);
}

TEST(DeviceChipConfig, RangesAndFilterFromTheRunConfig) {
  namespace m = drivers::mpu9250;
  RunConfig cfg;
  cfg.gyro_range_dps = 500;
  cfg.accel_range_g = 4;
  cfg.dlpf_hz = 20;
  const drivers::Mpu9250Config mc = chip_config(cfg);
  EXPECT_EQ(mc.gyro_range, m::GyroRange::Dps500);
  EXPECT_EQ(mc.accel_range, m::AccelRange::G4);
  EXPECT_EQ(mc.gyro_dlpf, m::GyroDlpf::Bw20Hz);
  EXPECT_EQ(mc.accel_dlpf, m::AccelDlpf::Bw21_2Hz);
}

TEST(DeviceSources, TheSimulatedSourceWrapsTheProductionAdapter) {
  RunConfig cfg;
  ASSERT_EQ(parse_device("sim-i2c:synthetic", cfg.device), "");
  cfg.duration_s = 1.0;
  DeviceStack dev;
  ASSERT_EQ(open_device(cfg, dev), "");
  ASSERT_NE(dev.sim, nullptr);
  ASSERT_NE(dev.sim_drdy, nullptr);
  EXPECT_EQ(dev.drdy, static_cast<hal::DataReady*>(dev.sim_drdy));
  EXPECT_NE(dynamic_cast<SimImuSource*>(dev.imu), nullptr);
  EXPECT_EQ(dev.sample_rate_hz, 200.0);
}

TEST(SensorSample, TheDriversSaturationFlagsMarkTheSampleInvalid) {
  drivers::ImuSample s;
  s.flags = drivers::kSampleMagFresh;
  core::SensorSample c = sensor_sample(s);
  EXPECT_TRUE(c.gyr_valid);
  EXPECT_TRUE(c.acc_valid);
  s.flags = drivers::kSampleMagFresh | drivers::kSampleGyrSaturated;
  c = sensor_sample(s);
  EXPECT_FALSE(c.gyr_valid);
  EXPECT_TRUE(c.acc_valid);
  s.flags = drivers::kSampleMagStale | drivers::kSampleAccSaturated;
  c = sensor_sample(s);
  EXPECT_TRUE(c.gyr_valid);
  EXPECT_FALSE(c.acc_valid);
}

// --sim-hard-iron-at START:END (issue 23): the hard iron switched on and off in time (the synthetic
// motion's magnet on the board); without it the hard iron is there all the time.
TEST(SimErrors, HardIronScheduleIsParsedAndNeedsTheOffset) {
  SimErrorArgs a;
  SimSensorErrors e;
  a.hard_iron = "3,-3,3";
  ASSERT_EQ(parse_sim_errors(a, e), "");
  EXPECT_FALSE(e.hard_iron_scheduled);
  EXPECT_EQ(e.hard_iron_uT[1], -3.0);
  a.hard_iron_at = "40:100";
  ASSERT_EQ(parse_sim_errors(a, e), "");
  EXPECT_TRUE(e.hard_iron_scheduled);
  EXPECT_EQ(e.hard_iron_on_s, 40.0);
  EXPECT_EQ(e.hard_iron_off_s, 100.0);
  EXPECT_TRUE(e.any);
  const std::pair<const char*, const char*> bad[] = {
      {"40", "expected START:END in seconds"},   {"40:", "expected START:END in seconds"},
      {"a:10", "expected START:END in seconds"}, {"10:10", "expected 0 <= START < END"},
      {"-1:10", "expected 0 <= START < END"},    {"40:100x", "expected START:END in seconds"},
  };
  for (const auto& [text, why] : bad) {
    a.hard_iron_at = text;
    const std::string err = parse_sim_errors(a, e);
    EXPECT_NE(err.find(std::string("--sim-hard-iron-at '") + text + "': " + why), std::string::npos) << err;
  }
  SimErrorArgs no_offset;
  no_offset.hard_iron_at = "40:100";
  EXPECT_NE(parse_sim_errors(no_offset, e).find("needs --sim-hard-iron=X,Y,Z"), std::string::npos);
}
