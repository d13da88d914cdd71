// Device start-up for `ahrs run`: the production adapter over the MPU-9250 driver, the chip
// configuration, a real bus or the simulated device (sim_device.cpp), the data-ready source.
// Allocation happens here, once.
#include "ahrs/firmware/run/devices.hpp"

#include <cmath>
#include <cstdio>

#include "ahrs/drivers/mag_adapter.hpp"
#include "ahrs/drivers/mpu9250.hpp"
#include "ahrs/drivers/sim_mpu9250.hpp"
#include "ahrs/drivers/synthetic_motion.hpp"
#include "ahrs/firmware/run/sim_device.hpp"
#include "ahrs/hal/linux/gpio_data_ready.hpp"
#include "ahrs/hal/linux/i2c_bus.hpp"
#include "ahrs/hal/linux/linux_clock.hpp"
#include "ahrs/hal/linux/spi_bus.hpp"
#include "ahrs/hal/periodic_timer.hpp"

namespace ahrs::firmware::run {

namespace mpu9250 = drivers::mpu9250;

// ---- DriverSource ----------------------------------------------------------------------------

hal::Status DriverSource::note(hal::Status s) noexcept {
  if (s != hal::Status::Ok && s != hal::Status::NoData)
    std::snprintf(error_, sizeof error_, "%s", drv_.last_error().message);
  return s;
}

hal::Status DriverSource::read(const hal::DataReadyEvent& ev, drivers::ImuSample& out) noexcept {
  return note(drv_.read(ev.timestamp_ns, out, ev.missed));
}

// A data-ready timeout: the driver's reset detection / recovery step.
hal::Status DriverSource::service(std::int64_t now_ns, drivers::ImuSample& out) noexcept {
  return note(drv_.read(now_ns, out, 0));
}

// ---- chip configuration ----------------------------------------------------------------------

drivers::Mpu9250Config chip_config(const RunConfig& cfg) noexcept {
  drivers::Mpu9250Config mc;
  switch (cfg.gyro_range_dps) {
    case 250: mc.gyro_range = mpu9250::GyroRange::Dps250; break;
    case 500: mc.gyro_range = mpu9250::GyroRange::Dps500; break;
    case 1000: mc.gyro_range = mpu9250::GyroRange::Dps1000; break;
    default: mc.gyro_range = mpu9250::GyroRange::Dps2000; break;
  }
  switch (cfg.accel_range_g) {
    case 2: mc.accel_range = mpu9250::AccelRange::G2; break;
    case 4: mc.accel_range = mpu9250::AccelRange::G4; break;
    case 8: mc.accel_range = mpu9250::AccelRange::G8; break;
    default: mc.accel_range = mpu9250::AccelRange::G16; break;
  }
  switch (cfg.dlpf_hz) {
    case 5: mc.gyro_dlpf = mpu9250::GyroDlpf::Bw5Hz; mc.accel_dlpf = mpu9250::AccelDlpf::Bw5_05Hz; break;
    case 10: mc.gyro_dlpf = mpu9250::GyroDlpf::Bw10Hz; mc.accel_dlpf = mpu9250::AccelDlpf::Bw10_2Hz; break;
    case 20: mc.gyro_dlpf = mpu9250::GyroDlpf::Bw20Hz; mc.accel_dlpf = mpu9250::AccelDlpf::Bw21_2Hz; break;
    case 41: mc.gyro_dlpf = mpu9250::GyroDlpf::Bw41Hz; mc.accel_dlpf = mpu9250::AccelDlpf::Bw44_8Hz; break;
    case 184: mc.gyro_dlpf = mpu9250::GyroDlpf::Bw184Hz; mc.accel_dlpf = mpu9250::AccelDlpf::Bw218Hz; break;
    default: mc.gyro_dlpf = mpu9250::GyroDlpf::Bw92Hz; mc.accel_dlpf = mpu9250::AccelDlpf::Bw99Hz; break;
  }
  return mc;
}

namespace {

std::string fmt(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

}  // namespace

std::string set_sample_rate(double rate_hz, bool exact, drivers::Mpu9250Config& cfg) {
  std::uint8_t div = 0;
  if (!mpu9250::smplrt_div_for_rate(rate_hz, div)) return "sample rate " + fmt(rate_hz) + " Hz is below the chip's 1000/256 Hz";
  if (exact) {
    const std::string e = check_chip_rate(rate_hz);
    if (!e.empty()) return "sample rate " + e;
  }
  cfg.smplrt_div = div;
  return {};
}

// ---- the stack -------------------------------------------------------------------------------

struct DeviceStack::Impl {
  hal::VirtualClock vclock{0};
  hal::LinuxClock lclock;
  SimDevice sim;
  std::unique_ptr<hal::I2cBus> i2c;
  std::unique_ptr<hal::SpiBus> spi;
  std::unique_ptr<drivers::MagAdapter> mag;
  std::unique_ptr<drivers::Mpu9250> driver;
  std::unique_ptr<hal::PeriodicTimer> timer;
  std::unique_ptr<hal::GpioDataReady> gpio;
  std::unique_ptr<DriverSource> imu;
};

DeviceStack::DeviceStack() : impl(std::make_unique<Impl>()) {}
DeviceStack::~DeviceStack() = default;

namespace {

// The loop clock: virtual for a simulated device (as fast as possible; timestamps from the
// recording / the timer schedule) unless a timer runs it in real time; the Linux clock otherwise.
hal::Clock& select_clocks(const RunConfig& cfg, DeviceStack& dev) {
  DeviceStack::Impl& im = *dev.impl;
  if (cfg.device.simulated() && !(cfg.drdy.kind == DrdyKind::Timer && cfg.realtime)) {
    dev.loop_clock = &im.vclock;
    if (cfg.realtime) dev.pace_clock = &im.lclock;
  } else {
    dev.loop_clock = &im.lclock;
  }
  return *dev.loop_clock;
}

// A real bus: i2c-dev or spidev.
std::string open_bus(const DeviceSpec& d, std::uint32_t spi_read_hz, DeviceStack::Impl& im,
                     hal::RegisterBus*& bus) {
  if (d.kind == DeviceKind::I2c) {
    im.i2c = std::make_unique<hal::I2cBus>();
    if (im.i2c->open(d.path, d.i2c_address) != hal::Status::Ok)
      return "--device i2c:" + d.path + ": " + im.i2c->last_error().message;
    bus = im.i2c.get();
    return {};
  }
  im.spi = std::make_unique<hal::SpiBus>();
  hal::SpiConfig sc;
  sc.sensor_read_hz = spi_read_hz;
  if (im.spi->open(d.path, sc) != hal::Status::Ok)
    return "--device spi:" + d.path + ": " + im.spi->last_error().message;
  bus = im.spi.get();
  return {};
}

// The MPU-9250 driver (AK8963 through the internal master), started.
std::string start_driver(const RunConfig& cfg, const drivers::Mpu9250Config& mc, hal::RegisterBus& bus,
                         hal::Clock& clock, DeviceStack& dev) {
  DeviceStack::Impl& im = *dev.impl;
  const DeviceSpec& d = cfg.device;
  im.mag = std::make_unique<drivers::MasterMagAdapter>(bus);
  im.driver = std::make_unique<drivers::Mpu9250>(bus, clock, mc, im.mag.get());
  if (im.driver->start() != hal::Status::Ok)
    return "device " + dev.description + ": start-up failed: " + std::string(im.driver->last_error().message);
  if (!d.simulated()) {
    dev.description = (d.kind == DeviceKind::I2c ? "i2c:" : "spi:") + d.path;
    char who[24];
    std::snprintf(who, sizeof who, " (WHO_AM_I 0x%02X)", im.driver->who_am_i());
    dev.description += who;
  }
  if (d.kind == DeviceKind::Spi || d.kind == DeviceKind::SimSpi) {
    char clk[64];
    std::snprintf(clk, sizeof clk, ", SPI reads %g MHz, writes 1 MHz",
                  static_cast<double>(cfg.spi_read_hz) * 1e-6);
    dev.description += clk;
  }
  if (im.driver->six_axis()) {
    dev.six_axis = true;
    dev.description += ", 6-axis (no magnetometer)";
  }
  im.imu = std::make_unique<DriverSource>(*im.driver);
  return {};
}

// The data-ready source: a periodic timer (--drdy timer, or auto on a real device), a GPIO line,
// or (set before) the simulated chip's own.
std::string open_data_ready(const RunConfig& cfg, double rate_hz, hal::Clock& clock, DeviceStack& dev) {
  DeviceStack::Impl& im = *dev.impl;
  const bool timer = cfg.drdy.kind == DrdyKind::Timer;
  if (timer || (!cfg.device.simulated() && cfg.drdy.kind == DrdyKind::Auto)) {
    const auto period = static_cast<std::int64_t>(std::llround(1e9 / rate_hz));
    im.timer = std::make_unique<hal::PeriodicTimer>(clock, period);
    im.timer->start();
    dev.drdy = im.timer.get();
    dev.description += ", timer " + fmt(rate_hz) + " Hz";
  } else if (cfg.drdy.kind == DrdyKind::Gpio) {
    im.gpio = std::make_unique<hal::GpioDataReady>();
    hal::GpioConfig gc;
    gc.chip = cfg.drdy.chip;
    gc.line = cfg.drdy.line;
    gc.edge = cfg.drdy.falling ? hal::Edge::Falling : hal::Edge::Rising;
    if (im.gpio->open(gc) != hal::Status::Ok)
      return "--drdy gpio:" + cfg.drdy.chip + ":" + std::to_string(cfg.drdy.line) + ": " + im.gpio->last_error().message;
    dev.drdy = im.gpio.get();
    dev.description += ", gpio " + cfg.drdy.chip + ":" + std::to_string(cfg.drdy.line);
  }
  return {};
}

// The simulated chip and its data-ready, published in `dev`.
std::string open_simulated(const RunConfig& cfg, double rate_hz, hal::Clock& clock, DeviceStack& dev,
                           hal::RegisterBus*& bus) {
  DeviceStack::Impl& im = *dev.impl;
  hal::VirtualClock* vclock = &clock == &im.vclock ? &im.vclock : nullptr;
  std::string err = open_sim_chip(cfg, rate_hz, clock, vclock, im.sim, bus);
  dev.sim = im.sim.chip.get();
  dev.synthetic = dynamic_cast<const drivers::SyntheticMotion*>(im.sim.source.get());
  if (!err.empty()) return err;
  if (im.sim.drdy) {
    dev.sim_drdy = im.sim.drdy.get();
    dev.drdy = im.sim.drdy.get();
  }
  return {};
}

}  // namespace

std::string open_device(const RunConfig& cfg, DeviceStack& dev) {
  DeviceStack::Impl& im = *dev.impl;
  const DeviceSpec& d = cfg.device;
  double rate = cfg.drdy.kind == DrdyKind::Timer ? cfg.drdy.timer_rate_hz : cfg.sample_rate_hz;
  std::string err;
  auto input_error = [&dev](const std::string& e) {
    dev.input_error = true;
    return e;
  };
  if (d.simulated()) err = open_sim_source(cfg, rate, dev.recording, dev.description, im.sim);
  if (!err.empty()) return input_error(err);
  hal::Clock& clock = select_clocks(cfg, dev);

  drivers::Mpu9250Config mc = chip_config(cfg);
  // A recording keeps its own rate; the chip runs at the nearest divider.
  err = set_sample_rate(rate, !d.simulated() || d.synthetic(), mc);
  if (!err.empty()) return input_error(err);
  dev.sample_rate_hz = rate;
  // Telemetry is decimated from the samples (a recording's rate is known only now).
  if (cfg.protocols.any() && cfg.output_rate_given && cfg.output_rate_hz > rate)
    return input_error("--output-rate " + fmt(cfg.output_rate_hz) + " Hz is above the sample rate " + fmt(rate) +
                       " Hz of " + dev.description + " (telemetry is decimated from the samples)");
  for (const OutputSpec& o : cfg.outputs)
    if (o.rate_hz > rate)
      return input_error(o.origin + " " + o.to_text + ": rate " + fmt(o.rate_hz) +
                         " Hz is above the sample rate " + fmt(rate) + " Hz of " + dev.description +
                         " (telemetry is decimated from the samples)");

  hal::RegisterBus* bus = nullptr;
  if (d.simulated()) {
    err = open_simulated(cfg, rate, clock, dev, bus);
    if (!err.empty()) return input_error(err);  // --inject errors: the chip itself cannot fail here
  } else if (!cfg.inject.empty()) {
    return input_error("--inject works on simulated devices only");
  } else {
    err = open_bus(d, cfg.spi_read_hz, im, bus);
  }
  if (!err.empty()) return err;

  err = start_driver(cfg, mc, *bus, clock, dev);
  if (!err.empty()) return err;
  err = open_data_ready(cfg, rate, clock, dev);
  if (!err.empty()) return err;
  dev.imu = d.simulated() ? &attach_sim_imu(cfg, *im.imu, im.sim) : static_cast<ImuSource*>(im.imu.get());
  return {};
}

}  // namespace ahrs::firmware::run
