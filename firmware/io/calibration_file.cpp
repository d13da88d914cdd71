// Calibration files: reader (toml++, every error with file:line:column) and writer.
#include "ahrs/firmware/io/calibration_file.hpp"

#include "ahrs/firmware/io/text_escape.hpp"
#include "ahrs/firmware/io/toml.hpp"

#include "ahrs/firmware/io/shown.hpp"
#include "ahrs/firmware/io/toml_precheck.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <utility>
#include <sstream>

namespace ahrs::firmware::io {

namespace {

std::string at(const std::string& name, const toml::source_region& src) { return toml_where(name, src) + ": "; }

// One key: reads the node into the file struct; "" or what is wrong.
using KeyReader = std::function<std::string(const toml::node&, CalibrationFile&)>;

std::string read_number(const toml::node& n, double& out) {
  if (auto i = n.value_exact<std::int64_t>()) out = static_cast<double>(*i);
  else if (auto f = n.value_exact<double>()) out = *f;
  else return "expected a number";
  if (!std::isfinite(out)) return "the value is not finite";
  return {};
}

KeyReader number(double CalibrationFile::*m, double lo, double hi) {
  return [m, lo, hi](const toml::node& n, CalibrationFile& c) -> std::string {
    double v = 0.0;
    std::string e = read_number(n, v);
    if (e.empty() && (v < lo || v > hi)) {
      char b[96];
      std::snprintf(b, sizeof b, "%g is out of range [%g, %g]", v, lo, hi);
      e = b;
    }
    if (e.empty()) c.*m = v;
    return e;
  };
}

KeyReader count(long CalibrationFile::*m) {
  return [m](const toml::node& n, CalibrationFile& c) -> std::string {
    auto i = n.value_exact<std::int64_t>();
    if (!i || *i < 0) return "expected a non-negative integer";
    c.*m = static_cast<long>(*i);
    return {};
  };
}

KeyReader text(std::string CalibrationFile::*m) {
  return [m](const toml::node& n, CalibrationFile& c) -> std::string {
    auto s = n.value_exact<std::string>();
    if (!s) return "expected a string";
    c.*m = *s;
    return {};
  };
}

std::string read_vec3(const toml::node& n, core::Vec3f& out, double limit) {
  const toml::array* a = n.as_array();
  if (a == nullptr || a->size() != 3) return "expected an array of 3 numbers";
  for (std::size_t i = 0; i < 3; ++i) {
    double v = 0.0;
    std::string e = read_number((*a)[i], v);
    if (e.empty() && std::fabs(v) > limit) e = "magnitude above " + std::to_string(static_cast<int>(limit));
    if (!e.empty()) return "element " + std::to_string(i) + ": " + e;
    out[i] = static_cast<float>(v);
  }
  return {};
}

KeyReader vec3(core::Vec3f core::Calibration::*m, double limit) {
  return [m, limit](const toml::node& n, CalibrationFile& c) { return read_vec3(n, c.cal.*m, limit); };
}

KeyReader mat3(core::Mat3f core::Calibration::*m) {
  return [m](const toml::node& n, CalibrationFile& c) -> std::string {
    const toml::array* a = n.as_array();
    if (a == nullptr || a->size() != 3) return "expected 3 rows of 3 numbers";
    core::Mat3f r{};
    for (std::size_t i = 0; i < 3; ++i) {
      const toml::node* row = a->get(i);
      std::string e = row == nullptr ? "missing" : read_vec3(*row, r[i], 100.0);
      if (!e.empty()) return "row " + std::to_string(i) + ": " + e;
    }
    const double det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0]) +
                       r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    if (!(std::fabs(det) > 1e-6)) {
      char b[64];
      std::snprintf(b, sizeof b, "the matrix is singular (determinant %g)", det);
      return b;
    }
    c.cal.*m = r;
    return {};
  };
}

// ---- [gyro_temperature] --------------------------------------------------------------------

constexpr double kTempMin = static_cast<double>(core::kGyroTempMinDegC);
constexpr double kTempMax = static_cast<double>(core::kGyroTempMaxDegC);

KeyReader temp_order() {
  return [](const toml::node& n, CalibrationFile& c) -> std::string {
    auto i = n.value_exact<std::int64_t>();
    if (!i || (*i != 1 && *i != 3)) return "expected 1 (linear) or 3 (cubic)";
    c.cal.gyro_temp.order = static_cast<int>(*i);
    return {};
  };
}

