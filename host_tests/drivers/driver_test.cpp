// The driver against the simulated chip: configuration paths, round trip, identity, self-test.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <string>

#include "rig.hpp"
#include "test_support.hpp"

namespace ahrs::drivers {
namespace {
namespace m = mpu9250;
namespace ak = ak8963;
using hal::Status;
using m::Register;
using test::Path;
using test::Rig;

constexpr Path kAllPaths[] = {Path::I2cMaster, Path::SpiMaster, Path::I2cBypass, Path::NoMag};

test::Errors run(Rig& r, int n) {
  test::Errors e;
  for (int i = 0; i < n; ++i) {
    ImuSample s;
    const Status st = r.step(s);
    if (st == Status::Disconnected) break;
    EXPECT_EQ(st, Status::Ok) << r.drv.last_error().message;
    if (st != Status::Ok) continue;
    test::accumulate(e, s, r.sim.current(), r.sim.last_mag_truth_uT());
    EXPECT_EQ(s.t_ns, r.sim.current_time_ns());
    EXPECT_NEAR(s.temp_degC, r.sim.config().temperature_degC, 0.5f / m::kTempLsbPerDegC + 1e-4f);
  }
  return e;
}

TEST(Driver, StartsOnEveryPathAndRoundTripsWithinQuantisation) {
  for (Path p : kAllPaths) {
    SCOPED_TRACE(test::path_name(p));
    Mpu9250Config cfg;
    Rig r(p, cfg);
    ASSERT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
    EXPECT_EQ(r.drv.who_am_i(), m::kWhoAmIMpu9250);
    const auto tol = test::tolerance(cfg, r.sim.config());
    const auto e = run(r, 2000);
    EXPECT_GE(e.samples, 1990);
    EXPECT_LE(e.gyr, tol.gyr_rads);
    EXPECT_LE(e.acc, tol.acc_ms2);
    if (p != Path::NoMag) {
      EXPECT_EQ(r.drv.asa(), r.sim.config().asa);
      EXPECT_LE(e.mag, tol.mag_uT);
      // The AK8963 measures at 100 Hz: about half of the 200 Hz samples are fresh.
      EXPECT_NEAR(e.fresh, e.samples / 2, 10);
    }
    EXPECT_EQ(r.sim.counters().ak_mode_violations, 0u);
    EXPECT_EQ(r.sim.counters().spi_without_i2c_if_dis, 0u);
    EXPECT_EQ(r.sim.counters().spi_fast_config_reads, 0u);
    EXPECT_EQ(r.drv.health().bus_errors, 0u);
    EXPECT_EQ(r.drv.health().bad_register, 0u);
    EXPECT_EQ(r.drv.health().resets, 0u);
    EXPECT_EQ(r.drv.health().duplicates, 0u);
    if (p == Path::SpiMaster) { EXPECT_TRUE(r.sim.peek(Register::USER_CTRL) & m::USER_CTRL::I2C_IF_DIS); }
    if (p == Path::I2cBypass) { EXPECT_TRUE(r.sim.peek(Register::INT_PIN_CFG) & m::INT_PIN_CFG::BYPASS_EN); }
  }
}

struct ConfigCase {
  m::GyroRange g;
  m::AccelRange a;
  m::GyroDlpf dlpf;
  std::uint8_t fchoice_b;
  std::uint8_t div;
  float rate_hz;
  bool latched, active_low, open_drain, any_read;
};

TEST(Driver, EachConfigurationPathReachesTheRegisters) {
  const ConfigCase cases[] = {
      {m::GyroRange::Dps250, m::AccelRange::G2, m::GyroDlpf::Bw92Hz, 0, 4, 200.0f, true, false, false, false},
      {m::GyroRange::Dps500, m::AccelRange::G4, m::GyroDlpf::Bw41Hz, 0, 0, 1000.0f, false, true, true, false},
      {m::GyroRange::Dps1000, m::AccelRange::G8, m::GyroDlpf::Bw20Hz, 0, 9, 100.0f, true, true, false, true},
      {m::GyroRange::Dps2000, m::AccelRange::G16, m::GyroDlpf::Bw3600Hz, 0, 0, 8000.0f, false, false, false, false},
      {m::GyroRange::Dps2000, m::AccelRange::G16, m::GyroDlpf::Bw41Hz, 2, 0, 32000.0f, false, false, false, false},
  };
  for (Path p : {Path::I2cMaster, Path::SpiMaster}) {
    for (const auto& c : cases) {
      SCOPED_TRACE(std::string(test::path_name(p)) + " rate " + std::to_string(c.rate_hz));
      Mpu9250Config cfg;
      cfg.gyro_range = c.g;
      cfg.accel_range = c.a;
      cfg.gyro_dlpf = c.dlpf;
      cfg.gyro_fchoice_b = c.fchoice_b;
      cfg.smplrt_div = c.div;
      cfg.int_latched = c.latched;
      cfg.int_active_low = c.active_low;
      cfg.int_open_drain = c.open_drain;
      cfg.int_any_read_clears = c.any_read;
      SyntheticMotionParams sp;  // the source runs at the configured rate
      sp.rate_hz = static_cast<double>(c.rate_hz);
      sp.duration_s = 0.6;
      Rig r(p, cfg, sp);
      ASSERT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
      EXPECT_FLOAT_EQ(r.drv.sample_rate_hz(), c.rate_hz);
      EXPECT_FLOAT_EQ(r.sim.configured_rate_hz(), c.rate_hz);
      EXPECT_EQ(m::GYRO_CONFIG::GYRO_FS_SEL.get(r.sim.peek(Register::GYRO_CONFIG)), static_cast<std::uint8_t>(c.g));
      EXPECT_EQ(m::GYRO_CONFIG::FCHOICE_B.get(r.sim.peek(Register::GYRO_CONFIG)), c.fchoice_b);
      EXPECT_EQ(m::ACCEL_CONFIG::ACCEL_FS_SEL.get(r.sim.peek(Register::ACCEL_CONFIG)), static_cast<std::uint8_t>(c.a));
      EXPECT_EQ(m::CONFIG::DLPF_CFG.get(r.sim.peek(Register::CONFIG)), static_cast<std::uint8_t>(c.dlpf));
      EXPECT_EQ(r.sim.peek(Register::SMPLRT_DIV), c.div);
      const std::uint8_t pin = r.sim.peek(Register::INT_PIN_CFG);
      EXPECT_EQ(bool(pin & m::INT_PIN_CFG::LATCH_INT_EN), c.latched);
      EXPECT_EQ(bool(pin & m::INT_PIN_CFG::ACTL), c.active_low);
      EXPECT_EQ(bool(pin & m::INT_PIN_CFG::OPEN), c.open_drain);
      EXPECT_EQ(bool(pin & m::INT_PIN_CFG::INT_ANYRD_2CLEAR), c.any_read);
      EXPECT_EQ(r.sim.peek(Register::INT_ENABLE), m::INT_ENABLE::RAW_RDY_EN);
      // Slave delay: SLV0 read rate = rate / (1 + DLY) close to 200 Hz but not below it.
      const std::uint8_t dly = m::I2C_SLV4_CTRL::I2C_MST_DLY.get(r.sim.peek(Register::I2C_SLV4_CTRL));
      EXPECT_EQ(dly, r.drv.mag_slave_delay());
      EXPECT_GE(c.rate_hz / (1.0f + dly), std::min(c.rate_hz, 200.0f) - 1e-3f);
      if (dly > 0 && dly < 31) { EXPECT_LT(c.rate_hz / (2.0f + dly), 200.0f + 1e-3f); }
      EXPECT_EQ(bool(r.sim.peek(Register::I2C_MST_DELAY_CTRL) & m::I2C_MST_DELAY_CTRL::I2C_SLV0_DLY_EN), dly > 0);
      const auto tol = test::tolerance(cfg, r.sim.config());
      const int n = static_cast<int>(c.rate_hz * 0.5f);  // 0.5 s
      const auto e = run(r, n);
      EXPECT_GE(e.samples, n - 1);
      EXPECT_LE(e.gyr, tol.gyr_rads);
      EXPECT_LE(e.acc, tol.acc_ms2);
      EXPECT_LE(e.mag, tol.mag_uT);
      EXPECT_NEAR(e.fresh, 50, 3);  // 100 Hz for 0.5 s
    }
  }
}

TEST(Driver, DataReadyInterruptOffMeansNoEvents) {
  Mpu9250Config cfg;
  cfg.data_ready_interrupt = false;
  Rig r(Path::I2cMaster, cfg);
  ASSERT_EQ(r.drv.start(), Status::Ok);
  hal::DataReadyEvent ev;
  EXPECT_EQ(r.dr.wait(0, ev), Status::Timeout);
  EXPECT_EQ(r.sim.peek(Register::INT_ENABLE), 0);
}

TEST(Driver, RejectsInvalidConfigurationsWithReasons) {
  struct Bad {
    const char* what;
    void (*edit)(Mpu9250Config&);
    const char* expect;
  };
  const Bad bad[] = {
      {"div without DLPF", [](Mpu9250Config& c) { c.gyro_dlpf = m::GyroDlpf::Bw3600Hz; c.smplrt_div = 4; }, "DLPF_CFG 1..6"},
      {"div with FCHOICE_B", [](Mpu9250Config& c) { c.gyro_fchoice_b = 1; c.smplrt_div = 1; }, "FCHOICE_B=1"},
      {"range", [](Mpu9250Config& c) { c.gyro_range = static_cast<m::GyroRange>(7); }, "GYRO_FS_SEL"},
      {"mag rate", [](Mpu9250Config& c) { c.mag_read_rate_hz = 0.0f; }, "positive"},
  };
  for (const auto& b : bad) {
    SCOPED_TRACE(b.what);
    Mpu9250Config cfg;
    b.edit(cfg);
    Rig r(Path::I2cMaster, cfg);
    EXPECT_EQ(r.drv.start(), Status::InvalidArgument);
    EXPECT_NE(std::strstr(r.drv.last_error().message, b.expect), nullptr) << r.drv.last_error().message;
    EXPECT_EQ(r.bus.stats().writes + r.bus.stats().reads, 0u);  // nothing touched the bus
  }
  Rig spi(Path::SpiMaster);
  BypassMagAdapter bp(spi.sim.ak8963());
  Mpu9250 d(spi.sim.spi(), spi.clock, {}, &bp);
  EXPECT_EQ(d.start(), Status::InvalidArgument);
  EXPECT_NE(std::strstr(d.last_error().message, "bypass"), nullptr) << d.last_error().message;
}

TEST(Driver, WhoAmIIdentity) {
  struct Case {
    std::uint8_t id;
    Status expect;
    const char* text;
  };
  const Case cases[] = {{0x71, Status::Ok, ""},
                        {0x73, Status::Ok, ""},
                        {0x70, Status::Ok, ""},  // MPU-6500: 6-axis (Driver.Mpu6500RunsSixAxis)
                        {0x68, Status::WrongDevice, "read 0x68 = MPU-6050"},
                        {0x5A, Status::WrongDevice, "read 0x5A = unknown device"}};
  for (Path p : {Path::I2cMaster, Path::SpiMaster}) {
    for (const auto& c : cases) {
      SCOPED_TRACE(std::string(test::path_name(p)) + " id " + std::to_string(c.id));
      SimConfig sc;
      sc.who_am_i = c.id;
      Rig r(p, {}, {}, sc);
      EXPECT_EQ(r.drv.start(), c.expect) << r.drv.last_error().message;
      if (c.expect == Status::Ok) {
        EXPECT_EQ(r.drv.who_am_i(), c.id);
      } else {
        EXPECT_NE(std::strstr(r.drv.last_error().message, c.text), nullptr) << r.drv.last_error().message;
        EXPECT_NE(std::strstr(r.drv.last_error().message, "WHO_AM_I (0x75)"), nullptr);
        EXPECT_FALSE(r.drv.running());
      }
    }
  }
}

TEST(Driver, PowerUpInSleepModeAndNoAnswer) {
  SimConfig sc;
  sc.pwr_mgmt_1_reset = m::kPwrMgmt1ResetValueSleep;  // D21
  Rig r(Path::I2cMaster, {}, {}, sc);
  ASSERT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
  EXPECT_EQ(r.sim.peek(Register::PWR_MGMT_1), m::PWR_MGMT_1::CLKSEL.put(1));
  Rig absent(Path::I2cMaster);
  absent.sim.faults().nack_all = true;
  EXPECT_EQ(absent.drv.start(), Status::Nack);
  EXPECT_NE(std::strstr(absent.drv.last_error().message, "WHO_AM_I"), nullptr) << absent.drv.last_error().message;
}

TEST(Driver, MagnetometerIdentityAndFuseRom) {
  for (Path p : {Path::I2cMaster, Path::SpiMaster, Path::I2cBypass}) {
    SCOPED_TRACE(test::path_name(p));
    SimConfig sc;
    sc.ak_wia = 0x00;
    Rig r(p, {}, {}, sc);
    EXPECT_EQ(r.drv.start(), Status::WrongDevice);
    EXPECT_NE(std::strstr(r.drv.last_error().message, "WIA (0x00) read 0x00, expected 0x48"), nullptr)
        << r.drv.last_error().message;
    SimConfig sc2;
    sc2.asa = {0xFF, 128, 128};
    Rig r2(p, {}, {}, sc2);
    EXPECT_EQ(r2.drv.start(), Status::WrongDevice);
    EXPECT_NE(std::strstr(r2.drv.last_error().message, "ASAX"), nullptr) << r2.drv.last_error().message;
  }
}

// The tests above must be able to fail: a simulator with the wrong axis relation or byte order
// for the AK8963 is caught by the same comparison.
TEST(Driver, WrongMagModelIsCaught) {
  for (int mutation = 0; mutation < 2; ++mutation) {
    SimConfig sc;
    if (mutation == 0) sc.mutation_wrong_mag_remap = true;
    else sc.mutation_mag_big_endian = true;
    Mpu9250Config cfg;
    Rig r(Path::SpiMaster, cfg, {}, sc);
    ASSERT_EQ(r.drv.start(), Status::Ok);
    const auto e = run(r, 400);
    EXPECT_GT(e.mag, 10.0f * test::tolerance(cfg, sc).mag_uT) << "mutation " << mutation << " not detected";
  }
}

// SMPLRT_DIV from a rate: 1 kHz / (1 + div), nearest divider, 1000/256 Hz the lowest rate.
TEST(Driver, SampleRateDividerForARate) {
  struct Case {
    double hz;
    std::uint8_t div;
  };
  for (const Case c : {Case{1000.0, 0}, Case{500.0, 1}, Case{200.0, 4}, Case{100.0, 9}, Case{1000.0 / 3.0, 2},
                       Case{1000.0 / 256.0, 255}, Case{8000.0, 0}, Case{190.0, 4}}) {
    std::uint8_t div = 77;
    ASSERT_TRUE(m::smplrt_div_for_rate(c.hz, div)) << c.hz;
    EXPECT_EQ(div, c.div) << c.hz;
  }
  EXPECT_DOUBLE_EQ(m::output_rate_hz(4), 200.0);
  EXPECT_DOUBLE_EQ(m::output_rate_hz(255), 1000.0 / 256.0);
  std::uint8_t div = 0;
  EXPECT_FALSE(m::smplrt_div_for_rate(3.0, div));
  EXPECT_FALSE(m::smplrt_div_for_rate(0.0, div));
  for (std::uint8_t d : {std::uint8_t{0}, std::uint8_t{4}, std::uint8_t{9}, std::uint8_t{255}}) {
    ASSERT_TRUE(m::smplrt_div_for_rate(m::output_rate_hz(d), div));
    EXPECT_EQ(div, d);
    EXPECT_FLOAT_EQ(m::sample_rate_hz(0, 3, d), static_cast<float>(m::output_rate_hz(d)));
  }
}

// Rates 4..16.7 Hz: a SLV4 transfer takes up to one sample period (reference §6.5), more than the
// 50 ms default timeout; the driver's timeouts follow the rate. Start-up and streaming on every path.
TEST(Driver, StartsAndStreamsAtLowSampleRates) {
  for (const std::uint8_t div : {std::uint8_t{249}, std::uint8_t{99}, std::uint8_t{59}}) {  // 4, 10, 16.67 Hz
    for (Path p : {Path::SpiMaster, Path::I2cMaster, Path::I2cBypass}) {
      const double rate = m::output_rate_hz(div);
      SCOPED_TRACE(std::string(test::path_name(p)) + " at " + std::to_string(rate) + " Hz");
      Mpu9250Config cfg;
      cfg.smplrt_div = div;
      SyntheticMotionParams sp;
      sp.rate_hz = rate;
      sp.duration_s = 20.0;
      Rig r(p, cfg, sp);
      const std::int64_t t0 = r.clock.now_ns();
      ASSERT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
      // The AK8963 set-up ran at 1 kHz: start-up takes the reset waits plus a few ms (virtual clock),
      // not 9 SLV4 transfers of up to one period each; the divider is restored.
      EXPECT_LT(r.clock.now_ns() - t0, 400'000'000);
      EXPECT_EQ(r.sim.peek(Register::SMPLRT_DIV), div);
      EXPECT_FLOAT_EQ(r.drv.sample_rate_hz(), static_cast<float>(rate));
      EXPECT_GE(r.drv.mag_op_timeout_ns(), Mpu9250::kSlv4TimeoutPeriods * r.drv.sample_period_ns());
      const int n = static_cast<int>(rate * 15.0);
      const auto tol = test::tolerance(cfg, r.sim.config());
      const auto e = run(r, n);
      EXPECT_EQ(e.samples, n);
      EXPECT_LE(e.gyr, tol.gyr_rads);
      EXPECT_LE(e.mag, tol.mag_uT);
      // The AK8963 measures at 100 Hz, faster than the samples: every read after the first finds a new one.
      EXPECT_GE(e.fresh, e.samples - 2);
      EXPECT_EQ(r.drv.health().bad_register, 0u);  // the silence watchdog did not fire
      EXPECT_EQ(r.drv.health().resets, 0u);
      EXPECT_EQ(r.drv.health().bus_errors, 0u);
      EXPECT_EQ(r.sim.counters().ak_mode_violations, 0u);
    }
  }
}

// At 4 Hz a read comes every 250 ms: an AK8963 that stops answering is still found (the silence
// timeout is a few read periods, not the 200 ms default that every read would exceed).
TEST(Driver, SilentMagnetometerIsFoundAtFourHertz) {
  Mpu9250Config cfg;
  cfg.smplrt_div = 249;
  SyntheticMotionParams sp;
  sp.rate_hz = 4.0;
  sp.duration_s = 60.0;
  Rig r(Path::SpiMaster, cfg, sp);
  ASSERT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
  EXPECT_EQ(r.drv.mag_silence_timeout_ns(), Mpu9250::kMagSilencePeriods * 250'000'000);
  for (int i = 0; i < 8; ++i) {
    ImuSample s;
    ASSERT_EQ(r.step(s), Status::Ok) << r.drv.last_error().message;
  }
  r.sim.faults().mag_nack = true;  // SLV0 NACKs: EXT_SENS_DATA keeps the old bytes, no new measurement
  for (int i = 0; i < 12; ++i) {   // 3 s
    ImuSample s;
    (void)r.step(s);
  }
  // The AK8963 alone is set up again (the IMU is not reset).
  EXPECT_GE(r.drv.health().mag_resets, 1u) << "no AK8963 set-up after 3 s without a measurement";
  EXPECT_EQ(r.drv.health().resets, 0u);
}

TEST(Driver, FifoModeRoundTrips) {
  for (Path p : {Path::I2cMaster, Path::SpiMaster, Path::I2cBypass}) {
    SCOPED_TRACE(test::path_name(p));
    Mpu9250Config cfg;
    cfg.fifo = true;
    Rig r(p, cfg);
    ASSERT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
    EXPECT_TRUE(r.sim.peek(Register::CONFIG) & m::CONFIG::FIFO_MODE);
    const auto tol = test::tolerance(cfg, r.sim.config());
    const auto e = run(r, 1000);
    EXPECT_GE(e.samples, 990);
    EXPECT_LE(e.gyr, tol.gyr_rads);
    EXPECT_LE(e.acc, tol.acc_ms2);
    EXPECT_LE(e.mag, tol.mag_uT);
    EXPECT_GT(e.fresh, 450);
    EXPECT_EQ(r.drv.health().fifo_overflows, 0u);
    EXPECT_EQ(r.drv.backlog(), 0u);
  }
  // 1 kHz: the SLV0 read is delayed (I2C_MST_DLY 4, 200 Hz), so most FIFO frames repeat the last
  // magnetometer block; only new blocks count as fresh.
  Mpu9250Config cfg;
  cfg.fifo = true;
  cfg.smplrt_div = 0;
  SyntheticMotionParams sp;
  sp.rate_hz = 1000.0;
  sp.duration_s = 2.0;
  Rig r(Path::SpiMaster, cfg, sp);
  ASSERT_EQ(r.drv.start(), Status::Ok);
  EXPECT_EQ(r.drv.mag_slave_delay(), 4);
  const auto tol = test::tolerance(cfg, r.sim.config());
  const auto e = run(r, 1000);
  EXPECT_EQ(e.samples, 1000);
  EXPECT_LE(e.gyr, tol.gyr_rads);
  EXPECT_LE(e.mag, tol.mag_uT);
  EXPECT_NEAR(e.fresh, 100, 2);
}

// LATCH_INT_EN: the pin stays asserted until INT_STATUS is cleared. The driver clears it on every
// path (burst from INT_STATUS; an extra read in FIFO mode), so no edge is lost; a reader that does
// not clear it gets no further edges.
TEST(Driver, LatchedInterruptIsClearedEveryCycle) {
  for (bool fifo : {false, true}) {
    SCOPED_TRACE(fifo ? "fifo" : "registers");
    Mpu9250Config cfg;
    cfg.int_latched = true;
    cfg.fifo = fifo;
    Rig r(Path::SpiMaster, cfg);
    ASSERT_EQ(r.drv.start(), Status::Ok);
    int ok = 0;
    for (int i = 0; i < 300; ++i) {
      ImuSample s;
      hal::DataReadyEvent ev;
      ok += r.step(s, &ev) == Status::Ok;
      EXPECT_EQ(ev.missed, 0u);
    }
    EXPECT_EQ(ok, 300);
    EXPECT_EQ(r.drv.health().data_ready_missed, 0u);
  }
  Mpu9250Config cfg;
  cfg.int_latched = true;
  Rig r(Path::SpiMaster, cfg);
  ASSERT_EQ(r.drv.start(), Status::Ok);
  hal::DataReadyEvent ev;
  ASSERT_EQ(r.dr.wait(0, ev), Status::Ok);
  EXPECT_EQ(r.dr.wait(0, ev), Status::Timeout);  // nobody read INT_STATUS: no new edge
}

TEST(Driver, SelfTestPassesAndFailsPerFactoryTrim) {
  for (float scale : {1.0f, 0.3f}) {
    SCOPED_TRACE(scale);
    SimConfig sc;
    sc.self_test_actual_scale = scale;
    SyntheticMotionParams sp;
    sp.moving = false;
    Rig r(Path::I2cMaster, {}, sp, sc);
    ASSERT_EQ(r.drv.start(), Status::Ok);
    ImuSample s;
    ASSERT_EQ(r.step(s), Status::Ok);
    SelfTestResult res;
    ASSERT_EQ(r.drv.self_test(res), Status::Ok) << r.drv.last_error().message;
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(res.gyro_ratio[static_cast<std::size_t>(i)], scale, 0.02f);
      EXPECT_NEAR(res.accel_ratio[static_cast<std::size_t>(i)], scale, 0.02f);
    }
    EXPECT_EQ(res.gyro_pass, scale > 0.5f);
    EXPECT_EQ(res.accel_pass, scale > 0.5f);
    EXPECT_TRUE(res.mag_run);
    EXPECT_TRUE(res.mag_pass);
    EXPECT_NEAR(res.mag_counts[2], -1800.0f * (static_cast<float>(sc.asa[2]) + 128.0f) / 256.0f, 1.0f);
    EXPECT_FALSE(r.drv.running());
    ASSERT_EQ(r.drv.start(), Status::Ok);  // back to the normal configuration
    EXPECT_EQ(r.sim.counters().ak_mode_violations, 0u);
  }
}

TEST(Driver, ReadDoesNotAllocate) {
  for (Path p : kAllPaths) {
    SCOPED_TRACE(test::path_name(p));
    Mpu9250Config cfg;
    cfg.fifo = p == Path::I2cBypass;
    Rig r(p, cfg);
    ASSERT_EQ(r.drv.start(), Status::Ok);
    ImuSample s;
    ASSERT_EQ(r.step(s), Status::Ok);
    ahrs::test::HeapGuard guard;
    int ok = 0;
    for (int i = 0; i < 500; ++i) ok += r.step(s) == Status::Ok;
    r.sim.inject_power_on_reset();  // the recovery path too
    for (int i = 0; i < 300; ++i) ok += r.step(s) == Status::Ok;
    EXPECT_EQ(guard.allocations(), 0u);
    EXPECT_GT(ok, 700);
  }
}

}  // namespace
}  // namespace ahrs::drivers
