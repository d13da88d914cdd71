#include "ahrs/firmware/io/params_file.hpp"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include "ahrs/firmware/io/text_escape.hpp"
#include "ahrs/firmware/io/toml.hpp"

#include "ahrs/firmware/io/shown.hpp"
#include "ahrs/firmware/io/toml_precheck.hpp"

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/robust_estimator.hpp"

namespace ahrs::firmware::io {

core::EstimatorParams default_params() {
  core::EstimatorParams p;
  std::string error;
  if (!parse_params_text("<built-in default_params.toml>", default_params_toml(), p, error)) {
    std::fprintf(stderr, "ahrs: internal error: %s\n", error.c_str());
    std::abort();
  }
  return p;
}

const char* to_string(core::Regulator r) noexcept {
  switch (r) {
    case core::Regulator::Fixed: return "fixed";
    case core::Regulator::Running: return "running";
    case core::Regulator::Offline: return "offline";
  }
  return "?";
}
const char* to_string(core::NavFrame f) noexcept { return f == core::NavFrame::Ned ? "ned" : "enu"; }
const char* to_string(core::Vertical v) noexcept { return v == core::Vertical::Predicted ? "predicted" : "measured"; }

bool parse_regulator(const std::string& s, core::Regulator& r) noexcept {
  if (s == "fixed") r = core::Regulator::Fixed;
  else if (s == "running") r = core::Regulator::Running;
  else if (s == "offline") r = core::Regulator::Offline;
  else return false;
  return true;
}

namespace {

std::string at(const std::string& name, const toml::source_region& src) { return toml_where(name, src) + ": "; }

namespace R = core::param_range;

std::string fmt_num(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

// "[lo, hi]" or "(lo, hi]"
std::string range_text(const core::ParamRange& r) {
  return (r.lo_open ? "(" : "[") + fmt_num(r.lo) + ", " + fmt_num(r.hi) + "]";
}

// A number inside `r` (the same ranges as the run config's [estimator] section).
bool get_float(const std::string& name, const std::string& key, const toml::node& n, const core::ParamRange& r,
               float& out, std::string& error) {
  double v = 0.0;
  if (const auto* f = n.as_floating_point()) v = f->get();
  else if (const auto* i = n.as_integer()) v = static_cast<double>(i->get());
  else {
    error = at(name, n.source()) + key + ": expected a number";
    return false;
  }
  if (!core::in_range(v, r)) {
    error = at(name, n.source()) + key + ": " + fmt_num(v) + " is out of range " + range_text(r);
    return false;
  }
  out = static_cast<float>(v);
  return true;
}

bool get_vec3(const std::string& name, const std::string& key, const toml::node& n, const core::ParamRange& r,
              core::Vec3f& out, std::string& error) {
  const auto* a = n.as_array();
  if (a == nullptr || a->size() != 3) {
    error = at(name, n.source()) + key + ": expected an array of 3 numbers [roll, pitch, yaw]";
    return false;
  }
  for (std::size_t i = 0; i < 3; ++i)
    if (!get_float(name, key + "[" + std::to_string(i) + "]", *a->get(i), r, out[i], error)) return false;
  return true;
}

bool get_string(const std::string& name, const std::string& key, const toml::node& n, std::string& out,
                std::string& error) {
  const auto* s = n.as_string();
  if (s == nullptr) {
    error = at(name, n.source()) + key + ": expected a string";
    return false;
  }
  out = s->get();
  return true;
}

// The table of section `key`, or nullptr with the error.
const toml::table* section_table(const std::string& name, const std::string& key, const toml::node& v,
                                 std::string& error) {
  const auto* t = v.as_table();
  if (t == nullptr) error = at(name, v.source()) + key + ": expected a table [" + key + "]";
  return t;
}

// Where a key is: its own position, else its value's.
const toml::source_region& key_source(const toml::key& k, const toml::node& v) {
  return k.source().begin.line != 0 ? k.source() : v.source();
}

// One key of [robust]; known = false if it is none of them.
bool set_robust(const std::string& name, const std::string& full, const std::string& key2, const toml::node& v2,
                core::RobustParams& r, std::string& error, bool& known) {
  known = false;
  for (const auto& f : core::kRobustFloatFields) {
    if (key2 != f.key) continue;
    known = true;
    if (!get_float(name, full, v2, R::kRobustFloat, r.*f.member, error)) return false;
  }
  for (const auto& f : core::kRobustBoolFields) {
    if (key2 != f.key) continue;
    known = true;
    const auto* b = v2.as_boolean();
    if (b == nullptr) {
      error = at(name, v2.source()) + full + ": expected true or false";
      return false;
    }
    r.*f.member = b->get();
  }
  if (key2 == "bias_seed_rads") {
    known = true;
    if (!get_vec3(name, full, v2, R::kRobustBiasSeed, r.bias_seed_rads, error)) return false;
  }
  return true;
}

// ekf.frame and ekf.vertical.
bool set_ekf_choice(const std::string& name, const std::string& full, const std::string& key2, const toml::node& v2,
                    core::EkfParams& e, std::string& error) {
  std::string s;
  if (!get_string(name, full, v2, s, error)) return false;
  if (key2 == "frame") {
    if (s == "enu") e.frame = core::NavFrame::Enu;
    else if (s == "ned") e.frame = core::NavFrame::Ned;
    else {
      error = at(name, v2.source()) + full + ": expected \"enu\" or \"ned\", found '" + shown(s) + "'";
      return false;
    }
  } else {
    if (s == "measured") e.vertical = core::Vertical::Measured;
    else if (s == "predicted") e.vertical = core::Vertical::Predicted;
    else {
      error =
          at(name, v2.source()) + full + ": expected \"measured\" or \"predicted\", found '" + shown(s) + "'";
      return false;
    }
  }
  return true;
}

// One key of [ekf]; known = false if it is none of them.
bool set_ekf(const std::string& name, const std::string& full, const std::string& key2, const toml::node& v2,
             core::EkfParams& e, std::string& error, bool& known) {
  known = true;
  if (key2 == "sigma_g_rads") return get_float(name, full, v2, R::kSigmaGRads, e.sigma_g_rads, error);
  if (key2 == "kc") return get_float(name, full, v2, R::kKc, e.kc, error);
  if (key2 == "kr_per_rad") return get_float(name, full, v2, R::kKrPerRad, e.kr_per_rad, error);
  if (key2 == "c_mag") return get_float(name, full, v2, R::kCMag, e.c_mag, error);
  if (key2 == "sigma0_rad") return get_float(name, full, v2, R::kSigma0Rad, e.sigma0_rad, error);
  if (key2 == "init_window_s") return get_float(name, full, v2, R::kInitWindowS, e.init_window_s, error);
  if (key2 == "dt_max_s") return get_float(name, full, v2, R::kDtMaxS, e.dt_max_s, error);
  if (key2 == "frame" || key2 == "vertical") return set_ekf_choice(name, full, key2, v2, e, error);
  known = false;
  return true;
}

// One key of [gyro_bias]; known = false if it is none of them.
bool set_gyro_bias(const std::string& name, const std::string& full, const std::string& key2, const toml::node& v2,
                   core::GyroBiasParams& b, std::string& error, bool& known) {
  known = true;
  if (key2 == "window_s") return get_float(name, full, v2, R::kBiasWindowS, b.window_s, error);
  if (key2 == "min_rest_s") return get_float(name, full, v2, R::kBiasWindowS, b.min_rest_s, error);
  if (key2 == "rest_gyr_rads") return get_float(name, full, v2, R::kBiasRestGyrRads, b.rest_gyr_rads, error);
  if (key2 == "rest_acc_ms2") return get_float(name, full, v2, R::kBiasRestAccMs2, b.rest_acc_ms2, error);
  known = false;
  return true;
}

// One key of [compensator]; known = false if it is none of them.
bool set_compensator(const std::string& name, const std::string& full, const std::string& key2,
                     const toml::node& v2, core::CompensatorParams& c, std::string& error, bool& known) {
  known = true;
  if (key2 == "kp") return get_vec3(name, full, v2, R::kCompGain, c.kp, error);
  if (key2 == "ki") return get_vec3(name, full, v2, R::kCompGain, c.ki, error);
  if (key2 == "eps_deg") return get_vec3(name, full, v2, R::kCompDeg, c.eps_deg, error);
  if (key2 == "psi0_deg") return get_vec3(name, full, v2, R::kCompDeg, c.psi0_deg, error);
  if (key2 == "regulator") {
    std::string s;
    if (!get_string(name, full, v2, s, error)) return false;
    if (!parse_regulator(s, c.regulator)) {
      error = at(name, v2.source()) + full + ": expected \"fixed\", \"running\" or \"offline\", found '" +
              shown(s) + "'";
      return false;
    }
    return true;
  }
  known = false;
  return true;
}

// The keys of one section table: [robust], [ekf], [gyro_bias] or [compensator].
bool apply_section(const std::string& name, const std::string& key, const toml::table& t, core::EstimatorParams& p,
                   std::string& error) {
  for (auto&& [k2, v2] : t) {
    const std::string key2(k2.str());
    const std::string full = key + "." + shown(key2);  // for the messages
    bool known = true;
    bool ok = true;
    if (key == "robust") ok = set_robust(name, full, key2, v2, p.robust, error, known);
    else if (key == "ekf") ok = set_ekf(name, full, key2, v2, p.ekf, error, known);
    else if (key == "gyro_bias") ok = set_gyro_bias(name, full, key2, v2, p.gyro_bias, error, known);
    else ok = set_compensator(name, full, key2, v2, p.comp, error, known);
    if (!ok) return false;
    if (!known) {
      error = at(name, key_source(k2, v2)) + "unknown key '" + full + "'";
      return false;
    }
  }
  return true;
}

bool apply(const std::string& name, const toml::table& root, core::EstimatorParams& p, std::string& error) {
  for (auto&& [k, v] : root) {
    const std::string key(k.str());
    if (key == "estimator") {
      std::string s;
      if (!get_string(name, key, v, s, error)) return false;
      if (!core::parse_estimator_kind(s, p.kind)) {
        error = at(name, v.source()) + "estimator: expected one of " +
                std::string(core::estimator_kind_names()) + ", found '" + shown(s) + "'";
        return false;
      }
    } else if (key == "robust" || key == "ekf" || key == "compensator" || key == "gyro_bias") {
      const toml::table* t = section_table(name, key, v, error);
      if (t == nullptr || !apply_section(name, key, *t, p, error)) return false;
    } else {
      error = at(name, key_source(k, v)) + "unknown key '" + shown(key) +
              "' (expected estimator, [ekf], [compensator], [gyro_bias] or [robust])";
      return false;
    }
  }
  const std::string_view why = core::validate_params(p);
  if (!why.empty()) {
    error = name + ": " + std::string(why);
    return false;
  }
  return true;
}

}  // namespace

bool parse_params_text(const std::string& name, const std::string& text, core::EstimatorParams& params,
                       std::string& error) {
  core::EstimatorParams p = params;
  toml::table root;
  if (!parse_toml(name, text, root, error) || !apply(name, root, p, error)) return false;
  params = p;
  return true;
}

bool load_params_file(const std::string& path, core::EstimatorParams& params, std::string& error) {
  std::string text;
  return read_text_file(path, text, error) && parse_params_text(path, text, params, error);
}

std::string format_params(const core::EstimatorParams& p, const std::string& comment) {
  // Every number through toml_float (reads back bit-identical, -0.0 stays a float), every string
  // through toml_string, the comment through toml_comment (no control character breaks the file).
  std::string s = toml_comment(comment);
  const auto kv = [&s](const char* k, const std::string& v) { s += std::string(k) + " = " + v + "\n"; };
  const auto f = [&kv](const char* k, float v) { kv(k, toml_float(v)); };
  const auto v3 = [&kv](const char* k, const core::Vec3f& v) {
    kv(k, "[" + toml_float(v[0]) + ", " + toml_float(v[1]) + ", " + toml_float(v[2]) + "]");
  };
  kv("estimator", toml_string(core::to_string(p.kind)));
  const auto& e = p.ekf;
  s += "\n[ekf]\n";
  f("sigma_g_rads", e.sigma_g_rads);
  f("kc", e.kc);
  f("kr_per_rad", e.kr_per_rad);
  f("c_mag", e.c_mag);
  f("sigma0_rad", e.sigma0_rad);
  f("init_window_s", e.init_window_s);
  f("dt_max_s", e.dt_max_s);
  kv("frame", toml_string(to_string(e.frame)));
  kv("vertical", toml_string(to_string(e.vertical)));
  const auto& c = p.comp;
  s += "\n[compensator]\n";
  v3("kp", c.kp);
  v3("ki", c.ki);
  v3("eps_deg", c.eps_deg);
  v3("psi0_deg", c.psi0_deg);
  kv("regulator", toml_string(to_string(c.regulator)));
  const auto& b = p.gyro_bias;
  s += "\n[gyro_bias]\n";
  f("window_s", b.window_s);
  f("min_rest_s", b.min_rest_s);
  f("rest_gyr_rads", b.rest_gyr_rads);
  f("rest_acc_ms2", b.rest_acc_ms2);
  s += "\n[robust]\n";
  for (const auto& rf : core::kRobustFloatFields) f(rf.key, p.robust.*rf.member);
  for (const auto& rf : core::kRobustBoolFields) kv(rf.key, p.robust.*rf.member ? "true" : "false");
  v3("bias_seed_rads", p.robust.bias_seed_rads);
  return s;
}

void compare_params(const core::EstimatorParams& params, const core::EstimatorParams& base, std::string& differing,
                    std::string& same) {
  differing.clear();
  same.clear();
  // format_params writes the same keys in the same order for any parameters: compare line by line.
  std::istringstream a(format_params(params, "")), b(format_params(base, ""));
  std::string section, la, lb;
  while (std::getline(a, la) && std::getline(b, lb)) {
    if (!la.empty() && la[0] == '[') {
      section = la.substr(1, la.find(']') - 1) + ".";
      continue;
    }
    const auto eq = la.find(" = ");
    if (eq == std::string::npos) continue;
    std::string& list = la == lb ? same : differing;
    list += (list.empty() ? "" : " ") + section + la.substr(0, eq);
  }
}

bool save_params_file(const std::string& path, const core::EstimatorParams& params, const std::string& comment,
                      std::string& error) {
  const std::string text = format_params(params, comment);
  std::FILE* f = path == "-" ? stdout : std::fopen(path.c_str(), "w");
  if (f == nullptr) {
    error = path + ": cannot open for writing: " + std::strerror(errno);
    return false;
  }
  bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  ok = (f == stdout ? std::fflush(f) == 0 : std::fclose(f) == 0) && ok;
  if (!ok) error = path + ": write failed";
  return ok;
}

}  // namespace ahrs::firmware::io
