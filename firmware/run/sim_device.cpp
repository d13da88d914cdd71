// The simulated device of `ahrs run`: sample source, simulated chip, its data-ready or timer
// strobe, and the --inject faults.
#include "ahrs/firmware/run/sim_device.hpp"

#include <CLI/CLI.hpp>

#include <cmath>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "ahrs/drivers/synthetic_motion.hpp"
#include "ahrs/firmware/io/recording_source.hpp"
#include "ahrs/firmware/io/shown.hpp"

namespace ahrs::firmware::run {

namespace {

// reset-at:SECONDS / stuck-at:SECONDS / dead-at:SECONDS: seconds of sample time since the first sample -> the
// chip's sample tick (tick 1 = t 0).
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
  if (key == "mag-dead-at" || key == "mag-back-at") {
    (key == "mag-dead-at" ? s.mag_dead_tick : s.mag_back_tick) = tick;
    if (s.mag_dead_tick != 0 && s.mag_back_tick != 0 && s.mag_back_tick <= s.mag_dead_tick)
      return "--inject " + item + ": mag-back-at must come after mag-dead-at";
    return {};
  }
  if (key == "stuck-at") {
    if (s.n_stuck == ChipFaultSchedule::kMaxResets)
      return "--inject " + item + ": at most " + std::to_string(ChipFaultSchedule::kMaxResets) +
             " stuck-at faults";
    if (s.n_stuck > 0 && tick <= s.stuck_ticks[s.n_stuck - 1])
      return "--inject " + item + ": stuck-at times must increase";
    s.stuck_ticks[s.n_stuck++] = tick;
    return {};
  }
  if (s.n_resets == ChipFaultSchedule::kMaxResets)
    return "--inject " + item + ": at most " + std::to_string(ChipFaultSchedule::kMaxResets) + " reset-at faults";
  if (s.n_resets > 0 && tick <= s.reset_ticks[s.n_resets - 1]) return "--inject " + item + ": reset-at times must increase";
  s.reset_ticks[s.n_resets++] = tick;
  return {};
}

// A number that is the whole of `text` (strtod), or false.
bool whole_number(const std::string& text, double& v) {
  if (text.empty()) return false;
  char* end = nullptr;
  v = std::strtod(text.c_str(), &end);
  return end != text.c_str() && *end == '\0' && std::isfinite(v);
}

// pause-at:SECONDS:DURATION: after the sample at SECONDS of sample time (the chip's tick, as for
// reset-at) the loop does not read for DURATION seconds.
std::string parse_pause(const std::string& item, double rate_hz, PauseSchedule& s) {
  std::string what = "--inject " + item +
                     ": expected pause-at:SECONDS:DURATION (the loop stalls for DURATION "
                     "seconds after the sample at SECONDS; both numbers > 0, DURATION at most 3600)";
  const auto c1 = item.find(':');
  const auto c2 = c1 == std::string::npos ? std::string::npos : item.find(':', c1 + 1);
  if (c2 == std::string::npos) return what;
  double sec = 0.0, dur = 0.0;
  if (!whole_number(item.substr(c1 + 1, c2 - c1 - 1), sec) || !whole_number(item.substr(c2 + 1), dur))
    return what;
  if (!(sec > 0.0 && sec < 1e6)) return "--inject " + item + ": SECONDS must be a number > 0 (and below 1e6)";
  if (!(dur > 0.0 && dur <= 3600.0))
    return "--inject " + item + ": DURATION must be a number > 0 and at most 3600 [s]";
  if (s.n == PauseSchedule::kMaxPauses)
    return "--inject " + item + ": at most " + std::to_string(PauseSchedule::kMaxPauses) + " pause-at faults";
  const auto tick = static_cast<std::uint32_t>(std::llround(sec * rate_hz)) + 1u;
  if (s.n > 0 && tick <= s.ticks[s.n - 1]) return "--inject " + item + ": pause-at times must increase";
  s.ticks[s.n] = tick;
  s.duration_ns[s.n] = static_cast<std::int64_t>(std::llround(dur * 1e9));
  ++s.n;
  return {};
}

// "X,Y,Z..." -> exactly out.size() finite numbers.
template <std::size_t N>
std::string parse_numbers(const char* option, const std::string& text, std::array<double, N>& out) {
  std::array<double, N> v{};
  const char* p = text.c_str();
  for (std::size_t i = 0; i < N; ++i) {
    char* end = nullptr;
    v[i] = std::strtod(p, &end);
    const char want = i + 1 < N ? ',' : '\0';
    if (end == p || *end != want || !std::isfinite(v[i]))
      return std::string(option) + " '" + io::shown(text) + "': expected " + std::to_string(N) +
             " finite numbers separated by commas";
    p = end + 1;
  }
  out = v;
  return {};
}

// --sim-hard-iron-at START:END (with --sim-hard-iron) into e.
std::string parse_hard_iron_schedule(const SimErrorArgs& a, SimSensorErrors& e) {
  const std::string& t = a.hard_iron_at;
  const std::string what = "--sim-hard-iron-at '" + io::shown(t) + "': ";
  if (a.hard_iron.empty()) return what + "needs --sim-hard-iron=X,Y,Z (the offset it switches on and off)";
  const char* p = t.c_str();
  char* end = nullptr;
  const double on = std::strtod(p, &end);
  if (end == p || *end != ':' || !std::isfinite(on)) return what + "expected START:END in seconds";
  p = end + 1;
  const double off = std::strtod(p, &end);
  if (end == p || *end != '\0' || !std::isfinite(off)) return what + "expected START:END in seconds";
  if (!(on >= 0.0 && off > on)) return what + "expected 0 <= START < END";
  e.hard_iron_scheduled = true;
  e.hard_iron_on_s = on;
  e.hard_iron_off_s = off;
  return {};
}

// --sim-temperature START[:END] and --sim-gyro-tempco X,Y,Z into e.
std::string parse_sim_temperature(const SimErrorArgs& a, SimSensorErrors& e) {
  if (!a.gyro_tempco.empty()) {
    std::string err = parse_numbers("--sim-gyro-tempco", a.gyro_tempco, e.gyro_tempco_dps);
    if (!err.empty()) return err;
    for (const double k : e.gyro_tempco_dps)
      if (std::fabs(k) > 1.0)
        return "--sim-gyro-tempco '" + io::shown(a.gyro_tempco) + "': at most 1 deg/s per deg C per axis";
  }
  if (a.temperature.empty()) return {};
  std::string what = "--sim-temperature '" + io::shown(a.temperature) +
                           "': expected START[:END] in deg C, each in [-40, 85] (the chip's operating range)";
  const auto colon = a.temperature.find(':');
  double t0 = 0.0, t1 = 0.0;
  if (!whole_number(a.temperature.substr(0, colon), t0)) return what;
  t1 = t0;
  if (colon != std::string::npos && !whole_number(a.temperature.substr(colon + 1), t1)) return what;
  if (!(t0 >= -40.0 && t0 <= 85.0 && t1 >= -40.0 && t1 <= 85.0)) return what;
  e.temperature_given = true;
  e.temp_start_degC = t0;
  e.temp_end_degC = t1;
  return {};
}

}  // namespace

