// run::load_config_string on arbitrary TOML, then run::validate. A failure names the file with
// line and column; a success leaves every setting inside its range table (config.hpp) and the
// device/drdy/protocol specs valid; loading is deterministic.
#include <cmath>
#include <string>

#include "ahrs/firmware/run/config.hpp"
#include "fuzz_check.hpp"
#include "targets.hpp"

namespace ahrs::fuzz {

namespace {

namespace run = firmware::run;

void in_range(double v, const run::Range& r, const char* what) {
  const std::string e = run::check_range(v, r);
  AHRS_FUZZ_CHECK(e.empty(), std::string(what) + ": accepted " + e);
}

bool one_of(int v, std::initializer_list<int> allowed) {
  for (int a : allowed)
    if (a == v) return true;
  return false;
}

void check_config(const run::RunConfig& c) {
  namespace rg = run::ranges;
  in_range(c.sample_rate_hz, rg::kSampleRateHz, "sample_rate_hz");
  in_range(c.output_rate_hz, rg::kOutputRateHz, "output rate_hz");
  in_range(c.heartbeat_hz, rg::kHeartbeatHz, "heartbeat_hz");
  in_range(c.duration_s, rg::kDurationS, "duration_s");
  in_range(c.synthetic_duration_s, rg::kSyntheticDurationS, "synthetic_duration_s");
  in_range(c.synthetic_rest_s, rg::kSyntheticRestS, "synthetic_rest_s");
  in_range(c.mavlink_sysid, rg::kMavlinkId, "sysid");
  in_range(c.mavlink_compid, rg::kMavlinkId, "compid");
  in_range(c.sched_fifo_priority, rg::kSchedFifo, "sched_fifo_priority");
  in_range(c.cpu, rg::kCpu, "cpu");
  in_range(c.reopen_backoff_min_s, rg::kBackoffMinS, "reopen_backoff_min_s");
  in_range(c.reopen_backoff_max_s, rg::kBackoffMaxS, "reopen_backoff_max_s");
  AHRS_FUZZ_CHECK(one_of(c.gyro_range_dps, {250, 500, 1000, 2000}), "gyro_range_dps");
  AHRS_FUZZ_CHECK(one_of(c.accel_range_g, {2, 4, 8, 16}), "accel_range_g");
  AHRS_FUZZ_CHECK(one_of(c.dlpf_hz, {5, 10, 20, 41, 92, 184}), "dlpf_hz");
  AHRS_FUZZ_CHECK(one_of(c.baud, {9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600}), "baud");
  AHRS_FUZZ_CHECK(!c.device.path.empty(), "empty device path");
  if (c.device.kind == run::DeviceKind::I2c)
    AHRS_FUZZ_CHECK(c.device.i2c_address >= 0x08 && c.device.i2c_address <= 0x77, "i2c address");
  if (c.drdy.kind == run::DrdyKind::Timer)
    AHRS_FUZZ_CHECK(c.drdy.timer_rate_hz >= 1.0 && c.drdy.timer_rate_hz <= 10000.0, "timer rate");
  for (const std::string& n : c.protocols.names) AHRS_FUZZ_CHECK(run::find_encoder(n) != nullptr, "protocol " + n);
  for (const auto& row : c.mount)
    for (float v : row) AHRS_FUZZ_CHECK(std::isfinite(v), "mount matrix not finite");
}

}  // namespace

int fuzz_run_config(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  // [estimator] params = "FILE" opens FILE: no device or kernel files (an endless /dev/zero).
  for (const char* p : {"/dev", "/proc", "/sys"})
    if (text.find(p) != std::string::npos) return 0;
  const std::string name = "fuzz.toml";
  run::RunConfig cfg;
  const std::string err = run::load_config_string(text, name, cfg);
  if (!err.empty()) {
    AHRS_FUZZ_CHECK(err.rfind(name + ":", 0) == 0, "error does not name the file: '" + err + "'");
    return 0;
  }
  check_config(cfg);
  run::RunConfig again;
  AHRS_FUZZ_CHECK(run::load_config_string(text, name, again).empty(), "second load fails");
  AHRS_FUZZ_CHECK(again.sample_rate_hz == cfg.sample_rate_hz && again.protocols.names == cfg.protocols.names &&
                      again.device.path == cfg.device.path && again.serial == cfg.serial,
                  "second load differs");
  (void)run::validate(cfg);
  return 0;
}

}  // namespace ahrs::fuzz
