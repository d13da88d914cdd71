// Replay CSV and estimate CSV writers. See csv_writers.hpp and ../shared/design/REPLAY_FORMAT.md.
#include "ahrs/firmware/io/csv_writers.hpp"

#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/robust_estimator.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/shown.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/types.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <sstream>
#include <charconv>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string_view>
#include <system_error>

#ifndef AHRS_VERSION
#define AHRS_VERSION "unknown"
#endif

namespace ahrs::firmware::io {

namespace {
constexpr float kNanF = std::numeric_limits<float>::quiet_NaN();

// `# key: value\n` into p (cap bytes, at least 2): one line, cut to cap. Its length, or 0.
std::size_t format_meta(char* p, std::size_t cap, const char* key, const char* value) noexcept {
  const int n = std::snprintf(p, cap, "# %s: %s\n", key, value);
  if (n < 0) return 0;
  const std::size_t len = std::min(static_cast<std::size_t>(n), cap - 1);
  // Keep it one line.
  for (std::size_t i = 0; i + 1 < len; ++i)
    if (p[i] == '\n' || p[i] == '\r') p[i] = ' ';
  if (static_cast<std::size_t>(n) >= cap) p[len - 1] = '\n';  // over-long value: cut, still one line
  return len;
}

// %.9g of a float (exact round trip); nan as "nan".
int put_float(char* p, std::size_t cap, float v) noexcept {
  if (std::isnan(v)) return std::snprintf(p, cap, "nan");
  return std::snprintf(p, cap, "%.9g", static_cast<double>(v));
}

}  // namespace

// ---- the file, in whole lines ------------------------------------------------------------------

// A .gz file's deflate state and output buffer (allocated at open: no heap per row).
struct CsvOutput::Gz {
  z_stream z{};
  std::array<unsigned char, 16384> out{};
  bool ready = false;  // deflateInit2 succeeded (deflateEnd owed)
  ~Gz() {
    if (ready) (void)deflateEnd(&z);
  }
};

CsvOutput::CsvOutput() noexcept = default;
CsvOutput::~CsvOutput() { (void)close(); }

namespace {
bool ends_with_gz(const std::string& p) { return p.size() > 3 && p.compare(p.size() - 3, 3, ".gz") == 0; }
}  // namespace

bool CsvOutput::write_all(const unsigned char* p, std::size_t n, int& err) noexcept {
  std::size_t off = 0;
  while (off < n) {
    const ssize_t w = ::write(fd_, p + off, n - off);
    if (w > 0) {
      off += static_cast<std::size_t>(w);
    } else if (w < 0 && errno == EINTR) {
      continue;
    } else {
      err = w < 0 ? errno : EIO;
      return false;
    }
  }
  return true;
}

// `n` bytes through deflate with flush `mode` (Z_SYNC_FLUSH, Z_FINISH), the output written.
bool CsvOutput::deflate_out(const char* data, std::size_t n, int mode, int& err) noexcept {
  z_stream& z = gz_->z;
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data));
  z.avail_in = static_cast<uInt>(n);
  do {
    z.next_out = gz_->out.data();
    z.avail_out = static_cast<uInt>(gz_->out.size());
    if (deflate(&z, mode) == Z_STREAM_ERROR) {
      err = EIO;
      return false;
    }
    const std::size_t have = gz_->out.size() - z.avail_out;
    if (have > 0 && !write_all(gz_->out.data(), have, err)) return false;
  } while (z.avail_out == 0);
  return true;
}

// A .gz file's block: one deflate with a sync flush, so that its rows are in the file when it
// returns. A failed write cuts the stream: a regular file is cut back to the end of the last
// block written (it decodes to whole lines), and nothing is written after it (torn_).
bool CsvOutput::write_gz_block() noexcept {
  int err = 0;
  const off_t start = torn_ ? -1 : ::lseek(fd_, 0, SEEK_CUR);
  if (!torn_ && deflate_out(block_.data(), len_, Z_SYNC_FLUSH, err)) {
    rows_ += block_rows_;
    block_rows_ = len_ = 0;
    return true;
  }
  if (!torn_) {
    ++write_failures_;
    errno_ = err;
    torn_ = true;
    if (regular_ && start >= 0 && ::ftruncate(fd_, start) == 0) (void)::lseek(fd_, start, SEEK_SET);
  }
  dropped_ += block_rows_;
  block_rows_ = len_ = 0;
  return false;
}