void add_sim_error_options(CLI::App& app, SimErrorArgs& a) {
  const char* const g = "Simulated sensor errors (sim-*:synthetic; give negative values as --sim-x=-1,2,3)";
  app.add_option("--sim-hard-iron", a.hard_iron, "magnetometer hard iron X,Y,Z [uT] added to the field (sensor frame)")->group(g);
  app.add_option("--sim-soft-iron", a.soft_iron,
                 "magnetometer soft iron A11,A12,A13,A21,...,A33 (row-major): field = A * true field + hard iron")->group(g);
  app.add_option("--sim-hard-iron-at", a.hard_iron_at,
                 "START:END [s]: the --sim-hard-iron offset only for START <= t < END (source time, the rest "
                 "included: "
                 "a magnet attached to the board, then removed); default: all the time")
      ->group(g);
  app.add_option("--sim-gyro-bias", a.gyro_bias, "gyro bias X,Y,Z [deg/s] (default: the synthetic motion's 0.1,-0.15,0.2)")->group(g);
  app.add_option("--sim-acc-offset", a.acc_offset, "accelerometer offset X,Y,Z [m/s^2]")->group(g);
  app.add_option("--sim-acc-scale", a.acc_scale, "accelerometer scale X,Y,Z: acc = scale .* true + offset")->group(g);
  app.add_option(
         "--sim-temperature", a.temperature,
         "die temperature START[:END] [deg C, -40..85]: one value, or a linear ramp from START to END "
         "over the run (--duration, else --synthetic-duration); written to TEMP_OUT as (T - 21) * "
         "333.87 (default 30; any sim device)")
      ->group(g);
  app.add_option("--sim-gyro-tempco", a.gyro_tempco,
                 "gyro zero-rate drift X,Y,Z [deg/s per deg C]: tempco * (T - 25 deg C) is added to the gyro "
                 "(on top of --sim-gyro-bias; any sim device)")
      ->group(g);
}

