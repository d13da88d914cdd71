// `ahrs run` configuration: TOML file parsing with file:line:column errors, device/drdy specs.
#include "ahrs/firmware/run/config.hpp"

#include "ahrs/core/estimator_params.hpp"
#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/drivers/mpu9250_registers.hpp"

#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/shown.hpp"
#include "ahrs/firmware/io/text_escape.hpp"
#include "ahrs/firmware/io/toml_precheck.hpp"
#include "ahrs/firmware/run/telemetry.hpp"

#include "ahrs/firmware/io/toml.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>

#include <cmath>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <map>
#include <sstream>

namespace ahrs::firmware::run {

namespace {

std::string trim(std::string s) {
  const auto b = s.find_first_not_of(" \t");
  const auto e = s.find_last_not_of(" \t");
  return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}

bool parse_double(const std::string& s, double& v) {
  if (s.empty()) return false;
  char* end = nullptr;
  v = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && std::isfinite(v);
}

bool parse_ulong(const std::string& s, unsigned long& v, int base = 10) {
  if (s.empty() || s[0] == '-' || s[0] == '+') return false;
  char* end = nullptr;
  v = std::strtoul(s.c_str(), &end, base);
  return end == s.c_str() + s.size();
}

std::string fmt_num(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

std::string where(const std::string& file, const toml::source_region& r) { return io::toml_where(file, r); }

using io::shown;  // every value of the user's in a message goes through it

// One key's handler: checks the node and stores the value, or returns an error (without location).
using Handler = std::function<std::string(const toml::node&)>;

// A TOML integer or float as a double; false for anything else.
bool as_number(const toml::node& n, double& v) {
  if (auto i = n.value_exact<std::int64_t>()) {
    v = static_cast<double>(*i);
    return true;
  }
  if (auto f = n.value_exact<double>()) {
    v = *f;
    return true;
  }
  return false;
}

Handler number(double& dst, double lo, double hi, bool lo_open = false) {
  return [&dst, lo, hi, lo_open](const toml::node& n) -> std::string {
    double v = 0.0;
    if (!as_number(n, v)) return "expected a number";
    std::string e = check_range(v, Range{lo, hi, lo_open});
    if (e.empty()) dst = v;
    return e;
  };
}

Handler number(double& dst, const Range& r) { return number(dst, r.lo, r.hi, r.lo_open); }

Handler integer(int& dst, const Range& r) {
  return [&dst, r](const toml::node& n) -> std::string {
    auto i = n.value_exact<std::int64_t>();
    if (!i) return "expected an integer";
    std::string e = check_range(static_cast<double>(*i), r);
    if (e.empty()) dst = static_cast<int>(*i);
    return e;
  };
}

Handler one_of(int& dst, std::vector<int> allowed) {
  return [&dst, allowed](const toml::node& n) -> std::string {
    auto i = n.value_exact<std::int64_t>();
    std::string list;
    for (int a : allowed) list += (list.empty() ? "" : ", ") + std::to_string(a);
    if (!i) return "expected an integer, one of {" + list + "}";
    for (int a : allowed)
      if (*i == a) {
        dst = a;
        return {};
      }
    return std::to_string(*i) + " is not one of {" + list + "}";
  };
}

Handler boolean(bool& dst) {
  return [&dst](const toml::node& n) -> std::string {
    auto b = n.value_exact<bool>();
    if (!b) return "expected true or false";
    dst = *b;
    return {};
  };
}

Handler string_with(std::function<std::string(const std::string&)> f) {
  return [f](const toml::node& n) -> std::string {
    auto s = n.value_exact<std::string>();
    if (!s) return "expected a string";
    return f(*s);
  };
}

Handler string(std::string& dst) {
  return string_with([&dst](const std::string& s) {
    dst = s;
    return std::string();
  });
}

template <typename E>
Handler choice(E& dst, std::vector<std::pair<std::string, E>> options) {
  return string_with([&dst, options](const std::string& s) -> std::string {
    std::string list;
    for (const auto& [name, val] : options) {
      if (s == name) {
        dst = val;
        return {};
      }
      list += (list.empty() ? "\"" : ", \"") + name + "\"";
    }
    return "\"" + shown(s) + "\" is not one of " + list;
  });
}

Handler mat3(Mat3f& dst) {
  return [&dst](const toml::node& n) -> std::string {
    const toml::array* a = n.as_array();
    if (!a || a->size() != 3) return "expected 3 rows of 3 numbers";
    Mat3f m{};
    for (std::size_t i = 0; i < 3; ++i) {
      const toml::array* row = (*a)[i].as_array();
      if (!row || row->size() != 3) return "row " + std::to_string(i) + ": expected 3 numbers";
      for (std::size_t j = 0; j < 3; ++j) {
        double d = 0.0;
        std::string e = number(d, -1.0, 1.0)((*row)[j]);
        if (!e.empty()) return "row " + std::to_string(i) + " column " + std::to_string(j) + ": " + e;
        m[i][j] = static_cast<float>(d);
      }
    }
    // A rotation: orthonormal rows, determinant +1.
    for (std::size_t i = 0; i < 3; ++i)
      for (std::size_t j = 0; j < 3; ++j) {
        double dot = 0.0;
        for (std::size_t k = 0; k < 3; ++k) dot += static_cast<double>(m[i][k]) * static_cast<double>(m[j][k]);
        if (std::fabs(dot - (i == j ? 1.0 : 0.0)) > 1e-3)
          return "not a rotation matrix (rows must be orthonormal within 1e-3)";
      }
    auto e = [&m](std::size_t i, std::size_t j) { return static_cast<double>(m[i][j]); };
    const double det = e(0, 0) * (e(1, 1) * e(2, 2) - e(1, 2) * e(2, 1)) -
                       e(0, 1) * (e(1, 0) * e(2, 2) - e(1, 2) * e(2, 0)) +
                       e(0, 2) * (e(1, 0) * e(2, 1) - e(1, 1) * e(2, 0));
    if (det < 0.0) return "determinant is -1 (a reflection, not a rotation)";
    dst = m;
    return {};
  };
}

using Section = std::map<std::string, Handler>;

std::string apply(const toml::table& root, const std::string& file, std::map<std::string, Section>& schema) {
  for (auto&& [key, node] : root) {
    const std::string name(key.str());
    auto sec = schema.find(name);
    if (sec == schema.end()) {
      std::string list;
      for (const auto& [s, _] : schema) list += (list.empty() ? "" : ", ") + s;
      return where(file, key.source()) + ": unknown section [" + shown(name) + "] (known: " + list + ")";
    }
    const toml::table* t = node.as_table();
    if (!t) return where(file, key.source()) + ": '" + name + "' must be a table [" + name + "]";
    for (auto&& [k, v] : *t) {
      const std::string kn(k.str());
      auto h = sec->second.find(kn);
      if (h == sec->second.end()) {
        std::string list;
        for (const auto& [s, _] : sec->second) list += (list.empty() ? "" : ", ") + s;
        return where(file, k.source()) + ": unknown key '" + name + "." + shown(kn) + "' (known in [" + name +
               "]: " + list + ")";
      }
      std::string e = h->second(v);
      if (!e.empty()) return where(file, v.source()) + ": " + name + "." + kn + ": " + e;
    }
  }
  return {};
}

// A number inside a parameter table's range (core/param_table.hpp; the params files read the same).
Handler param_number(float& dst, const core::ParamRange& r) {
  return [&dst, r](const toml::node& n) -> std::string {
    double v = 0.0;
    if (!as_number(n, v)) return "expected a number";
    if (!core::in_range(v, r)) {
      char range[64];
      core::format_range(r, range, sizeof range);
      return fmt_num(v) + " is out of range " + range;
    }
    dst = static_cast<float>(v);
    return {};
  };
}

Handler param_vec3(core::Vec3f& dst, const core::ParamRange& r) {
  return [&dst, r](const toml::node& n) -> std::string {
    const toml::array* a = n.as_array();
    if (!a || a->size() != 3) return "expected an array of 3 numbers";
    core::Vec3f v{};
    for (std::size_t i = 0; i < 3; ++i) {
      std::string e = param_number(v[i], r)((*a)[i]);
      if (!e.empty()) return "element " + std::to_string(i) + ": " + e;
    }
    dst = v;
    return {};
  };
}

// A Choice parameter by name; `except` is a name the run config does not take.
template <class B>
Handler param_choice(B& block, const core::ParamField<B>& f, const char* except) {
  return string_with([&block, &f, except](const std::string& s) -> std::string {
    std::string list;
    for (const core::ParamChoice& c : f.choices) {
      if (except != nullptr && std::string_view(c.name) == except) continue;
      if (s == c.name) {
        f.set_choice(block, c.value);
        return {};
      }
      list += (list.empty() ? "\"" : ", \"") + std::string(c.name) + "\"";
    }
    return "\"" + shown(s) + "\" is not one of " + list;
  });
}

// [estimator]: the estimator kind and every parameter of core::EstimatorParams, from the
// estimators' tables: the EKF's keys as they are (`sigma_g_rads`, `kp`), gyro_bias_<key> and
// robust_<key> (ParamSection::config_prefix).
Section estimator_section(RunConfig& c) {
  core::EstimatorParams& ep = c.estimator;
  Section e = {
      {"params", [](const toml::node&) { return std::string(); }},  // handled before the others
      {"mag_hold", boolean(c.mag_hold)},
      {"bias_learning", boolean(c.bias_learning)},
      {"kind", string_with([&ep](const std::string& v) -> std::string {
         if (core::parse_estimator_kind(v, ep.kind)) return {};
         return "\"" + shown(v) + "\" is not one of " + std::string(core::estimator_kind_names());
       })},
  };
  core::for_each_param_section(ep, [&e](const auto& sec, auto& block) {
    for (const auto& f : sec.fields) {
      const std::string key = std::string(sec.config_prefix) + f.key;
      switch (f.type) {
        case core::ParamType::Number:
          e[key] = param_number(block.*f.num, f.range);
          break;
        case core::ParamType::Vec3:
          e[key] = param_vec3(block.*f.vec, f.range);
          break;
        case core::ParamType::Flag:
          e[key] = boolean(block.*f.flag);
          break;
        // the offline regulator needs two passes over a recording: tools only
        case core::ParamType::Choice:
          e[key] = param_choice(block, f, "offline");
          break;
      }
    }
  });
  return e;
}

Section device_section(RunConfig& c) {
  return {
      {"device", string_with([&c](const std::string& v) { return parse_device(v, c.device); })},
      {"drdy", string_with([&c](const std::string& v) { return parse_drdy(v, c.drdy); })},
      {"sample_rate_hz",
       [&c](const toml::node& n) -> std::string {
         double v = 0.0;
         std::string e = number(v, ranges::kSampleRateHz)(n);
         if (e.empty()) e = check_chip_rate(v);
         if (e.empty()) c.sample_rate_hz = v;
         return e;
       }},
      {"gyro_range_dps", one_of(c.gyro_range_dps, {250, 500, 1000, 2000})},
      {"accel_range_g", one_of(c.accel_range_g, {2, 4, 8, 16})},
      {"dlpf_hz", one_of(c.dlpf_hz, {5, 10, 20, 41, 92, 184})},
      {"spi_read_hz",
       [&c](const toml::node& n) -> std::string {
         double v = 0.0;
         std::string e = number(v, ranges::kSpiReadHz)(n);
         if (e.empty()) c.spi_read_hz = static_cast<std::uint32_t>(v);
         return e.empty() ? e : e + " (the MPU-9250 reads sensor registers at up to 20 MHz, PS §7.5)";
       }},
      {"synthetic_duration_s", number(c.synthetic_duration_s, ranges::kSyntheticDurationS)},
      {"synthetic_rest_s", number(c.synthetic_rest_s, ranges::kSyntheticRestS)},
      {"synthetic_motion", [&c](const toml::node& n) -> std::string {
         const auto v = n.value_exact<std::string>();
         if (!v) return "expected a string";
         std::string e = check_synthetic_motion(*v);
         if (e.empty()) c.synthetic_motion = *v;
         return e;
       }},
      {"calibration", string(c.calibration_file)},  // relative to the config file (load_config_string)
      {"synthetic_seed",
       [&c](const toml::node& n) -> std::string {
         auto i = n.value_exact<std::int64_t>();
         if (!i || *i < 0) return "expected a non-negative integer";
         c.synthetic_seed = static_cast<std::uint64_t>(*i);
         return {};
       }},
  };
}

// The keys of [output] that are not about the single output (also [telemetry]).
Section telemetry_keys(RunConfig& c) {
  return {
      {"rate_hz",
       [&c](const toml::node& n) {
         c.output_rate_given = true;
         return number(c.output_rate_hz, ranges::kOutputRateHz)(n);
       }},
      {"attitude",
       choice(c.attitude, {{"compensated", AttitudeSource::Compensated}, {"raw", AttitudeSource::Raw}})},
      {"reopen_backoff_min_s", number(c.reopen_backoff_min_s, ranges::kBackoffMinS)},
      {"reopen_backoff_max_s", number(c.reopen_backoff_max_s, ranges::kBackoffMaxS)},
      {"web", string_with([&c](const std::string& v) {
         ListenAddress a;
         std::string e = parse_listen_address(v, a);
         if (e.empty()) c.web = a;
         return e;
       })},
      {"web_root", string(c.web_root)},
  };
}

// One [[output]] table: protocols = ["mavlink", ...] (or "mavlink,nmea"), to = "TRANSPORT", rate_hz.
std::string output_table(const toml::table& t, const std::string& file, OutputSpec& o) {
  o.origin = where(file, t.source()) + " [[output]]";
  bool have_to = false, have_protocols = false;
  for (auto&& [k, v] : t) {
    const std::string kn(k.str());
    const std::string at = where(file, v.source()) + ": output." + kn + ": ";
    if (kn == "protocols") {
      std::string list;
      if (auto str = v.value_exact<std::string>()) {
        list = *str;
      } else if (const toml::array* a = v.as_array()) {
        for (auto&& item : *a) {
          auto name = item.value_exact<std::string>();
          if (!name)
            return at + "expected an array of protocol names (strings), e.g. [\"mavlink\", \"nmea\"]";
          list += (list.empty() ? "" : ",") + *name;
        }
      } else {
        return at + "expected an array of protocol names, e.g. [\"mavlink\", \"nmea\"]";
      }
      Protocols p;
      std::string e = list.empty() ? std::string("empty: name at least one of ") + encoder_names()
                                   : parse_protocols(list, p);
      if (e.empty() && !p.any()) e = "none is not an output (remove the [[output]] table)";
      if (!e.empty()) return at + e;
      o.protocols = p.names;
      have_protocols = true;
    } else if (kn == "to") {
      auto str = v.value_exact<std::string>();
      if (!str) return at + "expected a string, e.g. \"udp:127.0.0.1:14550\"";
      if (std::string e = parse_transport(*str, o.to); !e.empty()) return at + e;
      o.to_text = *str;
      have_to = true;
    } else if (kn == "rate_hz") {
      if (std::string e = number(o.rate_hz, ranges::kOutputRateHz)(v); !e.empty()) return at + e;
    } else {
      return where(file, k.source()) + ": unknown key 'output." + shown(kn) +
             "' in [[output]] (known: protocols, to, rate_hz)";
    }
  }
  if (!have_protocols) return o.origin + ": protocols = [...] is missing (e.g. protocols = [\"mavlink\"])";
  if (!have_to) return o.origin + ": to = \"TRANSPORT\" is missing (e.g. to = \"udp:127.0.0.1:14550\")";
  return {};
}

// [[output]] tables: taken out of `root` (the other sections are applied by the schema).
std::string output_tables(toml::table& root, const std::string& file, RunConfig& c) {
  toml::node* n = root.get("output");
  if (n == nullptr || !n->is_array()) return {};
  const toml::array& a = *n->as_array();
  std::vector<OutputSpec> list;
  for (auto&& item : a) {
    const toml::table* t = item.as_table();
    if (t == nullptr)
      return where(file, item.source()) + ": output: expected [[output]] tables or one [output] table";
    OutputSpec o;
    if (std::string e = output_table(*t, file, o); !e.empty()) return e;
    list.push_back(o);
  }
  if (list.size() > kMaxOutputs)
    return where(file, a.source()) + ": " + std::to_string(list.size()) + " [[output]] tables: at most " +
           std::to_string(kMaxOutputs);
  c.outputs = list;
  root.erase("output");
  return {};
}

std::map<std::string, Section> make_schema(RunConfig& c) {
  std::map<std::string, Section> s;
  s["device"] = device_section(c);
  s["output"] = telemetry_keys(c);
  s["output"]["protocol"] =
      string_with([&c](const std::string& v) { return parse_protocols(v, c.protocols); });
  s["output"]["serial"] = string(c.serial);
  s["output"]["baud"] = one_of(c.baud, {9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600});
  // [telemetry]: the run-wide output keys of [output] for a file that lists its outputs as
  // [[output]] tables (TOML cannot have both an [output] table and [[output]] tables).
  s["telemetry"] = telemetry_keys(c);
  s["mavlink"] = {
      {"sysid", integer(c.mavlink_sysid, ranges::kMavlinkId)},
      {"compid", integer(c.mavlink_compid, ranges::kMavlinkId)},
      {"heartbeat_hz", number(c.heartbeat_hz, ranges::kHeartbeatHz)},
      {"highres_imu", boolean(c.mavlink_highres_imu)},
  };
  s["nmea"] = {
      {"xdr", boolean(c.nmea_xdr)},
      {"rot", boolean(c.nmea_rot)},
  };
  s["signalk"] = {
      {"label", string_with([&c](const std::string& v) {
         std::string e = check_signalk_label(v);
         if (e.empty()) c.signalk_label = v;
         return e;
       })},
  };
  s["mount"] = {{"matrix", mat3(c.mount)}};
  s["heading"] = {
      {"declination_deg", [&c](const toml::node& n) -> std::string {
         double v = 0.0;
         if (!as_number(n, v))
           return "expected a number of degrees (east positive, west negative), e.g. 12.5 or -3.2";
         std::string e = check_declination(v);
         if (e.empty()) c.declination = core::Declination{true, v};
         return e;
       }},
  };
  s["realtime"] = {
      {"sched_fifo_priority", integer(c.sched_fifo_priority, ranges::kSchedFifo)},
      {"mlockall", boolean(c.mlockall)},
      {"cpu", integer(c.cpu, ranges::kCpu)},
  };
  s["recording"] = {
      {"record", string(c.record)},
      {"estimates", string(c.estimates)},
      {"on_error", choice(c.stop_on_record_error, {{"continue", false}, {"stop", true}})},
  };
  s["run"] = {
      {"duration_s", number(c.duration_s, ranges::kDurationS)},
      {"realtime", boolean(c.realtime)},
  };
  s["estimator"] = estimator_section(c);
  s["calibration"] = {
      {"learn_mag", boolean(c.learn_mag)},
  };
  return s;
}

}  // namespace

std::string parse_device(const std::string& text, DeviceSpec& out) {
  const std::string usage =
      "expected sim-spi:REC.csv[.gz], sim-i2c:REC.csv[.gz], sim-spi:synthetic, sim-i2c:synthetic, "
      "i2c:/dev/i2c-N:ADDR or spi:/dev/spidevB.C";
  const std::string dev = "device '" + shown(text) + "': ";
  const auto colon = text.find(':');
  if (colon == std::string::npos || colon + 1 >= text.size()) return dev + usage;
  const std::string kind = text.substr(0, colon);
  std::string rest = text.substr(colon + 1);
  DeviceSpec d;
  d.path = rest;
  if (kind == "sim-spi") {
    d.kind = DeviceKind::SimSpi;
  } else if (kind == "sim-i2c") {
    d.kind = DeviceKind::SimI2c;
  } else if (kind == "spi") {
    d.kind = DeviceKind::Spi;
  } else if (kind == "i2c") {
    d.kind = DeviceKind::I2c;
    const auto c2 = rest.rfind(':');
    if (c2 == std::string::npos) return dev + "i2c needs an address, e.g. i2c:/dev/i2c-1:0x68";
    unsigned long addr = 0;
    const std::string a = rest.substr(c2 + 1);
    const bool hex = a.size() > 2 && a[0] == '0' && (a[1] == 'x' || a[1] == 'X');
    if (!parse_ulong(hex ? a.substr(2) : a, addr, hex ? 16 : 10) || addr < 0x08 || addr > 0x77)
      return dev + "I2C address '" + shown(a) + "' is not in [0x08, 0x77] (MPU-9250: 0x68 or 0x69)";
    d.path = rest.substr(0, c2);
    d.i2c_address = static_cast<std::uint8_t>(addr);
  } else {
    return dev + "unknown kind '" + shown(kind) + "'; " + usage;
  }
  if (d.path.empty()) return dev + "empty path; " + usage;
  out = d;
  return {};
}

std::string parse_drdy(const std::string& text, DrdySpec& out) {
  const std::string usage = "expected gpio:CHIP:LINE[:falling|:rising], timer:RATE_HZ or auto";
  const std::string drdy = "drdy '" + shown(text) + "': ";
  DrdySpec d;
  if (text == "auto") {
    out = d;
    return {};
  }
  if (text.rfind("timer:", 0) == 0) {
    d.kind = DrdyKind::Timer;
    if (!parse_double(text.substr(6), d.timer_rate_hz) || d.timer_rate_hz < 1.0 || d.timer_rate_hz > 10000.0)
      return drdy + "timer rate must be a number in [1, 10000] Hz";
    out = d;
    return {};
  }
  if (text.rfind("gpio:", 0) == 0) {
    d.kind = DrdyKind::Gpio;
    std::string rest = text.substr(5);
    std::vector<std::string> parts;
    std::string cur;
    for (char ch : rest) {
      if (ch == ':') {
        parts.push_back(cur);
        cur.clear();
      } else {
        cur += ch;
      }
    }
    parts.push_back(cur);
    if (parts.size() < 2 || parts.size() > 3 || parts[0].empty()) return drdy + usage;
    unsigned long line = 0;
    if (!parse_ulong(parts[1], line) || line > 1023)
      return drdy + "line '" + shown(parts[1]) + "' is not an integer in [0, 1023]";
    d.chip = parts[0];
    d.line = static_cast<unsigned>(line);
    if (parts.size() == 3) {
      if (parts[2] == "falling") d.falling = true;
      else if (parts[2] != "rising")
        return drdy + "edge '" + shown(parts[2]) + "' is not falling or rising";
    }
    out = d;
    return {};
  }
  return drdy + usage;
}

std::string parse_listen_address(const std::string& text, ListenAddress& out) {
  const std::string web = "web '" + shown(text) + "': ";
  std::string usage =
      web +
      "expected ADDR:PORT, e.g. 127.0.0.1:8080 (ADDR an IPv4 address, [IPv6 address] or localhost; "
      "0.0.0.0 = every interface; PORT 0..65535, 0 = any free port)";
  const auto colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 >= text.size()) return usage;
  std::string host = text.substr(0, colon);
  const std::string port = text.substr(colon + 1);
  unsigned long p = 0;
  if (!parse_ulong(port, p) || port.size() > 5 || p > 65535)
    return web + "port '" + shown(port) + "' is not an integer in [0, 65535]";
  unsigned char buf[sizeof(in6_addr)];
  if (host == "localhost") {
    host = "127.0.0.1";
  } else if (host.front() == '[' && host.back() == ']' && host.size() > 2) {
    host = host.substr(1, host.size() - 2);
    if (inet_pton(AF_INET6, host.c_str(), buf) != 1)
      return web + "'" + shown(host) + "' is not an IPv6 address; " + usage;
  } else if (inet_pton(AF_INET, host.c_str(), buf) != 1) {
    return web + "'" + shown(host) +
           "' is not an IPv4 address (a.b.c.d; names other than localhost are "
           "not looked up); " +
           usage;
  }
  out.host = host;
  out.port = static_cast<std::uint16_t>(p);
  return {};
}

std::string parse_protocols(const std::string& text, Protocols& out) {
  Protocols p;
  std::string cur;
  std::vector<std::string> items;
  for (char ch : text + ",") {
    if (ch == ',') {
      items.push_back(trim(cur));
      cur.clear();
    } else {
      cur += ch;
    }
  }
  for (const std::string& it : items) {
    if (it == "none" && items.size() == 1) return out = p, std::string();
    if (find_encoder(it) == nullptr)
      return "protocol '" + shown(it) + "' is not one of " + encoder_names() + " (comma-separated), or none";
    if (!p.has(it)) p.names.push_back(it);
  }
  out = p;
  return {};
}

std::string_view to_string(TransportKind k) noexcept {
  switch (k) {
    case TransportKind::Udp:
      return "udp";
    case TransportKind::UdpIn:
      return "udpin";
    case TransportKind::TcpIn:
      return "tcpin";
    case TransportKind::Tcp:
      return "tcp";
    case TransportKind::Serial:
      return "serial";
    case TransportKind::File:
      return "file";
    case TransportKind::Stdout:
      return "stdout";
    case TransportKind::Path:
      return "path";
  }
  return "unknown";
}

namespace {

constexpr const char* kTransportForms =
    "udp:HOST:PORT, udpin:ADDR:PORT, tcpin:ADDR:PORT, tcp:HOST:PORT, serial:PATH[:BAUD], file:PATH or - "
    "(stdout)";

// "HOST:PORT" of a socket transport: HOST an IPv4 address, [IPv6 address] or localhost.
std::string parse_host_port(const std::string& kind, const std::string& rest, bool listen, TransportSpec& t) {
  const std::string example = listen ? kind + ":127.0.0.1:10110" : kind + ":127.0.0.1:14550";
  const auto colon = rest.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 >= rest.size())
    return kind + ": expected " + kind + (listen ? ":ADDR:PORT" : ":HOST:PORT") + ", e.g. " + example;
  std::string host = rest.substr(0, colon);
  const std::string port = rest.substr(colon + 1);
  unsigned long p = 0;
  const unsigned long lo = listen ? 0 : 1;
  if (!parse_ulong(port, p) || port.size() > 5 || p > 65535 || p < lo)
    return kind + ": port '" + shown(port) + "' is not an integer in [" + std::to_string(lo) + ", 65535]" +
           (listen ? " (0 = a free port, said at start-up)" : "");
  unsigned char buf[sizeof(in6_addr)];
  if (host == "localhost") {
    host = "127.0.0.1";
  } else if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
    if (inet_pton(AF_INET6, host.c_str(), buf) != 1)
      return kind + ": '" + shown(host) + "' is not an IPv6 address";
  } else if (inet_pton(AF_INET, host.c_str(), buf) != 1) {
    return kind + ": '" + shown(host) +
           "' is not an IPv4 address a.b.c.d, [IPv6 address] or localhost (names are not looked up), e.g. " +
           example;
  }
  if (!listen && (host == "0.0.0.0" || host == "::"))
    return kind + ": " + host + " is not a destination (" +
           (kind == "udp" ? "to listen use udpin:" : "to serve use tcpin:") + host + ":PORT)";
  t.host = host;
  t.port = static_cast<std::uint16_t>(p);
  return {};
}

}  // namespace

