#include "ahrs/firmware/tools/report.hpp"

#include <cmath>
#include <cstdlib>


namespace ahrs::firmware::tools {

std::string json_string(const std::string& s) {
  std::string r = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      r += '\\';
      r += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char b[8];
      std::snprintf(b, sizeof b, "\\u%04x", static_cast<unsigned>(static_cast<unsigned char>(c)));
      r += b;
    } else {
      r += c;
    }
  }
  return r + "\"";
}

std::string fmt(double v, int decimals) {
  if (!std::isfinite(v)) return "nan";
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", decimals, v);
  return b;
}

namespace {
std::string num(double v) {
  if (!std::isfinite(v)) return "null";
  char b[64];
  std::snprintf(b, sizeof b, "%.6f", v);
  return b;
}
std::string broad_json(const core::BroadRmse& b) {
  return "{\"total_deg\":" + num(b.total_deg) + ",\"heading_deg\":" + num(b.heading_deg) +
         ",\"inclination_deg\":" + num(b.inclination_deg) + ",\"n\":" + std::to_string(b.n) + "}";
}
std::string euler_json(const core::EulerRmse& e) {
  return "{\"roll_deg\":" + num(e.rpy_deg[0]) + ",\"pitch_deg\":" + num(e.rpy_deg[1]) + ",\"yaw_deg\":" +
         num(e.rpy_deg[2]) + ",\"n\":" + std::to_string(e.n) + "}";
}
}  // namespace

std::string metrics_json(const RunResult& r) {
  std::string s =
      "{\"broad_raw\":" + broad_json(r.raw.broad()) + ",\"euler_raw\":" + euler_json(r.raw.euler());
  if (r.params.kind == core::EstimatorKind::EkfComp)
    s += ",\"broad_comp\":" + broad_json(r.comp.broad()) + ",\"euler_comp\":" + euler_json(r.comp.euler());
  return s + "}";
}

}  // namespace ahrs::firmware::tools