std::string parse_sim_errors(const SimErrorArgs& a, SimSensorErrors& out) {
  SimSensorErrors e;
  std::string err;
  if (!a.hard_iron.empty() && !(err = parse_numbers("--sim-hard-iron", a.hard_iron, e.hard_iron_uT)).empty()) return err;
  if (!a.soft_iron.empty() && !(err = parse_numbers("--sim-soft-iron", a.soft_iron, e.soft_iron)).empty()) return err;
  if (!a.acc_offset.empty() && !(err = parse_numbers("--sim-acc-offset", a.acc_offset, e.acc_offset_ms2)).empty()) return err;
  if (!a.acc_scale.empty() && !(err = parse_numbers("--sim-acc-scale", a.acc_scale, e.acc_scale)).empty()) return err;
  if (!a.gyro_bias.empty() && !(err = parse_numbers("--sim-gyro-bias", a.gyro_bias, e.gyro_bias_dps)).empty()) return err;
  const auto& s = e.soft_iron;
  const double det = s[0] * (s[4] * s[8] - s[5] * s[7]) - s[1] * (s[3] * s[8] - s[5] * s[6]) + s[2] * (s[3] * s[7] - s[4] * s[6]);
  if (!(std::fabs(det) > 1e-6))
    return "--sim-soft-iron '" + io::shown(a.soft_iron) + "': the matrix is singular";
  if (!a.hard_iron_at.empty() && !(err = parse_hard_iron_schedule(a, e)).empty()) return err;
  if (!(err = parse_sim_temperature(a, e)).empty()) return err;
  for (const double k : e.acc_scale)
    if (!(std::fabs(k) > 1e-3)) return "--sim-acc-scale '" + io::shown(a.acc_scale) + "': a scale of 0";
  e.gyro_bias_given = !a.gyro_bias.empty();
  e.any = !(a.hard_iron.empty() && a.soft_iron.empty() && a.acc_offset.empty() && a.acc_scale.empty() && a.gyro_bias.empty());
  out = e;
  return {};
}