KeyReader temp_ref() {
  return [](const toml::node& n, CalibrationFile& c) -> std::string {
    double v = 0.0;
    std::string e = read_number(n, v);
    if (e.empty() && !(v >= kTempMin && v <= kTempMax)) e = "expected -60 to 150 [deg C]";
    if (e.empty()) c.cal.gyro_temp.ref_degC = static_cast<float>(v);
    return e;
  };
}

KeyReader temp_range() {
  return [](const toml::node& n, CalibrationFile& c) -> std::string {
    const toml::array* a = n.as_array();
    if (a == nullptr || a->size() != 2) return "expected [low, high] in deg C";
    double lo = 0.0, hi = 0.0;
    std::string e = read_number((*a)[0], lo);
    if (e.empty()) e = read_number((*a)[1], hi);
    if (!e.empty()) return e;
    if (!(lo >= kTempMin && hi <= kTempMax && lo < hi)) return "expected -60 <= low < high <= 150 [deg C]";
    c.cal.gyro_temp.lo_degC = static_cast<float>(lo);
    c.cal.gyro_temp.hi_degC = static_cast<float>(hi);
    return {};
  };
}

KeyReader temp_coeff(std::size_t axis) {
  return [axis](const toml::node& n, CalibrationFile& c) -> std::string {
    const toml::array* a = n.as_array();
    if (a == nullptr || a->empty() || a->size() > 4)
      return "expected an array of 2 (linear) or 4 (cubic) numbers";
    for (std::size_t k = 0; k < a->size(); ++k) {
      double v = 0.0;
      std::string e = read_number((*a)[k], v);
      if (e.empty() && std::fabs(v) > 1.0) e = "magnitude above 1";
      if (!e.empty()) return "element " + std::to_string(k) + ": " + e;
      c.cal.gyro_temp.coeff[k][axis] = static_cast<float>(v);
    }
    c.gyro_temp_terms[axis] = static_cast<int>(a->size());
    return {};
  };
}

// After the section's keys: all of them there, and the model usable. "" or what is wrong.
std::string check_gyro_temp(const toml::table& t, CalibrationFile& c) {
  for (const char* k : {"order", "ref_degC", "range_degC", "coeff_x", "coeff_y", "coeff_z"})
    if (t.get(k) == nullptr) return std::string("gyro_temperature.") + k + " is missing";
  core::GyroTempModel& m = c.cal.gyro_temp;
  for (const int n : c.gyro_temp_terms)
    if (n != m.order + 1)
      return "gyro_temperature: order " + std::to_string(m.order) + " needs " + std::to_string(m.order + 1) +
             " coefficients per axis (coeff_x, coeff_y, coeff_z), found " + std::to_string(n);
  m.enabled = true;
  const char* why = core::validate_gyro_temp(m);
  if (why[0] != '\0') return std::string("gyro_temperature: ") + why;
  return {};
}

using Schema = std::map<std::string, std::map<std::string, KeyReader>>;

const Schema& schema() {
  static const Schema s = {
      {"device",
       {{"who_am_i", text(&CalibrationFile::who_am_i)},
        {"bus", text(&CalibrationFile::bus)},
        {"date", text(&CalibrationFile::date)},
        {"temperature_degC",
         [](const toml::node& n, CalibrationFile& c) {
           std::string e = number(&CalibrationFile::temperature_degC, -60.0, 150.0)(n, c);
           c.has_temperature = e.empty();
           return e;
         }}}},
      {"gyro",
       {{"bias_rads", vec3(&core::Calibration::gyro_bias_rads, 1.0)},
        {"std_rads", number(&CalibrationFile::gyro_std_rads, 0.0, 10.0)},
        {"samples", count(&CalibrationFile::gyro_samples)}}},
      {"accel",
       {{"offset_ms2", vec3(&core::Calibration::acc_offset_ms2, 20.0)},
        {"matrix", mat3(&core::Calibration::acc_matrix)},
        {"residual_ms2", number(&CalibrationFile::accel_residual_ms2, 0.0, 100.0)},
        {"poses", count(&CalibrationFile::accel_poses)}}},
      {"mag",
       {{"offset_uT", vec3(&core::Calibration::mag_offset_uT, 5000.0)},
        {"matrix", mat3(&core::Calibration::mag_matrix)},
        {"field_uT", number(&CalibrationFile::mag_field_uT, 0.0, 5000.0)},
        {"residual_uT", number(&CalibrationFile::mag_residual_uT, 0.0, 5000.0)},
        {"coverage", number(&CalibrationFile::mag_coverage, 0.0, 1.0)},
        {"samples", count(&CalibrationFile::mag_samples)}}},
      {"gyro_temperature",
       {{"order", temp_order()},
        {"ref_degC", temp_ref()},
        {"range_degC", temp_range()},
        {"coeff_x", temp_coeff(0)},
        {"coeff_y", temp_coeff(1)},
        {"coeff_z", temp_coeff(2)},
        {"residual_rads", [](const toml::node& n,
                             CalibrationFile& c) { return read_vec3(n, c.gyro_temp_residual_rads, 1.0); }},
        {"points", count(&CalibrationFile::gyro_temp_points)}}},
  };
  return s;
}