void CsvOutput::reset_counts() noexcept {
  header_done_ = false;
  torn_ = false;
  errno_ = 0;
  rows_ = dropped_ = block_rows_ = len_ = 0;
  write_failures_ = 0;
}

bool CsvOutput::open_path(const std::string& path, std::string& error) {
  (void)close();
  reset_counts();
  gz_.reset();
  if (path == "-") {
    std::fflush(stdout);  // what stdio holds goes first
    fd_ = STDOUT_FILENO;
    owned_ = false;
  } else {
    fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
    if (fd_ < 0) {
      error = shown(path) + ": cannot open for writing: " + std::strerror(errno);
      return false;
    }
    owned_ = true;
  }
  struct stat st {};
  regular_ = ::fstat(fd_, &st) == 0 && S_ISREG(st.st_mode);
  path_ = path;
  if (path != "-" && ends_with_gz(path)) {
    gz_ = std::make_unique<Gz>();
    // windowBits 15 + 16: a gzip wrapper (what gzip, zcat and the replay reader read)
    gz_->ready =
        deflateInit2(&gz_->z, Z_DEFAULT_COMPRESSION, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) == Z_OK;
    if (!gz_->ready) {
      (void)close();
      gz_.reset();
      error = path + ": cannot set up gzip compression (zlib deflateInit2 failed)";
      return false;
    }
  }
  return true;
}

// One write(2) per block (more only when the kernel takes part of it). On a failure the complete
// lines that reached the file stay, a partial last line is cut off, the rest is dropped.
bool CsvOutput::write_block() noexcept {
  if (len_ == 0 || fd_ < 0) return true;
  if (gz_) return write_gz_block();
  std::size_t off = 0;
  int err = 0;
  if (!torn_) {
    while (off < len_) {
      const ssize_t n = ::write(fd_, block_.data() + off, len_ - off);
      if (n > 0) {
        off += static_cast<std::size_t>(n);
      } else if (n < 0 && errno == EINTR) {
        continue;
      } else {
        err = n < 0 ? errno : EIO;  // 0 bytes taken for a non-empty write
        break;
      }
    }
  }
  if (off == len_) {
    rows_ += block_rows_;
    block_rows_ = len_ = 0;
    return true;
  }
  if (!torn_) {
    ++write_failures_;
    errno_ = err;
  }
  std::size_t keep = off;  // bytes of complete lines
  while (keep > 0 && block_[keep - 1] != '\n') --keep;
  if (keep < off) {
    // The file position is just after the `off` bytes written (also with O_APPEND).
    const off_t pos = ::lseek(fd_, 0, SEEK_CUR);
    const off_t cut = pos - static_cast<off_t>(off - keep);
    if (!regular_ || pos < 0 || ::ftruncate(fd_, cut) != 0 || ::lseek(fd_, cut, SEEK_SET) != cut) torn_ = true;
  }
  if (block_rows_ > 0) {
    const auto kept = static_cast<std::size_t>(std::count(block_.data(), block_.data() + keep, '\n'));
    rows_ += kept;
    dropped_ += block_rows_ - kept;
  }
  block_rows_ = len_ = 0;
  return false;
}

bool CsvOutput::make_room() noexcept {
  if (len_ < kBlockBytes) return true;  // block_ has kMaxLine bytes beyond kBlockBytes
  return write_block();
}

void CsvOutput::commit(std::size_t n, bool is_row) noexcept {
  len_ += n;
  if (is_row) ++block_rows_;
}

