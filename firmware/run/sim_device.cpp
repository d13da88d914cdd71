// The simulated device of `ahrs run`: sample source, simulated chip, its data-ready or timer
// strobe, and the --inject faults.
#include "ahrs/firmware/run/sim_device.hpp"

#include <cmath>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "ahrs/drivers/synthetic_motion.hpp"
#include "ahrs/firmware/io/recording_source.hpp"

namespace ahrs::firmware::run {

namespace {

// reset-at:SECONDS / dead-at:SECONDS: seconds of sample time since the first sample -> the chip's
// sample tick (tick 1 = t 0).
std::string parse_chip_fault(const std::string& item, const std::string& key, std::size_t colon, double rate_hz,
                             ChipFaultSchedule& s) {
  double sec = -1.0;
  if (colon != std::string::npos) {
    char* end = nullptr;
    sec = std::strtod(item.c_str() + colon + 1, &end);
    if (end == item.c_str() + colon + 1 || *end != '\0') sec = -1.0;
  }
  if (!(sec > 0.0 && sec < 1e6)) return "--inject " + item + ": SECONDS must be a number > 0";
  const auto tick = static_cast<std::uint32_t>(std::llround(sec * rate_hz)) + 1u;
  if (key == "dead-at") {
    s.dead_tick = tick;
    return {};
  }
  if (s.n_resets == ChipFaultSchedule::kMaxResets)
    return "--inject " + item + ": at most " + std::to_string(ChipFaultSchedule::kMaxResets) + " reset-at faults";
  if (s.n_resets > 0 && tick <= s.reset_ticks[s.n_resets - 1]) return "--inject " + item + ": reset-at times must increase";
  s.reset_ticks[s.n_resets++] = tick;
  return {};
}

}  // namespace

std::string parse_fault_spec(const std::string& spec_in, double rate_hz, FaultSpec& out) {
  const std::string usage =
      "expected drdy-miss:N, drdy-late:N, fail-every:N, stuck-data, mag-overflow, reset-at:SECONDS or dead-at:SECONDS";
  std::string spec = spec_in;
  while (!spec.empty()) {
    const auto comma = spec.find(',');
    const std::string item = spec.substr(0, comma);
    spec = comma == std::string::npos ? std::string() : spec.substr(comma + 1);
    const auto colon = item.find(':');
    const std::string key = item.substr(0, colon);
    if (key == "reset-at" || key == "dead-at") {
      std::string err = parse_chip_fault(item, key, colon, rate_hz, out.schedule);
      if (!err.empty()) return err;
      continue;
    }
    long long n = 0;
    if (colon != std::string::npos) {
      char* end = nullptr;
      errno = 0;
      const char* digits = item.c_str() + colon + 1;
      n = std::strtoll(digits, &end, 10);
      if (end == digits || *end != '\0' || n <= 0) return "--inject " + item + ": N must be a positive integer";
      if (errno == ERANGE || n > static_cast<long long>(UINT32_MAX))
        return "--inject " + item + ": N must be at most 4294967295";
    }
    if (key == "drdy-miss" && n > 0) out.drdy.miss_every_nth = static_cast<std::uint32_t>(n);
    else if (key == "drdy-late" && n > 0) out.drdy.late_every_nth = static_cast<std::uint32_t>(n);
    else if (key == "fail-every" && n > 0) out.chip.fail_every_nth = static_cast<std::uint32_t>(n);
    else if (key == "stuck-data" && colon == std::string::npos) out.chip.stuck_data = true;
    else if (key == "mag-overflow" && colon == std::string::npos) out.chip.mag_overflow = true;
    else
      return "--inject '" + item + "': " + usage;
  }
  return {};
}

// ---- SimImuSource ----------------------------------------------------------------------------

hal::Status SimImuSource::read(const hal::DataReadyEvent& ev, drivers::ImuSample& out) noexcept {
  if (strobe_) {
    // One chip sample per timer period: periods the loop missed are skipped in the source too,
    // so the simulated motion stays on the timer's time line.
    std::int64_t t = 0;
    hal::Status st = hal::Status::Ok;
    for (std::uint32_t k = 0; k <= ev.missed && st == hal::Status::Ok; ++k) st = sim_.advance(t);
    if (st == hal::Status::NoData) return hal::Status::NoData;  // end of the source
    if (st != hal::Status::Ok) {
      std::snprintf(error_, sizeof error_, "sample source of the simulated chip failed: %.*s",
                    static_cast<int>(hal::to_string(st).size()), hal::to_string(st).data());
      own_error_ = true;
      return st;
    }
  }
  apply_faults();
  const hal::Status s = drv_.read(ev, out);
  if (s != hal::Status::Ok && s != hal::Status::NoData) own_error_ = false;
  return s;
}

hal::Status SimImuSource::service(std::int64_t now_ns, drivers::ImuSample& out) noexcept {
  apply_faults();
  const hal::Status s = drv_.service(now_ns, out);
  if (s != hal::Status::Ok && s != hal::Status::NoData) own_error_ = false;
  return s;
}

bool SimImuSource::source_time_ns(std::int64_t& t_ns) const noexcept {
  if (strobe_) return false;  // a timer-strobed sim runs on the timer's times
  t_ns = sim_.current().t_ns;
  return true;
}

void SimImuSource::apply_faults() noexcept {
  const std::uint32_t tick = sim_.counters().samples;
  while (faults_.next_reset < faults_.n_resets && tick >= faults_.reset_ticks[faults_.next_reset]) {
    sim_.inject_power_on_reset(true);
    ++faults_.next_reset;
  }
  if (faults_.dead_tick != 0 && !faults_.dead && tick >= faults_.dead_tick) {
    faults_.dead = true;
    sim_.inject_power_on_reset(true);  // INT configuration gone: no more edges
    sim_.faults().fail_every_nth = 1;  // and no transfer succeeds any more
    sim_.faults().fail_status = hal::Status::Nack;
  }
}

// ---- start-up --------------------------------------------------------------------------------

std::string open_sim_source(const RunConfig& cfg, double& rate_hz, io::ReplayStream& recording,
                            std::string& description, SimDevice& sim) {
  const DeviceSpec& d = cfg.device;
  const std::string bus = d.kind == DeviceKind::SimSpi ? "sim-spi:" : "sim-i2c:";
  if (d.synthetic()) {
    drivers::SyntheticMotionParams sp;
    sp.seed = cfg.synthetic_seed;
    sp.rate_hz = rate_hz;
    sp.duration_s = cfg.duration_s > 0.0 ? cfg.duration_s + 1.0 : cfg.synthetic_duration_s;
    sp.rest_s = cfg.synthetic_rest_s;
    sim.source = std::make_unique<drivers::SyntheticMotion>(sp);
    description = bus + "synthetic (seed " + std::to_string(cfg.synthetic_seed) + ")";
    return {};
  }
  std::string err;
  io::ReadOptions ro;
  if (!recording.open(d.path, err, ro)) return "--device: " + err;  // err names the file
  if (cfg.drdy.kind != DrdyKind::Timer) rate_hz = recording.info().rate_hz;
  sim.source = std::make_unique<io::RecordingSource>(recording);
  description = bus + d.path;
  return {};
}

std::string open_sim_chip(const RunConfig& cfg, double rate_hz, hal::Clock& clock, hal::VirtualClock* vclock,
                          SimDevice& sim, hal::RegisterBus*& bus) {
  sim.chip = std::make_unique<drivers::SimMpu9250>(*sim.source, clock);
  bus = cfg.device.kind == DeviceKind::SimSpi ? &sim.chip->spi() : &sim.chip->i2c();
  std::string err = parse_fault_spec(cfg.inject, rate_hz, sim.faults);
  if (!err.empty()) return err;
  sim.chip->faults() = sim.faults.chip;
  if (cfg.drdy.kind != DrdyKind::Timer) {
    sim.drdy = std::make_unique<drivers::SimDataReady>(*sim.chip, vclock);
    sim.drdy->faults() = sim.faults.drdy;
  } else if (sim.faults.drdy.miss_every_nth || sim.faults.drdy.late_every_nth) {
    return "--inject drdy-*: needs the simulated chip's own data-ready (--drdy auto)";
  }
  return {};
}

ImuSource& attach_sim_imu(const RunConfig& cfg, DriverSource& drv, SimDevice& sim) {
  const bool strobe = cfg.drdy.kind == DrdyKind::Timer;
  sim.imu = std::make_unique<SimImuSource>(drv, *sim.chip, strobe, sim.faults.schedule);
  return *sim.imu;
}

}  // namespace ahrs::firmware::run