template <class Map>
std::string known(const Map& m) {
  std::string s;
  for (const auto& [k, _] : m) s += (s.empty() ? "" : ", ") + k;
  return s;
}

bool apply_section(const std::string& name, const std::string& sec, const toml::table& t, CalibrationFile& c,
                   std::string& error) {
  const auto& keys = schema().at(sec);
  for (auto&& [k, v] : t) {
    const std::string key(k.str());
    auto it = keys.find(key);
    if (it == keys.end()) {
      error = at(name, k.source()) + "unknown key '" + sec + "." + shown(key) + "' (known in [" + sec +
              "]: " + known(keys) + ")";
      return false;
    }
    const std::string e = it->second(v, c);
    if (!e.empty()) {
      error = at(name, v.source()) + sec + "." + key + ": " + e;
      return false;
    }
  }
  if (sec == "gyro") c.has_gyro = true;
  if (sec == "accel") c.has_accel = true;
  if (sec == "mag") c.has_mag = true;
  if (sec == "gyro_temperature") {
    const std::string e = check_gyro_temp(t, c);
    if (!e.empty()) {
      error = at(name, t.source()) + e;
      return false;
    }
    c.has_gyro_temp = true;
  }
  return true;
}

bool apply(const std::string& name, const toml::table& root, CalibrationFile& c, std::string& error) {
  const toml::node* ver = root.get("format_version");
  if (ver == nullptr) {
    error = name + ": format_version is missing (expected format_version = " + std::to_string(kCalibrationFormatVersion) + ")";
    return false;
  }
  auto v = ver->value_exact<std::int64_t>();
  if (!v || *v != kCalibrationFormatVersion) {
    error = at(name, ver->source()) + "format_version: expected " + std::to_string(kCalibrationFormatVersion) +
            " (this program's calibration format), found " + (v ? std::to_string(*v) : std::string("a non-integer"));
    return false;
  }
  for (auto&& [k, node] : root) {
    const std::string key(k.str());
    if (key == "format_version") continue;
    if (schema().count(key) == 0) {
      error = at(name, k.source()) + "unknown key '" + shown(key) + "' (known: format_version, " +
              known(schema()) + ")";
      return false;
    }
    const toml::table* t = node.as_table();
    if (t == nullptr) {
      error = at(name, k.source()) + "'" + key + "' must be a table [" + key + "]";
      return false;
    }
    if (!apply_section(name, key, *t, c, error)) return false;
  }
  return true;
}

// The directory entry of a renamed file reaches the disk (best effort: not every file system can).
void sync_directory(const std::string& path) {
  const auto slash = path.rfind('/');
  const std::string dir = slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  const int fd = open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;
  (void)fsync(fd);
  close(fd);
}