bool CsvOutput::metadata(const char* key, const char* value) noexcept {
  if (header_done_ || fd_ < 0) return false;
  if (block_rows_ > 0 && !write_block()) return false;
  const bool ok = make_room();
  const std::size_t n = format_meta(line(), kMaxLine, key, value);
  if (n == 0) return false;
  commit(n, false);
  return ok;
}

bool CsvOutput::flush() noexcept { return fd_ >= 0 && write_block(); }

bool CsvOutput::close() noexcept {
  if (fd_ < 0) return true;
  bool ok = write_block();
  if (gz_ && gz_->ready) {  // kept after close: compressed() still says what the file was
    int err = 0;
    if (!torn_ && !deflate_out(nullptr, 0, Z_FINISH, err)) {  // the last block and the gzip trailer
      ++write_failures_;
      errno_ = err;
      torn_ = true;
      ok = false;
    }
    (void)deflateEnd(&gz_->z);
    gz_->ready = false;
  }
  if (owned_) ok = ::close(fd_) == 0 && ok;
  fd_ = -1;
  owned_ = false;
  return ok;
}

// ---- replay CSV ----------------------------------------------------------------------------------

bool ReplayCsvWriter::open(const std::string& path, bool with_reference, std::string& error) {
  if (!open_path(path, error)) return false;
  with_ref_ = with_reference;
  return true;
}

bool ReplayCsvWriter::header() noexcept {
  if (!is_open()) return false;
  if (header_done_) return true;
  const char* h = with_ref_ ? "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,ref_qw,ref_qx,ref_qy,ref_qz,"
                              "moving,status\n"
                            : "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,status\n";
  (void)make_room();
  const std::size_t n = std::strlen(h);
  std::memcpy(line(), h, n);
  commit(n, false);
  // Written now: a file that cannot take its header is found at start-up, and rows are never
  // written without one.
  header_done_ = write_block();
  return header_done_;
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
  if (!is_open()) return false;
  if (!header_done_ && !header()) return refuse_row();
  const bool room_ok = make_room();
  char* p = line();
  const std::size_t cap = kMaxLine;
  std::size_t len = 0;
  auto room = [&] { return cap - len; };
  int k = std::snprintf(p, cap, "%.9f", row.t_s);
  if (k < 0 || static_cast<std::size_t>(k) >= room()) return refuse_row();
  len += static_cast<std::size_t>(k);
  auto add_f = [&](float v) {
    if (room() < 2) return false;
    p[len++] = ',';
    const int m = put_float(p + len, room(), v);
    if (m < 0 || static_cast<std::size_t>(m) >= room()) return false;
    len += static_cast<std::size_t>(m);
    return true;
  };
  for (float v : row.gyr_rads) if (!add_f(v)) return refuse_row();
  for (float v : row.acc_ms2) if (!add_f(v)) return refuse_row();
  for (float v : row.mag_uT) if (!add_f(v)) return refuse_row();
  if (with_ref_) {
    for (float v : row.ref_q) if (!add_f(v)) return refuse_row();
    k = std::snprintf(p + len, room(), ",%d", row.moving == 1 ? 1 : 0);
    if (k < 0 || static_cast<std::size_t>(k) >= room()) return refuse_row();
    len += static_cast<std::size_t>(k);
  }
  k = std::snprintf(p + len, room(), ",%u\n", static_cast<unsigned>(row.status));
  if (k < 0 || static_cast<std::size_t>(k) >= room()) return refuse_row();
  len += static_cast<std::size_t>(k);
  commit(len, true);
  return room_ok;
}


// ---- estimate writer -------------------------------------------------------------------------