std::string parse_transport(const std::string& text, TransportSpec& out) {
  const std::string head = "transport '" + shown(text) + "': ";
  TransportSpec t;
  if (text == "-") {
    t.kind = TransportKind::Stdout;
    out = t;
    return {};
  }
  const auto colon = text.find(':');
  if (colon == std::string::npos) return head + "expected " + kTransportForms;
  const std::string kind = text.substr(0, colon), rest = text.substr(colon + 1);
  std::string e;
  if (kind == "udp" || kind == "tcp" || kind == "udpin" || kind == "tcpin") {
    t.kind = kind == "udp"     ? TransportKind::Udp
             : kind == "tcp"   ? TransportKind::Tcp
             : kind == "udpin" ? TransportKind::UdpIn
                               : TransportKind::TcpIn;
    e = parse_host_port(kind, rest, kind == "udpin" || kind == "tcpin", t);
  } else if (kind == "serial") {
    t.kind = TransportKind::Serial;
    t.path = rest;
    const auto c2 = rest.rfind(':');
    if (c2 != std::string::npos) {
      unsigned long b = 0;
      if (!parse_ulong(rest.substr(c2 + 1), b) || b > 4000000)
        return head + "baud '" + shown(rest.substr(c2 + 1)) +
               "' is not a number (serial:PATH[:BAUD], e.g. serial:/dev/ttyAMA0:115200)";
      t.baud = static_cast<int>(b);
      t.path = rest.substr(0, c2);
      static constexpr int kBauds[] = {1200,    2400,    4800,    9600,    19200,   38400,   57600,
                                       115200,  230400,  460800,  500000,  576000,  921600,  1000000,
                                       1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000};
      bool ok = false;
      for (int v : kBauds) ok = ok || v == t.baud;
      if (!ok)
        return head + "baud " + std::to_string(b) +
               " is not a supported rate (1200 .. 4000000: 9600 57600 115200 230400 460800 921600 ...)";
    }
    if (t.path.empty())
      e = "serial: the device path is empty (serial:PATH[:BAUD], e.g. serial:/dev/ttyAMA0:115200)";
  } else if (kind == "file") {
    t.kind = TransportKind::File;
    t.path = rest;
    if (t.path.empty()) e = "file: the path is empty (file:PATH)";
  } else {
    return head + "unknown transport '" + shown(kind) + "'; expected " + kTransportForms;
  }
  if (!e.empty()) return head + e;
  out = t;
  return {};
}