// PATH (when it exists) becomes PATH.bak, atomically, while PATH stays: a hard link replaces the old
// .bak; on a file system without links, a copy written as the file itself is. False with `error`.
bool keep_previous(const std::string& path, std::string& error) {
  if (access(path.c_str(), F_OK) != 0) return true;
  const std::string bak = path + ".bak", bak_tmp = path + ".bak.tmp";
  std::remove(bak_tmp.c_str());
  if (link(path.c_str(), bak_tmp.c_str()) != 0) {
    std::string text, e;
    std::FILE* f = nullptr;
    if (!read_text_file(path, text, e) || (f = std::fopen(bak_tmp.c_str(), "w")) == nullptr) {
      error = bak + ": cannot keep the previous file: " + (e.empty() ? std::strerror(errno) : e);
      return false;
    }
    const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size() && std::fflush(f) == 0 &&
                    fsync(fileno(f)) == 0;
    if (std::fclose(f) != 0 || !ok) {
      error = bak + ": cannot keep the previous file: write failed (" + path + " is unchanged)";
      std::remove(bak_tmp.c_str());
      return false;
    }
  }
  if (std::rename(bak_tmp.c_str(), bak.c_str()) != 0) {
    error = bak + ": cannot keep the previous file: " + std::strerror(errno);
    std::remove(bak_tmp.c_str());
    return false;
  }
  return true;
}

std::string num(double v) { return toml_float(v); }
std::string num(float v) { return toml_float(v); }

std::string vec(const core::Vec3f& v) { return "[" + num(v[0]) + ", " + num(v[1]) + ", " + num(v[2]) + "]"; }

std::string mat(const core::Mat3f& m) { return "[" + vec(m[0]) + ", " + vec(m[1]) + ", " + vec(m[2]) + "]"; }

// The [gyro_temperature] section of c ("" without one).
std::string format_gyro_temp(const CalibrationFile& c) {
  if (!c.has_gyro_temp) return {};
  const core::GyroTempModel& m = c.cal.gyro_temp;
  std::string s =
      "\n[gyro_temperature]\n# bias(T) = sum_k coeff[k] (T - ref_degC)^k [rad/s], T clamped to range_degC\n";
  s += "order = " + std::to_string(m.order) + "\nref_degC = " + num(m.ref_degC) + "\nrange_degC = [" +
       num(m.lo_degC) + ", " + num(m.hi_degC) + "]\n";
  for (std::size_t ax = 0; ax < 3; ++ax) {
    s += std::string("coeff_") + "xyz"[ax] + " = [";
    for (int k = 0; k <= m.order; ++k) s += (k ? ", " : "") + num(m.coeff[static_cast<std::size_t>(k)][ax]);
    s += "]\n";
  }
  return s + "residual_rads = " + vec(c.gyro_temp_residual_rads) +
         "\npoints = " + std::to_string(c.gyro_temp_points) + "\n";
}

}  // namespace

bool parse_calibration_text(const std::string& name, const std::string& text, CalibrationFile& out,
                            std::string& error) {
  CalibrationFile c;
  toml::table root;
  if (!parse_toml(name, text, root, error) || !apply(name, root, c, error)) return false;
  out = c;
  return true;
}

bool load_calibration_file(const std::string& path, CalibrationFile& out, std::string& error) {
  std::string text;
  return read_text_file(path, text, error) && parse_calibration_text(path, text, out, error);
}

std::string format_calibration(const CalibrationFile& c) {
  std::string s = "# ahrs calibration file (written by `ahrs calibrate`)\nformat_version = " +
                  std::to_string(kCalibrationFormatVersion) + "\n";
  s += "\n[device]\n";
  if (!c.who_am_i.empty()) s += "who_am_i = " + toml_string(c.who_am_i) + "\n";
  if (!c.bus.empty()) s += "bus = " + toml_string(c.bus) + "\n";
  if (!c.date.empty()) s += "date = " + toml_string(c.date) + "\n";
  if (c.has_temperature) s += "temperature_degC = " + num(c.temperature_degC) + "\n";
  if (c.has_gyro)
    s += "\n[gyro]\nbias_rads = " + vec(c.cal.gyro_bias_rads) + "\nstd_rads = " + num(c.gyro_std_rads) +
         "\nsamples = " + std::to_string(c.gyro_samples) + "\n";
  if (c.has_accel)
    s += "\n[accel]\noffset_ms2 = " + vec(c.cal.acc_offset_ms2) + "\nmatrix = " + mat(c.cal.acc_matrix) +
         "\nresidual_ms2 = " + num(c.accel_residual_ms2) + "\nposes = " + std::to_string(c.accel_poses) + "\n";
  if (c.has_mag)
    s += "\n[mag]\noffset_uT = " + vec(c.cal.mag_offset_uT) + "\nmatrix = " + mat(c.cal.mag_matrix) +
         "\nfield_uT = " + num(c.mag_field_uT) + "\nresidual_uT = " + num(c.mag_residual_uT) +
         "\ncoverage = " + num(c.mag_coverage) + "\nsamples = " + std::to_string(c.mag_samples) + "\n";
  s += format_gyro_temp(c);
  return s;
}

