// Device start-up for `ahrs run`: simulated chip (recording / synthetic) or a real bus, the
// MPU-9250 driver and the data-ready source. Allocation happens here, once.
#include "ahrs/firmware/run/devices.hpp"

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "ahrs/drivers/mag_adapter.hpp"
#include "ahrs/drivers/mpu9250.hpp"
#include "ahrs/drivers/sim_mpu9250.hpp"
#include "ahrs/drivers/synthetic_motion.hpp"
#include "ahrs/firmware/io/recording_source.hpp"
#include "ahrs/hal/linux/gpio_data_ready.hpp"
#include "ahrs/hal/linux/i2c_bus.hpp"
#include "ahrs/hal/linux/linux_clock.hpp"
#include "ahrs/hal/linux/spi_bus.hpp"
#include "ahrs/hal/periodic_timer.hpp"

namespace ahrs::firmware::run {

namespace mpu9250 = drivers::mpu9250;

namespace {

// Scheduled chip faults of a simulated device (--inject reset-at:S, dead-at:S), by sample tick.
struct ChipFaultSchedule {
  static constexpr std::size_t kMaxResets = 8;
  std::array<std::uint32_t, kMaxResets> reset_ticks{};  // power-on reset when the chip reaches this tick
  std::size_t n_resets = 0;
  std::size_t next_reset = 0;
  std::uint32_t dead_tick = 0;  // 0 = never: the chip resets and never answers again
  bool dead = false;
};

// The ImuSource over the driver. For a simulated chip strobed by a timer (not by its own
// data-ready), each event first loads the chip's next sample.
class DriverSource final : public ImuSource {
 public:
  DriverSource(drivers::Mpu9250& drv, drivers::SimMpu9250* sim, bool strobe, const ChipFaultSchedule& faults) noexcept
      : drv_(drv), sim_(sim), strobe_(strobe), faults_(faults) {}
  hal::Status read(const hal::DataReadyEvent& ev, drivers::ImuSample& out) noexcept override {
    if (strobe_ && sim_ != nullptr) {
      // One chip sample per timer period: periods the loop missed are skipped in the source too,
      // so the simulated motion stays on the timer's time line.
      std::int64_t t = 0;
      hal::Status st = hal::Status::Ok;
      for (std::uint32_t k = 0; k <= ev.missed && st == hal::Status::Ok; ++k) st = sim_->advance(t);
      if (st == hal::Status::NoData) return hal::Status::NoData;  // end of the source
      if (st != hal::Status::Ok) {
        std::snprintf(error_, sizeof error_, "sample source of the simulated chip failed: %.*s",
                      static_cast<int>(hal::to_string(st).size()), hal::to_string(st).data());
        return st;
      }
    }
    apply_faults();
    const hal::Status s = drv_.read(ev.timestamp_ns, out, ev.missed);
    if (s != hal::Status::Ok && s != hal::Status::NoData)
      std::snprintf(error_, sizeof error_, "%s", drv_.last_error().message);
    return s;
  }
  // A data-ready timeout: the driver's reset detection / recovery step (the chip is not strobed:
  // no timer period, no new sample).
  hal::Status service(std::int64_t now_ns, drivers::ImuSample& out) noexcept override {
    apply_faults();
    const hal::Status s = drv_.read(now_ns, out, 0);
    if (s != hal::Status::Ok && s != hal::Status::NoData)
      std::snprintf(error_, sizeof error_, "%s", drv_.last_error().message);
    return s;
  }
  bool recovering() const noexcept override { return !drv_.running(); }
  bool finished() const noexcept override { return sim_ != nullptr && sim_->exhausted(); }
  bool source_time_ns(std::int64_t& t_ns) const noexcept override {
    if (sim_ == nullptr || strobe_) return false;  // a timer-strobed sim runs on the timer's times
    t_ns = sim_->current().t_ns;
    return true;
  }
  drivers::HealthCounters health() const noexcept override { return drv_.health(); }
  const char* last_error() const noexcept override { return error_; }

 private:
  // Injected chip faults that are due at the chip's current sample tick.
  void apply_faults() noexcept {
    if (sim_ == nullptr) return;
    const std::uint32_t tick = sim_->counters().samples;
    while (faults_.next_reset < faults_.n_resets && tick >= faults_.reset_ticks[faults_.next_reset]) {
      sim_->inject_power_on_reset(true);
      ++faults_.next_reset;
    }
    if (faults_.dead_tick != 0 && !faults_.dead && tick >= faults_.dead_tick) {
      faults_.dead = true;
      sim_->inject_power_on_reset(true);   // INT configuration gone: no more edges
      sim_->faults().fail_every_nth = 1;   // and no transfer succeeds any more
      sim_->faults().fail_status = hal::Status::Nack;
    }
  }