std::string parse_fault_spec(const std::string& spec_in, double rate_hz, FaultSpec& out) {
  const std::string usage =
      "expected drdy-miss:N, drdy-late:N, fail-every:N, stuck-data, stuck-at:SECONDS, mag-overflow, "
      "reset-at:SECONDS, dead-at:SECONDS, mag-dead-at:SECONDS, mag-back-at:SECONDS or "
      "pause-at:SECONDS:DURATION";
  std::string spec = spec_in;
  while (!spec.empty()) {
    const auto comma = spec.find(',');
    const std::string item = spec.substr(0, comma);
    spec = comma == std::string::npos ? std::string() : spec.substr(comma + 1);
    const auto colon = item.find(':');
    const std::string key = item.substr(0, colon);
    if (key == "reset-at" || key == "dead-at" || key == "stuck-at" || key == "mag-dead-at" ||
        key == "mag-back-at") {
      std::string err = parse_chip_fault(item, key, colon, rate_hz, out.schedule);
      if (!err.empty()) return err;
      continue;
    }
    if (key == "pause-at") {
      std::string err = parse_pause(item, rate_hz, out.pauses);
      if (!err.empty()) return err;
      continue;
    }
    long long n = 0;
    if (colon != std::string::npos) {
      char* end = nullptr;
      errno = 0;
      const char* digits = item.c_str() + colon + 1;
      n = std::strtoll(digits, &end, 10);
      if (end == digits || *end != '\0' || n <= 0)
        return "--inject " + io::shown(item) + ": N must be a positive integer";
      if (errno == ERANGE || n > static_cast<long long>(UINT32_MAX))
        return "--inject " + io::shown(item) + ": N must be at most 4294967295";
    }
    if (key == "drdy-miss" && n > 0) out.drdy.miss_every_nth = static_cast<std::uint32_t>(n);
    else if (key == "drdy-late" && n > 0) out.drdy.late_every_nth = static_cast<std::uint32_t>(n);
    else if (key == "fail-every" && n > 0) out.chip.fail_every_nth = static_cast<std::uint32_t>(n);
    else if (key == "stuck-data" && colon == std::string::npos) out.chip.stuck_data = true;
    else if (key == "mag-overflow" && colon == std::string::npos) out.chip.mag_overflow = true;
    else
      return "--inject '" + io::shown(item) + "': " + usage;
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
  apply_pauses();
  return s;
}

// The loop stalls after this read: its clock moves on by the pause (a virtual clock jumps, the
// Linux clock sleeps) while the chip keeps its sample times, so the samples of the pause are never
// read. The chip's data-ready reports them as edges that passed unseen (DataReadyEvent::missed), a
// timer as missed periods.
void SimImuSource::apply_pauses() noexcept {
  if (clock_ == nullptr || pauses_.next >= pauses_.n) return;
  const std::uint32_t tick = sim_.counters().samples;
  if (tick < pauses_.ticks[pauses_.next]) return;
  const std::int64_t d = pauses_.duration_ns[pauses_.next++];
  (void)clock_->sleep_until(clock_->now_ns() + d);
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
  while (faults_.next_stuck < faults_.n_stuck && tick >= faults_.stuck_ticks[faults_.next_stuck]) {
    sim_.faults().stuck_until_reset = true;  // the registers keep this tick's values until a reset
    ++faults_.next_stuck;
  }
  if (faults_.mag_dead_tick != 0 && !faults_.mag_dead && tick >= faults_.mag_dead_tick) {
    faults_.mag_dead = true;
    sim_.inject_mag_power(false);  // the AK8963 alone: the IMU keeps running
  }
  if (faults_.mag_back_tick != 0 && !faults_.mag_back && tick >= faults_.mag_back_tick) {
    faults_.mag_back = true;
    sim_.inject_mag_power(true);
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
    if (cfg.synthetic_motion == "rest") sp.moving = false;
    if (cfg.synthetic_motion == "boat") sp.boat = true;
    if (cfg.synthetic_motion == "poses") sp.poses = 6;
    if (cfg.synthetic_motion == "poses12") sp.poses = 12;
    const SimSensorErrors& e = cfg.sim_errors;
    if (e.hard_iron_scheduled) {  // the synthetic motion's magnet on the board: switched in time
      sp.magnet_offset_uT = e.hard_iron_uT;
      sp.magnet_on_s = e.hard_iron_on_s;
      sp.magnet_off_s = e.hard_iron_off_s;
    } else {
      sp.hard_iron_uT = e.hard_iron_uT;
    }
    sp.soft_iron = e.soft_iron;
    sp.acc_offset_ms2 = e.acc_offset_ms2;
    sp.acc_scale = e.acc_scale;
    if (e.gyro_bias_given)
      for (std::size_t i = 0; i < 3; ++i) sp.gyro_bias_dps[i] = static_cast<float>(e.gyro_bias_dps[i]);
    sim.source = std::make_unique<drivers::SyntheticMotion>(sp);
    description = bus + "synthetic (" + (cfg.synthetic_motion == "default" ? "" : cfg.synthetic_motion + ", ") +
                  "seed " + std::to_string(cfg.synthetic_seed) + ")";
    return {};
  }
  if (cfg.sim_errors.any) return "--sim-*: the simulated sensor errors apply to sim-spi:synthetic and sim-i2c:synthetic only";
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
  drivers::SimConfig sc;
  if (cfg.sim_who_am_i >= 0) sc.who_am_i = static_cast<std::uint8_t>(cfg.sim_who_am_i);
  sc.ak_reset_time_ns = static_cast<std::int64_t>(std::llround(cfg.sim_ak_reset_ms * 1e6));
  sc.host_spi_read_hz = cfg.spi_read_hz;
  sc.spi_max_hz = cfg.sim_spi_max_hz;
  const SimSensorErrors& e = cfg.sim_errors;
  if (e.temperature_given) {
    sc.temperature_degC = static_cast<float>(e.temp_start_degC);
    sc.temperature_end_degC = static_cast<float>(e.temp_end_degC);
    sc.temp_ramp_s = cfg.duration_s > 0.0 ? cfg.duration_s : cfg.synthetic_duration_s;
  }
  for (std::size_t i = 0; i < 3; ++i) sc.gyro_tempco_dps[i] = static_cast<float>(e.gyro_tempco_dps[i]);
  sim.chip = std::make_unique<drivers::SimMpu9250>(*sim.source, clock, sc);
  sim.clock = &clock;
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
  sim.imu = std::make_unique<SimImuSource>(drv, *sim.chip, strobe, sim.faults.schedule, sim.faults.pauses,
                                           sim.clock);
  return *sim.imu;
}

}  // namespace ahrs::firmware::run
