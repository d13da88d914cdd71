// Replay CSV and estimate CSV writers. See csv_writers.hpp and ../shared/design/REPLAY_FORMAT.md.
#include "ahrs/firmware/io/csv_writers.hpp"

#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/robust_estimator.hpp"

#include <algorithm>
#include <charconv>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>
#include <string_view>
#include <system_error>

#ifndef AHRS_VERSION
#define AHRS_VERSION "unknown"
#endif

namespace ahrs::firmware::io {

namespace {
constexpr float kNanF = std::numeric_limits<float>::quiet_NaN();
}  // namespace
namespace {

bool open_file(const std::string& path, std::FILE*& f, bool& owned, std::string& error) {
  if (path == "-") {
    f = stdout;
    owned = false;
    return true;
  }
  f = std::fopen(path.c_str(), "w");
  if (f == nullptr) {
    error = path + ": cannot open for writing: " + std::strerror(errno);
    return false;
  }
  owned = true;
  return true;
}

bool write_meta(std::FILE* f, const char* key, const char* value, char* buf, std::size_t cap) noexcept {
  if (f == nullptr) return false;
  const int n = std::snprintf(buf, cap, "# %s: %s\n", key, value);
  if (n < 0) return false;
  std::size_t len = std::min(static_cast<std::size_t>(n), cap - 1);
  // Keep it one line.
  for (std::size_t i = 0; i + 1 < len; ++i)
    if (buf[i] == '\n' || buf[i] == '\r') buf[i] = ' ';
  if (static_cast<std::size_t>(n) >= cap) buf[len - 1] = '\n';  // over-long value: truncated, still one line
  return std::fwrite(buf, 1, len, f) == len;
}

// %.9g of a float (exact round trip); nan as "nan".
int put_float(char* p, std::size_t cap, float v) noexcept {
  if (std::isnan(v)) return std::snprintf(p, cap, "nan");
  return std::snprintf(p, cap, "%.9g", static_cast<double>(v));
}

}  // namespace

bool CsvOutput::open_path(const std::string& path, std::string& error) {
  (void)close();
  if (!open_file(path, f_, owned_, error)) return false;
  header_done_ = false;
  rows_ = 0;
  return true;
}

void CsvOutput::attach_file(std::FILE* f) noexcept {
  (void)close();
  f_ = f;
  owned_ = false;
  header_done_ = false;
  rows_ = 0;
}

bool CsvOutput::metadata(const char* key, const char* value) noexcept {
  if (header_done_) return false;
  return write_meta(f_, key, value, buf_.data(), buf_.size());
}

bool CsvOutput::flush() noexcept { return f_ != nullptr && std::fflush(f_) == 0; }

bool CsvOutput::close() noexcept {
  if (f_ == nullptr) return true;
  bool ok = std::fflush(f_) == 0;
  if (owned_) ok = std::fclose(f_) == 0 && ok;
  f_ = nullptr;
  owned_ = false;
  return ok;
}

bool ReplayCsvWriter::open(const std::string& path, bool with_reference, std::string& error) {
  if (!open_path(path, error)) return false;
  with_ref_ = with_reference;
  return true;
}

void ReplayCsvWriter::attach(std::FILE* f, bool with_reference) noexcept {
  attach_file(f);
  with_ref_ = with_reference;
}

bool ReplayCsvWriter::header() noexcept {
  if (f_ == nullptr) return false;
  if (header_done_) return true;
  header_done_ = true;
  const char* h = with_ref_ ? "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,ref_qw,ref_qx,ref_qy,ref_qz,"
                              "moving,status\n"
                            : "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,status\n";
  return std::fputs(h, f_) >= 0;
}

bool ReplayCsvWriter::write_row(double t_s, const core::Vec3f& gyr_rads, const core::Vec3f& acc_ms2,
                                const core::Vec3f& mag_uT, std::uint32_t status) noexcept {
  ReplayRow r;
  r.t_s = t_s;
  r.gyr_rads = gyr_rads;
  r.acc_ms2 = acc_ms2;
  r.mag_uT = mag_uT;
  r.status = status;
  r.ref_q = {kNanF, kNanF, kNanF, kNanF};
  r.moving = 0;
  return write_row(r);
}

bool ReplayCsvWriter::write_row(const ReplayRow& row) noexcept {
  if (f_ == nullptr) return false;
  if (!header_done_ && !header()) return false;
  char* p = buf_.data();
  const std::size_t cap = buf_.size();
  std::size_t len = 0;
  auto room = [&] { return cap - len; };
  int k = std::snprintf(p, cap, "%.9f", row.t_s);
  if (k < 0 || static_cast<std::size_t>(k) >= room()) return false;
  len += static_cast<std::size_t>(k);
  auto add_f = [&](float v) {
    if (room() < 2) return false;
    p[len++] = ',';
    const int m = put_float(p + len, room(), v);
    if (m < 0 || static_cast<std::size_t>(m) >= room()) return false;
    len += static_cast<std::size_t>(m);
    return true;
  };
  for (float v : row.gyr_rads) if (!add_f(v)) return false;
  for (float v : row.acc_ms2) if (!add_f(v)) return false;
  for (float v : row.mag_uT) if (!add_f(v)) return false;
  if (with_ref_) {
    for (float v : row.ref_q) if (!add_f(v)) return false;
    k = std::snprintf(p + len, room(), ",%d", row.moving == 1 ? 1 : 0);
    if (k < 0 || static_cast<std::size_t>(k) >= room()) return false;
    len += static_cast<std::size_t>(k);
  }
  k = std::snprintf(p + len, room(), ",%u\n", static_cast<unsigned>(row.status));
  if (k < 0 || static_cast<std::size_t>(k) >= room()) return false;
  len += static_cast<std::size_t>(k);
  if (std::fwrite(p, 1, len, f_) != len) return false;
  ++rows_;
  return true;
}


// ---- estimate writer -------------------------------------------------------------------------

bool EstimateCsvWriter::open(const std::string& path, std::string& error) { return open_path(path, error); }

void EstimateCsvWriter::attach(std::FILE* f) noexcept { attach_file(f); }

bool EstimateCsvWriter::standard_metadata(const core::EstimatorParams& p, const char* source) noexcept {
  char v[384];
  bool ok = metadata("program", "ahrs " AHRS_VERSION);
  ok = metadata("estimator", std::string(core::to_string(p.kind)).c_str()) && ok;
  std::snprintf(v, sizeof v,
                "sigma_g_rads=%.9g kc=%.9g kr_per_rad=%.9g c_mag=%.9g sigma0_rad=%.9g init_window_s=%.9g "
                "dt_max_s=%.9g frame=%s vertical=%s",
                static_cast<double>(p.ekf.sigma_g_rads), static_cast<double>(p.ekf.kc),
                static_cast<double>(p.ekf.kr_per_rad), static_cast<double>(p.ekf.c_mag),
                static_cast<double>(p.ekf.sigma0_rad), static_cast<double>(p.ekf.init_window_s),
                static_cast<double>(p.ekf.dt_max_s), p.ekf.frame == core::NavFrame::Ned ? "ned" : "enu",
                p.ekf.vertical == core::Vertical::Measured ? "measured" : "predicted");
  ok = metadata("ekf", v) && ok;
  const auto& c = p.comp;
  auto d = [](float x) { return static_cast<double>(x); };
  std::snprintf(v, sizeof v,
                "kp=[%.9g,%.9g,%.9g] ki=[%.9g,%.9g,%.9g] eps_deg=[%.9g,%.9g,%.9g] psi0_deg=[%.9g,%.9g,%.9g] "
                "regulator=%s",
                d(c.kp[0]), d(c.kp[1]), d(c.kp[2]), d(c.ki[0]), d(c.ki[1]), d(c.ki[2]), d(c.eps_deg[0]),
                d(c.eps_deg[1]), d(c.eps_deg[2]), d(c.psi0_deg[0]), d(c.psi0_deg[1]), d(c.psi0_deg[2]),
                c.regulator == core::Regulator::Fixed     ? "fixed"
                : c.regulator == core::Regulator::Running ? "running"
                                                          : "offline");
  ok = metadata("compensator", v) && ok;
  std::snprintf(v, sizeof v, "window_s=%.9g min_rest_s=%.9g rest_gyr_rads=%.9g rest_acc_ms2=%.9g",
                d(p.gyro_bias.window_s), d(p.gyro_bias.min_rest_s), d(p.gyro_bias.rest_gyr_rads),
                d(p.gyro_bias.rest_acc_ms2));
  ok = metadata("gyro_bias", v) && ok;
  if (p.kind == core::EstimatorKind::Robust) {
    std::string r;
    for (const auto& f : core::kRobustFloatFields) {
      std::snprintf(v, sizeof v, "%s%s=%.9g", r.empty() ? "" : " ", f.key, d(p.robust.*f.member));
      r += v;
    }
    for (const auto& f : core::kRobustBoolFields) r += std::string(" ") + f.key + (p.robust.*f.member ? "=true" : "=false");
    ok = metadata("robust", r.c_str()) && ok;
  }
  ok = metadata("source", source != nullptr ? source : "") && ok;
  ok = metadata("quaternion", "qw,qx,qy,qz: Hamilton, scalar first, sensor -> earth in ENU (x east, y north, z up), w >= 0") && ok;
  ok = metadata("euler_frame", p.ekf.frame == core::NavFrame::Ned
                                   ? "NED (roll/pitch/yaw ZYX of sensor -> NED, degrees; yaw clockwise from magnetic north)"
                                   : "ENU (roll/pitch/yaw ZYX of sensor -> ENU, degrees; yaw counter-clockwise from east)") &&
       ok;
  ok = metadata("flags", "bit0 initialising, bit1 accel rejected, bit2 mag rejected, bit3 mag stale, bit4 gyro invalid, "
                         "bit5 dt out of range, bit6 at rest, bit7 mag disturbed (not used), bit8 heading from the "
                         "offset-corrected field, bit9 state found non-finite and started again") &&
       ok;
  ok = metadata("health", "bias_*_rads: gyro bias subtracted from the sample [rad/s]; mag_age_s: time since the last "
                          "accepted magnetometer update [s] (robust; 0 for the EKF)") &&
       ok;
  return ok;
}

bool EstimateCsvWriter::header() noexcept {
  if (f_ == nullptr) return false;
  if (header_done_) return true;
  header_done_ = true;
  return std::fputs("t_s,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,roll_comp_deg,pitch_comp_deg,yaw_comp_deg,flags,"
                    "bias_x_rads,bias_y_rads,bias_z_rads,mag_age_s\n",
                    f_) >= 0;
}

bool EstimateCsvWriter::write_row(double t_s, const core::Output& o) noexcept {
  if (f_ == nullptr) return false;
  if (!header_done_ && !header()) return false;
  auto d = [](float x) { return static_cast<double>(x); };
  const int n = std::snprintf(buf_.data(), buf_.size(),
                              "%.9f,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%u,%.6g,%.6g,%.6g,%.4f\n", t_s,
                              d(o.q[0]), d(o.q[1]), d(o.q[2]), d(o.q[3]), d(o.euler_deg[0]), d(o.euler_deg[1]),
                              d(o.euler_deg[2]), d(o.euler_comp_deg[0]), d(o.euler_comp_deg[1]),
                              d(o.euler_comp_deg[2]), static_cast<unsigned>(o.flags), d(o.gyro_bias_rads[0]),
                              d(o.gyro_bias_rads[1]), d(o.gyro_bias_rads[2]), d(o.mag_age_s));
  if (n < 0 || static_cast<std::size_t>(n) >= buf_.size()) return false;
  const auto len = static_cast<std::size_t>(n);
  if (std::fwrite(buf_.data(), 1, len, f_) != len) return false;
  ++rows_;
  return true;
}

}  // namespace ahrs::firmware::io