  drivers::Mpu9250& drv_;
  drivers::SimMpu9250* sim_;
  bool strobe_;
  ChipFaultSchedule faults_;
  char error_[200] = {};
};

std::string fmt(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

}  // namespace

struct DeviceStack::Impl {
  hal::VirtualClock vclock{0};
  hal::LinuxClock lclock;
  std::unique_ptr<drivers::SampleSource> source;
  std::unique_ptr<drivers::SimMpu9250> sim;
  std::unique_ptr<drivers::SimDataReady> sim_drdy;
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

std::string open_device(const RunConfig& cfg, DeviceStack& dev) {
  DeviceStack::Impl& im = *dev.impl;
  const DeviceSpec& d = cfg.device;
  const bool timer = cfg.drdy.kind == DrdyKind::Timer;
  double rate = cfg.sample_rate_hz;
  if (timer) rate = cfg.drdy.timer_rate_hz;

  // ---- the sample source of a simulated chip ----
  if (d.simulated()) {
    if (d.synthetic()) {
      drivers::SyntheticMotionParams sp;
      sp.seed = cfg.synthetic_seed;
      sp.rate_hz = rate;
      sp.duration_s = cfg.duration_s > 0.0 ? cfg.duration_s + 1.0 : cfg.synthetic_duration_s;
      sp.rest_s = cfg.synthetic_rest_s;
      im.source = std::make_unique<drivers::SyntheticMotion>(sp);
      dev.description = std::string(d.kind == DeviceKind::SimSpi ? "sim-spi" : "sim-i2c") + ":synthetic (seed " +
                        std::to_string(cfg.synthetic_seed) + ")";
    } else {
      std::string err;
      io::ReadOptions ro;
      if (!io::read_replay_csv(d.path, dev.recording, err, ro)) return "--device " + d.path + ": " + err;
      if (dev.recording.rows.empty()) return "--device " + d.path + ": no samples";
      if (!timer) rate = dev.recording.rate_hz;
      im.source = std::make_unique<io::RecordingSource>(dev.recording);
      dev.description = std::string(d.kind == DeviceKind::SimSpi ? "sim-spi:" : "sim-i2c:") + d.path;
    }
  }

  // ---- clocks ----
  hal::Clock* clock = nullptr;
  if (d.simulated() && !(timer && cfg.realtime)) {
    clock = &im.vclock;  // as fast as possible (timestamps from the recording / the timer schedule)
    if (cfg.realtime) dev.pace_clock = &im.lclock;
  } else {
    clock = &im.lclock;
  }
  dev.loop_clock = clock;

  // ---- chip configuration ----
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
  // Internal rate 1 kHz with the DLPF on: ODR = 1000 / (1 + SMPLRT_DIV).
  const double div_f = 1000.0 / rate - 1.0;
  const long div = std::lround(div_f < 0.0 ? 0.0 : div_f);
  if (div > 255) return "sample rate " + fmt(rate) + " Hz is below the chip's 1000/256 Hz";
  const double chip_rate = 1000.0 / static_cast<double>(1 + div);
  if (!d.simulated() || d.synthetic()) {
    if (std::fabs(chip_rate - rate) > 1e-6 * rate)
      return "sample rate " + fmt(rate) + " Hz is not 1000/(1+N) Hz for an integer N (nearest: " + fmt(chip_rate) +
             " Hz with SMPLRT_DIV " + std::to_string(div) + ")";
  }
  mc.smplrt_div = static_cast<std::uint8_t>(div);
  dev.sample_rate_hz = rate;

  hal::RegisterBus* bus = nullptr;
  ChipFaultSchedule chip_faults;
  if (d.simulated()) {
    im.sim = std::make_unique<drivers::SimMpu9250>(*im.source, *clock);
    dev.sim = im.sim.get();
    bus = d.kind == DeviceKind::SimSpi ? &im.sim->spi() : &im.sim->i2c();
    // fault injection (tests)
    std::string spec = cfg.inject;
    drivers::SimDataReadyFaults dfaults;
    const std::string usage =
        "expected drdy-miss:N, drdy-late:N, fail-every:N, stuck-data, mag-overflow, reset-at:SECONDS or dead-at:SECONDS";
    while (!spec.empty()) {
      const auto comma = spec.find(',');
      const std::string item = spec.substr(0, comma);
      spec = comma == std::string::npos ? std::string() : spec.substr(comma + 1);
      const auto colon = item.find(':');
      const std::string key = item.substr(0, colon);
      if (key == "reset-at" || key == "dead-at") {
        // seconds of sample time since the first sample -> the chip's sample tick (tick 1 = t 0)
        double sec = -1.0;
        if (colon != std::string::npos) {
          char* end = nullptr;
          sec = std::strtod(item.c_str() + colon + 1, &end);
          if (end == item.c_str() + colon + 1 || *end != '\0') sec = -1.0;
        }
        if (!(sec > 0.0 && sec < 1e6)) return "--inject " + item + ": SECONDS must be a number > 0";
        const auto tick = static_cast<std::uint32_t>(std::llround(sec * rate)) + 1u;
        if (key == "dead-at") {
          chip_faults.dead_tick = tick;
        } else {
          if (chip_faults.n_resets == ChipFaultSchedule::kMaxResets)
            return "--inject " + item + ": at most " + std::to_string(ChipFaultSchedule::kMaxResets) + " reset-at faults";
          if (chip_faults.n_resets > 0 && tick <= chip_faults.reset_ticks[chip_faults.n_resets - 1])
            return "--inject " + item + ": reset-at times must increase";
          chip_faults.reset_ticks[chip_faults.n_resets++] = tick;
        }
        continue;
      }
      long n = 0;
      if (colon != std::string::npos) {
        char* end = nullptr;
        n = std::strtol(item.c_str() + colon + 1, &end, 10);
        if (*end != '\0' || n <= 0) return "--inject " + item + ": N must be a positive integer";
      }
      if (key == "drdy-miss" && n > 0) dfaults.miss_every_nth = static_cast<std::uint32_t>(n);
      else if (key == "drdy-late" && n > 0) dfaults.late_every_nth = static_cast<std::uint32_t>(n);
      else if (key == "fail-every" && n > 0) im.sim->faults().fail_every_nth = static_cast<std::uint32_t>(n);
      else if (key == "stuck-data" && colon == std::string::npos) im.sim->faults().stuck_data = true;
      else if (key == "mag-overflow" && colon == std::string::npos) im.sim->faults().mag_overflow = true;
      else
        return "--inject '" + item + "': " + usage;
    }
    if (!timer) {
      im.sim_drdy = std::make_unique<drivers::SimDataReady>(*im.sim, clock == &im.vclock ? &im.vclock : nullptr);
      im.sim_drdy->faults() = dfaults;
      dev.sim_drdy = im.sim_drdy.get();
      dev.drdy = im.sim_drdy.get();
    } else if (dfaults.miss_every_nth || dfaults.late_every_nth) {
      return "--inject drdy-*: needs the simulated chip's own data-ready (--drdy auto)";
    }
  } else if (!cfg.inject.empty()) {
    return "--inject works on simulated devices only";
  } else if (d.kind == DeviceKind::I2c) {
    im.i2c = std::make_unique<hal::I2cBus>();
    if (im.i2c->open(d.path, d.i2c_address) != hal::Status::Ok)
      return "--device i2c:" + d.path + ": " + im.i2c->last_error().message;
    bus = im.i2c.get();
  } else {
    im.spi = std::make_unique<hal::SpiBus>();
    if (im.spi->open(d.path) != hal::Status::Ok) return "--device spi:" + d.path + ": " + im.spi->last_error().message;
    bus = im.spi.get();
  }
  im.mag = std::make_unique<drivers::MasterMagAdapter>(*bus);
  im.driver = std::make_unique<drivers::Mpu9250>(*bus, *clock, mc, im.mag.get());
  if (im.driver->start() != hal::Status::Ok)
    return "device " + dev.description + ": start-up failed: " + std::string(im.driver->last_error().message);
  if (!d.simulated()) {
    dev.description = (d.kind == DeviceKind::I2c ? "i2c:" : "spi:") + d.path;
    char who[24];
    std::snprintf(who, sizeof who, " (WHO_AM_I 0x%02X)", im.driver->who_am_i());
    dev.description += who;
  }

  // ---- data-ready ----
  if (timer || (!d.simulated() && cfg.drdy.kind == DrdyKind::Auto)) {
    const auto period = static_cast<std::int64_t>(std::llround(1e9 / rate));
    im.timer = std::make_unique<hal::PeriodicTimer>(*clock, period);
    im.timer->start();
    dev.drdy = im.timer.get();
    dev.description += ", timer " + fmt(rate) + " Hz";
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
  im.imu = std::make_unique<DriverSource>(*im.driver, im.sim.get(), d.simulated() && timer, chip_faults);
  dev.imu = im.imu.get();
  return {};
}

}  // namespace ahrs::firmware::run