bool save_calibration_file(const std::string& path, const CalibrationFile& c, std::string& error,
                           bool keep_backup) {
  // TOML strings are UTF-8: a value that is not cannot be written so that it reads back the same.
  for (const auto& [key, value] : {std::pair<const char*, const std::string*>{"[device] who_am_i", &c.who_am_i},
                                   {"[device] bus", &c.bus},
                                   {"[device] date", &c.date}}) {
    const std::string why = refuse_non_utf8(key, *value);
    if (!why.empty()) {
      error = path + ": " + why;
      return false;
    }
  }
  const std::string tmp = path + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "w");
  if (f == nullptr) {
    error = tmp + ": cannot open for writing: " + std::strerror(errno);
    return false;
  }
  // Written whole and flushed to the disk before it replaces anything: a full disk or a power cut
  // leaves the old file as it was (at most a stray FILE.tmp).
  const std::string text = format_calibration(c);
  bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size() && std::fflush(f) == 0;
  int saved = errno;
  if (ok && fsync(fileno(f)) != 0 && errno != EINVAL && errno != EROFS) {
    ok = false;
    saved = errno;
  }
  if (std::fclose(f) != 0 && ok) {
    ok = false;
    saved = errno;
  }
  if (!ok) {
    error = tmp + ": write failed: " + std::strerror(saved) + " (" + path + " is unchanged)";
    std::remove(tmp.c_str());
    return false;
  }
  if (keep_backup && !keep_previous(path, error)) {
    std::remove(tmp.c_str());
    return false;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    error = path + ": cannot replace: " + std::strerror(errno);
    std::remove(tmp.c_str());
    return false;
  }
  sync_directory(path);
  return true;
}

std::string bias_learning_off_note(const core::Calibration& cal) {
  const core::Vec3f& b = cal.gyro_bias_rads;
  if (b[0] == 0.0f && b[1] == 0.0f && b[2] == 0.0f)
    return "gyro bias learning off, and no [gyro] bias from a calibration file: the gyro is used as measured";
  char s[160];
  std::snprintf(s, sizeof s, "gyro bias learning off: the calibration's [gyro] bias %.4f %.4f %.4f deg/s is the only correction",
                static_cast<double>(b[0]) * 57.29577951308232, static_cast<double>(b[1]) * 57.29577951308232,
                static_cast<double>(b[2]) * 57.29577951308232);
  return s;
}

std::string describe_calibration(const std::string& path, const CalibrationFile& c) {
  std::string s = "calibration " + path + ": ";
  if (!c.has_gyro && !c.has_accel && !c.has_mag && !c.has_gyro_temp)
    return s + "no [gyro], [accel] or [mag] section yet: the identity (sensor values used as measured; "
               "`ahrs calibrate gyro|accel|mag --out " + path + "` adds them)";
  if (c.has_gyro) s += "[gyro] ";
  if (c.has_accel) s += "[accel] ";
  if (c.has_mag) s += "[mag] ";
  if (c.has_gyro_temp) {
    char b[160];
    std::snprintf(b, sizeof b, "[gyro_temperature] (%s bias(T) over %.1f to %.1f deg C%s) ",
                  c.cal.gyro_temp.order == 3 ? "cubic" : "linear",
                  static_cast<double>(c.cal.gyro_temp.lo_degC), static_cast<double>(c.cal.gyro_temp.hi_degC),
                  c.has_gyro ? ", in place of the [gyro] bias" : "");
    s += b;
  }
  s += "applied";
  if (!c.bus.empty() || !c.date.empty())
    s += " (fitted on " + (c.bus.empty() ? std::string("?") : c.bus) + (c.date.empty() ? "" : ", " + c.date) + ")";
  return s;
}

}  // namespace ahrs::firmware::io