std::string parse_output(const std::string& text, OutputSpec& out) {
  const std::string head = "'" + shown(text) + "': ";
  const auto at = text.find('@');
  if (at == std::string::npos || at == 0 || at + 1 >= text.size())
    return head +
           "expected PROTOCOLS[/RATE_HZ]@TRANSPORT, e.g. mavlink@udp:127.0.0.1:14550 or "
           "nmea/10@tcpin:127.0.0.1:10110";
  std::string protos = text.substr(0, at);
  OutputSpec o;
  if (const auto slash = protos.find('/'); slash != std::string::npos) {
    const std::string rate = protos.substr(slash + 1);
    double hz = 0.0;
    if (!parse_double(rate, hz)) return head + "rate '" + shown(rate) + "' is not a number of Hz";
    if (std::string e = check_range(hz, ranges::kOutputRateHz); !e.empty()) return head + "rate: " + e;
    o.rate_hz = hz;
    protos.resize(slash);
  }
  Protocols p;
  if (std::string e = parse_protocols(protos, p); !e.empty()) return head + e;
  if (!p.any()) return head + "none is not an output (leave the --output away)";
  o.protocols = p.names;
  if (std::string e = parse_transport(text.substr(at + 1), o.to); !e.empty()) return head + e;
  o.to_text = text.substr(at + 1);
  out = o;
  return {};
}

