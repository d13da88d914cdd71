#include "ahrs/firmware/io/params_file.hpp"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <span>
#include <sstream>
#include <vector>
#include "ahrs/firmware/io/text_escape.hpp"
#include "ahrs/firmware/io/toml.hpp"

#include "ahrs/firmware/io/shown.hpp"
#include "ahrs/firmware/io/toml_precheck.hpp"

#include "ahrs/core/estimator_params.hpp"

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

std::string fmt_num(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

// "[lo, hi]", "(lo, hi]", "(lo, hi)"
std::string range_text(const core::ParamRange& r) {
  char b[64];
  core::format_range(r, b, sizeof b);
  return b;
}

// A number inside `r` (the table's range: the run config's [estimator] section reads the same).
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

// "\"a\" or \"b\"", "\"a\", \"b\" or \"c\"": the names of a Choice parameter.
std::string choice_list(std::span<const core::ParamChoice> choices) {
  std::string list;
  for (std::size_t i = 0; i < choices.size(); ++i)
    list += std::string(i == 0                    ? ""
                        : i + 1 == choices.size() ? " or "
                                                  : ", ") +
            "\"" + choices[i].name + "\"";
  return list;
}

// One key of a section from its table; known = false if the table has no such key.
template <class B>
bool set_field(const std::string& name, const std::string& full, const std::string& key2,
               const toml::node& v2, const core::ParamSection<B>& sec, B& block, std::string& error,
               bool& known) {
  known = false;
  for (const core::ParamField<B>& f : sec.fields) {
    if (key2 != f.key) continue;
    known = true;
    switch (f.type) {
      case core::ParamType::Number:
        return get_float(name, full, v2, f.range, block.*f.num, error);
      case core::ParamType::Vec3:
        return get_vec3(name, full, v2, f.range, block.*f.vec, error);
      case core::ParamType::Flag: {
        const auto* b = v2.as_boolean();
        if (b == nullptr) {
          error = at(name, v2.source()) + full + ": expected true or false";
          return false;
        }
        block.*f.flag = b->get();
        return true;
      }
      case core::ParamType::Choice: {
        std::string s;
        if (!get_string(name, full, v2, s, error)) return false;
        for (const core::ParamChoice& c : f.choices) {
          if (s != c.name) continue;
          f.set_choice(block, c.value);
          return true;
        }
        error = at(name, v2.source()) + full + ": expected " + choice_list(f.choices) + ", found '" +
                shown(s) + "'";
        return false;
      }
    }
  }
  return true;
}

// The keys of one section table: [robust], [ekf], [gyro_bias] or [compensator].
bool apply_section(const std::string& name, const std::string& key, const toml::table& t, core::EstimatorParams& p,
                   std::string& error) {
  for (auto&& [k2, v2] : t) {
    const std::string key2(k2.str());
    const std::string full = key + "." + shown(key2);  // for the messages
    bool known = false;
    bool ok = true;
    const toml::node& value = v2;  // a structured binding cannot be captured before clang 16
    core::for_each_param_section(p, [&](const auto& sec, auto& block) {
      if (key == sec.section) ok = set_field(name, full, key2, value, sec, block, error, known);
    });
    if (!ok) return false;
    if (!known) {
      error = at(name, key_source(k2, v2)) + "unknown key '" + full + "'";
      return false;
    }
  }
  return true;
}

bool is_section(const std::string& key) {
  bool found = false;
  const core::EstimatorParams any{};
  core::for_each_param_section(any,
                               [&](const auto& sec, const auto&) { found = found || key == sec.section; });
  return found;
}

// "[ekf], [compensator], [gyro_bias] or [robust]"
std::string section_list() {
  std::vector<std::string> names;
  const core::EstimatorParams any{};
  core::for_each_param_section(
      any, [&](const auto& sec, const auto&) { names.push_back(std::string("[") + sec.section + "]"); });
  std::string list;
  for (std::size_t i = 0; i < names.size(); ++i)
    list += (i == 0 ? "" : i + 1 == names.size() ? " or " : ", ") + names[i];
  return list;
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
    } else if (is_section(key)) {
      const toml::table* t = section_table(name, key, v, error);
      if (t == nullptr || !apply_section(name, key, *t, p, error)) return false;
    } else {
      error = at(name, key_source(k, v)) + "unknown key '" + shown(key) + "' (expected estimator, " +
              section_list() + ")";
      return false;
    }
  }
  const core::ParamProblem why = core::validate_params(p);
  if (!why.empty()) {
    error = name + ": " + std::string(why.message());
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

namespace {
// The name of a Choice parameter's value ("?" for a value that has none).
template <class B>
const char* choice_name(const core::ParamField<B>& f, const B& block) {
  const std::uint8_t v = f.get_choice(block);
  for (const core::ParamChoice& c : f.choices)
    if (c.value == v) return c.name;
  return "?";
}
}  // namespace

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
  core::for_each_param_section(p, [&](const auto& sec, const auto& block) {
    s += std::string("\n[") + sec.section + "]\n";
    for (const auto& fd : sec.fields) {
      switch (fd.type) {
        case core::ParamType::Number:
          f(fd.key, block.*fd.num);
          break;
        case core::ParamType::Vec3:
          v3(fd.key, block.*fd.vec);
          break;
        case core::ParamType::Flag:
          kv(fd.key, block.*fd.flag ? "true" : "false");
          break;
        case core::ParamType::Choice:
          kv(fd.key, toml_string(choice_name(fd, block)));
          break;
      }
    }
  });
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
