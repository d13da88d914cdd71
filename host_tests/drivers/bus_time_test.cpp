// Wire time per sample and the sample rate each bus sustains, from the transfers the driver makes.
// Run:  build/host_tests/drivers/drivers_test --gtest_filter='BusTime.*'
#include <gtest/gtest.h>

#include <cstdio>

#include "rig.hpp"

namespace ahrs::drivers {
namespace {
using hal::Status;
using test::Path;
using test::Rig;

TEST(BusTime, WireModelReproducesAnchorsLimits) {
  TransferStats t;
  t.reads = 1;
  t.read_bytes = 14;
  auto w = wire_time_per_sample(t, 1);
  EXPECT_NEAR(w.i2c_us, 390.0, 0.5);
  EXPECT_NEAR(w.spi_slow_us, 120.0, 0.5);
  t.read_bytes = 22;
  w = wire_time_per_sample(t, 1);
  EXPECT_NEAR(w.i2c_us, 570.0, 0.5);
  EXPECT_NEAR(w.spi_slow_us, 184.0, 0.5);
  t.fast_reads = 1;
  t.fast_read_bytes = 22;
  BusClocks c20;
  c20.spi_sensor_hz = 20e6;
  EXPECT_NEAR(wire_time_per_sample(t, 1, c20).spi_us, 9.2, 0.05);
  EXPECT_NEAR(wire_time_per_sample(t, 1).spi_us, 18.4, 0.05);  // the default 10 MHz
}

TEST(BusTime, PerSampleTableFromTheDriversTransfers) {
  struct Case {
    const char* name;
    Path path;
    bool fifo;
  };
  const Case cases[] = {{"I2C, mag via internal master", Path::I2cMaster, false},
                        {"SPI, mag via internal master", Path::SpiMaster, false},
                        {"I2C, mag via bypass (200 Hz)", Path::I2cBypass, false},
                        {"I2C, no magnetometer", Path::NoMag, false},
                        {"I2C, FIFO + internal master", Path::I2cMaster, true},
                        {"SPI, FIFO + internal master", Path::SpiMaster, true}};
  std::printf(
      "\n| bus path (200 Hz, 1000 samples) | transfers/sample | bytes/sample | I2C 400 kHz us | max rate I2C "
      "| "
      "SPI 1/10 MHz us | max rate SPI | SPI 1 MHz only us | max rate "
      "|\n|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& c : cases) {
    Mpu9250Config cfg;
    cfg.fifo = c.fifo;
    Rig r(c.path, cfg);
    ASSERT_EQ(r.drv.start(), Status::Ok);
    r.bus.reset_stats();
    r.akbus.reset_stats();
    int n = 0;
    for (int i = 0; i < 1000; ++i) {
      ImuSample s;
      n += r.step(s) == Status::Ok;
    }
    ASSERT_EQ(n, 1000);
    TransferStats t = r.bus.stats();
    t += r.akbus.stats();
    const auto w = wire_time_per_sample(t, 1000);
    const bool spi = c.path == Path::SpiMaster;
    std::printf("| %s | %.2f | %.1f | %s%.0f | %s%.0f Hz | %s%.1f | %s%.0f Hz | %s%.0f | %s%.0f Hz |\n", c.name,
                static_cast<double>(t.reads + t.writes) / 1000.0, static_cast<double>(t.read_bytes) / 1000.0,
                spi ? "(" : "", w.i2c_us, spi ? "(" : "", w.i2c_max_rate_hz, spi ? "" : "(", w.spi_us, spi ? "" : "(",
                w.spi_max_rate_hz, spi ? "" : "(", w.spi_slow_us, spi ? "" : "(", w.spi_slow_max_rate_hz);
    EXPECT_EQ(t.writes, 0u);  // no register writes in the steady state
    if (c.path == Path::I2cMaster && !c.fifo) {
      // One 23-byte burst (INT_STATUS..EXT_SENS_DATA_07) + one 1-byte health read per sample.
      EXPECT_EQ(t.reads, 2000u);
      EXPECT_EQ(t.read_bytes, 24000u);
      EXPECT_NEAR(w.i2c_us, 690.0, 0.5);
    }
    if (c.path == Path::SpiMaster && !c.fifo) {
      EXPECT_EQ(t.fast_reads, 1000u);
      EXPECT_EQ(t.fast_read_bytes, 23000u);
      EXPECT_NEAR(w.spi_us, 35.2, 0.1);  // 23 + 1 bytes at 10 MHz, 1 + 1 bytes at 1 MHz
    }
  }
  std::printf("(values in parentheses: that bus is not the one this path runs on; shown for comparison)\n");
}

}  // namespace
}  // namespace ahrs::drivers