std::vector<OutputSpec> effective_outputs(const RunConfig& cfg) {
  std::vector<OutputSpec> list = cfg.outputs;
  if (list.empty() && cfg.protocols.any()) {
    OutputSpec o;
    o.protocols = cfg.protocols.names;
    o.to.kind = TransportKind::Path;
    o.to.path = cfg.serial;
    o.to.baud = cfg.baud;
    o.to_text = cfg.serial;
    o.origin = "--serial";
    list.push_back(o);
  }
  for (OutputSpec& o : list)
    if (o.rate_hz <= 0.0) o.rate_hz = cfg.output_rate_hz;
  return list;
}

std::string load_config_string(const std::string& toml_text, const std::string& source_name, RunConfig& cfg) {
  toml::table root;
  if (std::string err; !io::parse_toml(source_name, toml_text, root, err)) return err;
  RunConfig work = cfg;
  // [estimator] params = "FILE": a parameter file of `ahrs tune` is the base; the other
  // [estimator] keys of this file then override single values.
  if (const toml::node* pn = root.at_path("estimator.params").node()) {
    auto ps = pn->value_exact<std::string>();
    if (!ps) return where(source_name, pn->source()) + ": estimator.params: expected a string (a parameter file path)";
    std::string path = *ps;
    if (!path.empty() && path[0] != '/') {
      const auto slash = source_name.rfind('/');
      if (slash != std::string::npos) path = source_name.substr(0, slash + 1) + path;
    }
    std::string perr;
    if (!path.empty() && !io::load_params_file(path, work.estimator, perr))
      return where(source_name, pn->source()) + ": estimator.params: " + perr;
    work.params_file = path;
  }
  if (std::string oerr = output_tables(root, source_name, work); !oerr.empty()) return oerr;
  auto schema = make_schema(work);
  std::string err = apply(root, source_name, schema);
  if (!err.empty()) return err;
  // [device] calibration = "FILE": relative to this file, as estimator.params.
  if (root.at_path("device.calibration").node() != nullptr && !work.calibration_file.empty() &&
      work.calibration_file[0] != '/') {
    const auto slash = source_name.rfind('/');
    if (slash != std::string::npos) work.calibration_file = source_name.substr(0, slash + 1) + work.calibration_file;
  }
  cfg = work;
  return {};
}