bool EstimateCsvWriter::open(const std::string& path, std::string& error) { return open_path(path, error); }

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
    // the table's numbers, then its flags (the table lists them in that order; bias_seed_rads not)
    for (const auto& f : core::kRobustFields) {
      if (f.type == core::ParamType::Number) {
        std::snprintf(v, sizeof v, "%s%s=%.9g", r.empty() ? "" : " ", f.key, d(p.robust.*f.num));
        r += v;
      } else if (f.type == core::ParamType::Flag) {
        r += std::string(" ") + f.key + (p.robust.*f.flag ? "=true" : "=false");
      }
    }
    ok = metadata("robust", r.c_str()) && ok;
  }
  // Where the values came from: the keys (of this estimator kind) whose value is not the built-in
  // default_params.toml's (set by a params file, the run config or the command line); every other
  // key has the built-in value.
  std::string differing, same, used;
  compare_params(p, default_params(), differing, same);
  const bool robust = p.kind == core::EstimatorKind::Robust;
  std::istringstream keys(differing);
  for (std::string k; keys >> k;)
    if ((k.rfind("robust.", 0) == 0) == robust || k == "estimator") used += (used.empty() ? "" : " ") + k;
  ok = metadata("params_not_builtin", used.empty() ? "(none: all built-in)" : used.c_str()) && ok;
  ok = metadata("source", source != nullptr ? source : "") && ok;
  ok = metadata("quaternion",
                "qw,qx,qy,qz: Hamilton, scalar first, body -> ENU (x east, y north, z up), w >= 0") &&
       ok;
  ok = metadata("euler_frame",
                p.ekf.frame == core::NavFrame::Ned
                    ? "NED (roll/pitch/yaw ZYX of body -> NED, degrees; yaw clockwise from magnetic north)"
                    : "ENU (roll/pitch/yaw ZYX of body -> ENU, degrees; yaw counter-clockwise from east)") &&
       ok;
  ok = metadata("north", "magnetic (qw..qz, yaw_deg and yaw_comp_deg are relative to magnetic north: the "
                         "estimator's own frame, which the magnetometer defines; true heading = magnetic heading + "
                         "the magnetic declination, east positive)") &&
       ok;
  ok = metadata(
           "flags",
           "bit0 initialising, bit1 accel rejected, bit2 mag rejected, bit3 mag stale, bit4 gyro invalid, "
           "bit5 dt out of range, bit6 at rest, bit7 mag disturbed (not used), bit8 heading from the "
           "offset-corrected field, bit9 state found non-finite and started again, bit10 sensor "
           "frozen (identical reads: attitude held, not valid), bit11 stall, bit12 no heading (the "
           "magnetometer has not set one)") &&
       ok;
  ok = metadata("health", "bias_*_rads: gyro bias subtracted from the sample [rad/s]; mag_age_s: time since the last "
                          "accepted magnetometer update [s] (robust; 0 for the EKF)") &&
       ok;
  return ok;
}

bool EstimateCsvWriter::declination_metadata(const core::Declination& d) noexcept {
  if (!d.known) return metadata("declination_deg", "none (no declination configured: the telemetry streams are "
                                                   "relative to magnetic north too)");
  char v[320];
  std::snprintf(v, sizeof v,
                "%.9g (east positive; the telemetry streams (MAVLink, NMEA $HCHDT/$PTNTHTM, text) are relative to "
                "true north = magnetic + %.9g deg; this file stays relative to magnetic north)",
                d.deg, d.deg);
  return metadata("declination_deg", v);
}

bool EstimateCsvWriter::header() noexcept {
  if (!is_open()) return false;
  if (header_done_) return true;
  static constexpr std::string_view h =
      "t_s,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,roll_comp_deg,pitch_comp_deg,yaw_comp_deg,flags,"
      "bias_x_rads,bias_y_rads,bias_z_rads,mag_age_s\n";
  (void)make_room();
  std::memcpy(line(), h.data(), h.size());
  commit(h.size(), false);
  header_done_ = write_block();  // at once, as ReplayCsvWriter::header()
  return header_done_;
}

