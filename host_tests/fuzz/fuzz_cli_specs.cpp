// The command-line spec parsers on the same string: run::parse_device (--device), parse_drdy
// (--drdy), parse_protocols (--protocol) and parse_fault_spec (--inject, at 4, 200 and 1000 Hz).
// An error is a message and leaves the output unchanged; a success is valid, formats back to a spec
// that parses to the same value, and every --inject count is the number that was written.
#include <charconv>
#include <string>
#include <string_view>

#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/encoder.hpp"
#include "ahrs/firmware/run/sim_device.hpp"
#include "fuzz_check.hpp"
#include "targets.hpp"

namespace ahrs::fuzz {

namespace {

namespace run = firmware::run;

const char* kind_name(run::DeviceKind k) {
  switch (k) {
    case run::DeviceKind::SimSpi: return "sim-spi";
    case run::DeviceKind::SimI2c: return "sim-i2c";
    case run::DeviceKind::I2c: return "i2c";
    case run::DeviceKind::Spi: return "spi";
  }
  return "?";
}

void check_device(const std::string& s) {
  run::DeviceSpec d;
  d.path = "unchanged";
  const std::string err = run::parse_device(s, d);
  if (!err.empty()) {
    AHRS_FUZZ_CHECK(d.path == "unchanged", "parse_device changed its output on error");
    return;
  }
  AHRS_FUZZ_CHECK(!d.path.empty(), "parse_device: empty path accepted");
  std::string again = std::string(kind_name(d.kind)) + ":" + d.path;
  if (d.kind == run::DeviceKind::I2c) {
    AHRS_FUZZ_CHECK(d.i2c_address >= 0x08 && d.i2c_address <= 0x77, "parse_device: address");
    again += ":" + std::to_string(d.i2c_address);
  }
  run::DeviceSpec e;
  const std::string err2 = run::parse_device(again, e);
  AHRS_FUZZ_CHECK(err2.empty() && e.kind == d.kind && e.path == d.path && e.i2c_address == d.i2c_address,
                  "parse_device: '" + again + "' (from '" + s + "') does not parse to the same device: " + err2);
}

void check_drdy(const std::string& s) {
  run::DrdySpec d;
  d.chip = "unchanged";
  const std::string err = run::parse_drdy(s, d);
  if (!err.empty()) {
    AHRS_FUZZ_CHECK(d.chip == "unchanged", "parse_drdy changed its output on error");
    return;
  }
  std::string again = "auto";
  if (d.kind == run::DrdyKind::Timer) {
    AHRS_FUZZ_CHECK(d.timer_rate_hz >= 1.0 && d.timer_rate_hz <= 10000.0, "parse_drdy: timer rate");
    char buf[64];
    std::snprintf(buf, sizeof buf, "timer:%.17g", d.timer_rate_hz);
    again = buf;
  } else if (d.kind == run::DrdyKind::Gpio) {
    AHRS_FUZZ_CHECK(!d.chip.empty() && d.chip.find(':') == std::string::npos && d.line <= 1023, "parse_drdy: gpio");
    again = "gpio:" + d.chip + ":" + std::to_string(d.line) + (d.falling ? ":falling" : ":rising");
  }
  run::DrdySpec e;
  const std::string err2 = run::parse_drdy(again, e);
  AHRS_FUZZ_CHECK(err2.empty() && e.kind == d.kind && e.chip == d.chip && e.line == d.line &&
                      e.falling == d.falling && e.timer_rate_hz == d.timer_rate_hz,
                  "parse_drdy: '" + again + "' (from '" + s + "') does not parse to the same: " + err2);
}

void check_protocols(const std::string& s) {
  run::Protocols p;
  p.names = {"unchanged"};
  const std::string err = run::parse_protocols(s, p);
  if (!err.empty()) {
    AHRS_FUZZ_CHECK(p.names.size() == 1 && p.names[0] == "unchanged", "parse_protocols changed its output on error");
    return;
  }
  std::string again;
  for (std::size_t i = 0; i < p.names.size(); ++i) {
    AHRS_FUZZ_CHECK(run::find_encoder(p.names[i]) != nullptr, "parse_protocols: unknown name " + p.names[i]);
    for (std::size_t j = 0; j < i; ++j) AHRS_FUZZ_CHECK(p.names[j] != p.names[i], "parse_protocols: duplicate");
    again += (i ? "," : "") + p.names[i];
  }
  if (p.names.empty()) again = "none";
  run::Protocols q;
  AHRS_FUZZ_CHECK(run::parse_protocols(again, q).empty() && q.names == p.names, "parse_protocols: '" + again + "'");
}

// The decimal count after "key:" when the item is exactly key:DIGITS, else -1 (not checked).
long long plain_count(std::string_view item, std::string_view key) {
  if (item.size() <= key.size() + 1 || item.substr(0, key.size()) != key || item[key.size()] != ':') return -1;
  const std::string_view num = item.substr(key.size() + 1);
  unsigned long long v = 0;
  const auto r = std::from_chars(num.data(), num.data() + num.size(), v);
  if (r.ec == std::errc::result_out_of_range && r.ptr == num.data() + num.size()) return -3;
  if (r.ec != std::errc{} || r.ptr != num.data() + num.size()) return -2;  // not a plain number
  return v > 0xFFFFFFFFull ? -3 : static_cast<long long>(v);
}

void check_faults(const std::string& s, double rate_hz) {
  run::FaultSpec f;
  const std::string err = run::parse_fault_spec(s, rate_hz, f);
  if (!err.empty()) {
    AHRS_FUZZ_CHECK(err.find("--inject") != std::string::npos, "parse_fault_spec error without --inject: " + err);
    return;
  }
  AHRS_FUZZ_CHECK(f.schedule.n_resets <= run::ChipFaultSchedule::kMaxResets, "more resets than kMaxResets");
  for (std::size_t i = 1; i < f.schedule.n_resets; ++i)
    AHRS_FUZZ_CHECK(f.schedule.reset_ticks[i] > f.schedule.reset_ticks[i - 1], "reset ticks do not increase");
  for (std::size_t i = 0; i < f.schedule.n_resets; ++i)
    AHRS_FUZZ_CHECK(f.schedule.reset_ticks[i] >= 1, "reset tick 0");
  // The last item of each key sets the value: every count taken must be the one written.
  std::size_t start = 0;
  struct Count {
    const char* key;
    std::uint32_t got;
    long long want = -1;
  } counts[] = {{"drdy-miss", f.drdy.miss_every_nth}, {"drdy-late", f.drdy.late_every_nth},
                {"fail-every", f.chip.fail_every_nth}};
  while (start <= s.size()) {
    std::size_t c = s.find(',', start);
    if (c == std::string::npos) c = s.size();
    const std::string_view item(s.data() + start, c - start);
    for (Count& k : counts) {
      const long long v = plain_count(item, k.key);
      if (v != -1) k.want = v;
    }
    start = c + 1;
  }
  for (const Count& k : counts) {
    if (k.want == -1 || k.want == -2) continue;  // absent, or a form this check does not read (+5, " 5")
    AHRS_FUZZ_CHECK(k.want != -3, std::string(k.key) + ": a count above 2^32-1 accepted in '" + s + "' (taken as " +
                                      std::to_string(k.got) + ")");
    AHRS_FUZZ_CHECK(k.got == static_cast<std::uint64_t>(k.want),
                    std::string(k.key) + ": wrote " + std::to_string(k.want) + ", took " + std::to_string(k.got));
  }
}

}  // namespace

int fuzz_cli_specs(const std::uint8_t* data, std::size_t size) {
  const std::string s(reinterpret_cast<const char*>(data), size);
  check_device(s);
  check_drdy(s);
  check_protocols(s);
  for (double rate : {4.0, 200.0, 1000.0}) check_faults(s, rate);
  return 0;
}

}  // namespace ahrs::fuzz