std::string load_config_file(const std::string& path, RunConfig& cfg) {
  std::string text, err;
  if (!io::read_text_file(path, text, err)) return "config " + err;
  return load_config_string(text, path, cfg);
}

std::string check_range(double v, const Range& r) {
  const bool below = r.lo_open ? !(v > r.lo) : !(v >= r.lo);
  if (!std::isfinite(v) || below || v > r.hi)
    return fmt_num(v) + " is out of range " + (r.lo_open ? "(" : "[") + fmt_num(r.lo) + ", " + fmt_num(r.hi) + "]";
  return {};
}

std::string check_signalk_label(std::string_view label) {
  if (label.empty()) return "expected a non-empty source label (e.g. \"ahrs\")";
  if (label.size() > kSignalkMaxLabel)
    return "the label is " + std::to_string(label.size()) + " bytes long, at most " + std::to_string(kSignalkMaxLabel) +
           " are allowed";
  if (!io::valid_utf8(label)) return "the label is not valid UTF-8";
  return {};
}

std::string check_declination(double deg) {
  const Range& r = ranges::kDeclinationDeg;
  if (std::isfinite(deg) && deg >= r.lo && deg <= r.hi) return {};
  return fmt_num(deg) + " is not a magnetic declination: expected a finite number of degrees in [" + fmt_num(r.lo) +
         ", " + fmt_num(r.hi) + "], east positive, west negative (true heading = magnetic heading + declination)";
}