bool EstimateCsvWriter::write_row(double t_s, const core::Output& o) noexcept {
  if (!is_open()) return false;
  if (!header_done_ && !header()) return refuse_row();
  const bool room_ok = make_room();
  auto d = [](float x) { return static_cast<double>(x); };
  const int n = std::snprintf(line(), kMaxLine,
                              "%.9f,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%u,%.6g,%.6g,%.6g,%.4f\n", t_s,
                              d(o.q[0]), d(o.q[1]), d(o.q[2]), d(o.q[3]), d(o.euler_deg[0]), d(o.euler_deg[1]),
                              d(o.euler_deg[2]), d(o.euler_comp_deg[0]), d(o.euler_comp_deg[1]),
                              d(o.euler_comp_deg[2]), static_cast<unsigned>(o.flags), d(o.gyro_bias_rads[0]),
                              d(o.gyro_bias_rads[1]), d(o.gyro_bias_rads[2]), d(o.mag_age_s));
  if (n < 0 || static_cast<std::size_t>(n) >= kMaxLine) return refuse_row();
  commit(static_cast<std::size_t>(n), true);
  return room_ok;
}

// ---- one file, two names ---------------------------------------------------------------------

namespace {

// What a path names: the existing file (device, inode, mode), or the absolute normalised path it
// would be created at.
struct FileIdentity {
  bool exists = false;
  dev_t dev = 0;
  ino_t ino = 0;
  mode_t mode = 0;
  dev_t rdev = 0;  // the device a character / block special file stands for
  std::string path;
};

FileIdentity identity(const std::string& p) {
  namespace fs = std::filesystem;
  FileIdentity id;
  struct stat st {};
  if (p == "-" ? ::fstat(STDOUT_FILENO, &st) == 0 : ::stat(p.c_str(), &st) == 0) {
    id.exists = true;
    id.dev = st.st_dev;
    id.ino = st.st_ino;
    id.mode = st.st_mode;
    id.rdev = st.st_rdev;
    return id;
  }
  if (p == "-") {
    id.path = p;  // "-": standard output, closed
    return id;
  }
  // A dangling symlink: opening it for writing creates its target.
  fs::path cur = p;
  std::error_code ec;
  for (int hops = 0; hops < 40 && fs::is_symlink(fs::symlink_status(cur, ec)); ++hops) {
    const fs::path target = fs::read_symlink(cur, ec);
    if (ec) break;
    cur = target.is_absolute() ? target : cur.parent_path() / target;
  }
  fs::path abs = fs::absolute(cur, ec);
  if (ec) abs = cur;
  const fs::path norm = fs::weakly_canonical(abs, ec);
  id.path = (ec ? abs.lexically_normal() : norm).string();
  return id;
}

// /dev/null, /dev/zero, /dev/full: the kernel's memory character devices (major 1) keep nothing.
bool keeps_nothing(const FileIdentity& id) { return id.exists && S_ISCHR(id.mode) && major(id.rdev) == 1; }

}  // namespace

bool same_file(const std::string& a, const std::string& b) {
  const FileIdentity x = identity(a), y = identity(b);
  if (x.exists != y.exists) return false;
  if (!x.exists) return x.path == y.path;
  if (x.dev != y.dev || x.ino != y.ino) return false;
  return !keeps_nothing(x);
}

std::string check_distinct_paths(const std::vector<NamedPath>& paths) {
  for (std::size_t i = 0; i < paths.size(); ++i) {
    for (std::size_t j = i + 1; j < paths.size(); ++j) {
      const NamedPath& a = paths[i];
      const NamedPath& b = paths[j];
      if (a.path.empty() || b.path.empty() || (!a.output && !b.output)) continue;
      if (!same_file(a.path, b.path)) continue;
      const std::string names =
          a.option + " '" + shown(a.path) + "' and " + b.option + " '" + shown(b.path) + "'";
      if (!a.output || !b.output)
        return names + " are the same file: the output would overwrite the input it reads; give another path";
      return names + " are the same file: two outputs would overwrite or interleave with each other; give "
                     "each its own path";
    }
  }
  return {};
}

}  // namespace ahrs::firmware::io