std::string check_chip_rate(double hz) {
  std::uint8_t div = 0;
  if (!drivers::mpu9250::smplrt_div_for_rate(hz, div))
    return fmt_num(hz) + " Hz is below the chip's lowest rate 1000/256 Hz";
  const double chip = drivers::mpu9250::output_rate_hz(div);
  if (std::fabs(chip - hz) > 1e-5 * hz)
    return fmt_num(hz) + " Hz is not 1000/(1+N) Hz for an integer N (nearest: " + fmt_num(chip) +
           " Hz with SMPLRT_DIV " + std::to_string(div) + ")";
  return {};
}

std::string check_synthetic_motion(const std::string& name) {
  std::string all;
  for (const char* m : kSyntheticMotions) {
    if (name == m) return {};
    all += all.empty() ? m : std::string(", ") + m;
  }
  return "expected one of " + all + ", found '" + name + "'";
}

std::string validate(const RunConfig& c) {
  const std::vector<OutputSpec> outs = effective_outputs(c);
  if (!c.device.simulated() && outs.empty() && c.estimates.empty() && c.record.empty() && !c.web)
    return "nothing to output: no --protocol, --output, --estimates, --record or --web (a simulated device "
           "prints its summary)";
  if (outs.size() > kMaxOutputs)
    return std::to_string(outs.size()) + " outputs: at most " + std::to_string(kMaxOutputs);
  for (const OutputSpec& o : outs)
    for (const std::string& n : o.protocols)
      if (const EncoderEntry* e = find_encoder(n); e != nullptr && e->make == nullptr)
        return o.origin + " " + o.to_text + ": protocol '" + n + "': " + std::string(e->what);
  // Telemetry is decimated from the samples. A recording's own rate is checked when it is read.
  const bool timer = c.drdy.kind == DrdyKind::Timer;
  const double rate = timer ? c.drdy.timer_rate_hz : c.sample_rate_hz;
  const bool rate_known = timer || !c.device.simulated() || c.device.synthetic();
  if (!outs.empty() && c.output_rate_given && c.output_rate_hz > rate && rate_known)
    return "output rate " + fmt_num(c.output_rate_hz) + " Hz is above the sample rate " + fmt_num(rate) +
           " Hz (telemetry is decimated from the samples)";
  for (const OutputSpec& o : c.outputs)
    if (o.rate_hz > rate && rate_known)
      return o.origin + " " + o.to_text + ": rate " + fmt_num(o.rate_hz) + " Hz is above the sample rate " +
             fmt_num(rate) + " Hz (telemetry is decimated from the samples)";
  if (c.reopen_backoff_min_s > c.reopen_backoff_max_s) return "output.reopen_backoff_min_s is above reopen_backoff_max_s";
  if (c.realtime && !c.device.simulated()) return "--realtime applies to simulated devices only (a real chip is always real time)";
  if (c.drdy.kind == DrdyKind::Gpio && c.device.simulated()) return "--drdy gpio: needs a real device (i2c: or spi:)";
  return {};
}

}  // namespace ahrs::firmware::run
