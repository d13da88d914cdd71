// Replay CSV reader. See replay_csv.hpp and ../shared/design/REPLAY_FORMAT.md.
#include "ahrs/firmware/io/replay_csv.hpp"

#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/robust_estimator.hpp"
#include "ahrs/firmware/io/shown.hpp"

#include <zlib.h>

#include <algorithm>
#include <charconv>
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

// Column indices of the known columns (-1 when absent).
enum Col : int {
  kT = 0,
  kGx, kGy, kGz,
  kAx, kAy, kAz,
  kMx, kMy, kMz,
  kQw, kQx, kQy, kQz,
  kMoving,
  kStatus,
  kTemp,  // optional die temperature [deg C]: a gyro temperature calibration needs it
  kNumKnown
};
constexpr const char* kKnownNames[kNumKnown] = {
    "t_s",    "gyr_x",  "gyr_y",  "gyr_z",  "acc_x",  "acc_y", "acc_z",  "mag_x",
    "mag_y",  "mag_z",  "ref_qw", "ref_qx", "ref_qy", "ref_qz", "moving", "status", "temp_degC"};

std::string where(const std::string& path, std::size_t line, std::size_t col) {
  return path + ":" + std::to_string(line) + ":" + std::to_string(col) + ": ";
}

std::string show(std::string_view s) { return "'" + shown(s) + "'"; }

bool is_nan_text(std::string_view s) {
  if (s.size() != 3 && s.size() != 4) return false;
  std::string_view v = s;
  if (v.front() == '-' || v.front() == '+') v.remove_prefix(1);
  if (v.size() != 3) return false;
  return (v[0] == 'n' || v[0] == 'N') && (v[1] == 'a' || v[1] == 'A') && (v[2] == 'n' || v[2] == 'N');
}

// Parses a complete number; nan only when allow_nan. Returns "" on success, else what was wrong.
template <typename T>
std::string parse_number(std::string_view field, bool allow_nan, T& value) {
  if (field.empty()) return "expected a number, found an empty field";
  if (is_nan_text(field)) {
    if (!allow_nan) return "expected a finite number, found " + show(field) + " (nan is allowed only in ref_* columns, and in sensor columns of rows whose status flags a dropout)";
    value = std::numeric_limits<T>::quiet_NaN();
    return {};
  }
  const char* b = field.data();
  const char* e = b + field.size();
  if (*b == '+') ++b;  // from_chars does not take a leading '+'
  auto [ptr, ec] = std::from_chars(b, e, value);
  if (ec == std::errc::result_out_of_range) return "expected a number in range, found " + show(field);
  if (ec != std::errc() || ptr == b) return "expected a number, found " + show(field);
  if (ptr != e) {
    return "expected a number, found " + show(field) + " (trailing " + show(std::string_view(ptr, static_cast<std::size_t>(e - ptr))) + ")";
  }
  if (!std::isfinite(value)) return "expected a finite number, found " + show(field);
  return {};
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

// Lines of a plain or gzip file through one fixed buffer (kMaxLineBytes + one read chunk).
class LineReader {
 public:
  LineReader() = default;
  ~LineReader() { close(); }
  LineReader(const LineReader&) = delete;
  LineReader& operator=(const LineReader&) = delete;

  bool open(const std::string& path, std::string& error) {
    path_ = &path;
    f_ = gzopen(path.c_str(), "rb");
    if (f_ == nullptr) {
      error = shown(path) + ": cannot open: " + std::strerror(errno);
      return false;
    }
    (void)gzbuffer(f_, kChunk);
    buf_.assign(ReplayStream::kMaxLineBytes + kChunk, '\0');
    return true;
  }
  void close() {
    if (f_ != nullptr) gzclose(f_);
    f_ = nullptr;
  }
  // 1: a line (without '\n'; `terminated` false for a last line without one); 0: end of file;
  // -1: error (read error, a line longer than kMaxLineBytes).
  int next(std::string_view& line, bool& terminated, std::size_t line_no, std::string& error) {
    for (;;) {
      const char* b = buf_.data() + begin_;
      const void* nl = std::memchr(b, '\n', end_ - begin_);
      if (nl != nullptr) {
        const auto len = static_cast<std::size_t>(static_cast<const char*>(nl) - b);
        line = std::string_view(b, len);
        terminated = true;
        begin_ += len + 1;
        return 1;
      }
      if (eof_) {
        if (begin_ == end_) return 0;
        line = std::string_view(b, end_ - begin_);
        terminated = false;
        begin_ = end_;
        return 1;
      }
      if (end_ - begin_ >= ReplayStream::kMaxLineBytes) {
        error = where(*path_, line_no, 1) + "expected a line of at most " +
                std::to_string(ReplayStream::kMaxLineBytes) + " bytes, found a longer one";
        return -1;
      }
      if (!fill(error)) return -1;
    }
  }
  [[nodiscard]] std::uint64_t compressed_offset() const noexcept {
    const auto o = f_ != nullptr ? gzoffset(f_) : -1;  // z_off_t: 64-bit on armhf with large-file support
    return o > 0 ? static_cast<std::uint64_t>(o) : 0;
  }

 private:
  static constexpr unsigned kChunk = 1u << 16;

  bool fill(std::string& error) {
    if (begin_ != 0) {
      std::memmove(buf_.data(), buf_.data() + begin_, end_ - begin_);
      end_ -= begin_;
      begin_ = 0;
    }
    const std::size_t room = std::min<std::size_t>(buf_.size() - end_, kChunk);
    const int n = gzread(f_, buf_.data() + end_, static_cast<unsigned>(room));
    if (n < 0) {
      int code = 0;
      const char* msg = gzerror(f_, &code);
      error = *path_ + ": read error after " + std::to_string(total_) + " bytes: " + (msg ? msg : "?") +
              " (corrupt or truncated gzip file?)";
      return false;
    }
    if (n == 0) {
      // A gzip stream cut short returns the data it had and then Z_BUF_ERROR at the end.
      int code = 0;
      const char* msg = gzerror(f_, &code);
      if (code != Z_OK && code != Z_STREAM_END) {
        error = *path_ + ": " + (msg ? msg : "read error") + " after " + std::to_string(total_) +
                " bytes (truncated gzip file?)";
        return false;
      }
      eof_ = true;
      return true;
    }
    end_ += static_cast<std::size_t>(n);
    total_ += static_cast<std::uint64_t>(n);
    return true;
  }

  const std::string* path_ = nullptr;
  gzFile f_ = nullptr;
  std::string buf_;
  std::size_t begin_ = 0, end_ = 0;
  std::uint64_t total_ = 0;
  bool eof_ = false;
};

// "file:line:column: " of the first NUL byte: the text is not text.
bool check_no_nul(const std::string& path, const std::string& text, std::string& error) {
  const std::size_t z = text.find('\0');
  if (z == std::string::npos) return true;
  const std::size_t l =
      static_cast<std::size_t>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(z), '\n')) + 1;
  const std::size_t ls = text.rfind('\n', z);
  error = where(path, l, z - (ls == std::string::npos ? 0 : ls + 1) + 1) +
          "expected text, found a NUL byte (binary or corrupt file)";
  return false;
}

// Counts the rows whose magnetometer reads exactly 0, 0, 0 (one warning for all of them, at the end):
// a real AK8963 always has noise, so that is a dead or absent magnetometer (or columns filled with
// zeros), and the estimators run 6-axis on those rows, without a heading.
class MagZeroCounter {
 public:
  void add(std::size_t index, const ReplayRow& r) {
    if ((r.status & kStatusMagUnusable) != 0) return;
    if (!(r.mag_uT[0] == 0.0f && r.mag_uT[1] == 0.0f && r.mag_uT[2] == 0.0f)) return;
    if (n_ == 0) {
      first_index_ = index;
      first_t_ = r.t_s;
    }
    ++n_;
  }
  void warn(ReplayInfo& info, std::size_t rows) const {
    if (n_ == 0) return;
    char buf[480];
    std::snprintf(
        buf, sizeof buf,
        "%s: the magnetometer columns are exactly 0, 0, 0 on %zu of %zu rows (first: data row %zu, t_s "
        "= %.9g): no magnetometer (dead, not connected or not recorded); the estimators run 6-axis on "
        "those rows, without a heading (flags mag_rejected and no_heading), so a heading error scored "
        "there means nothing",
        info.path.c_str(), n_, rows, first_index_ + 1, first_t_);
    info.warnings.push_back({buf});
  }

 private:
  std::size_t n_ = 0, first_index_ = 0;
  double first_t_ = 0.0;
};

// Counts the steps longer than 3 nominal periods (one warning for all of them, at the end).
class GapCounter {
 public:
  void start(double rate) { limit_ = rate > 0.0 ? 3.0 / rate : 0.0; rate_ = rate; }
  // Row `index` (0-based) at t_s after the previous row at prev_t.
  void add(std::size_t index, double t_s, double prev_t, ReplayInfo& info) {
    const double dt = t_s - prev_t;
    if (!(limit_ > 0.0) || !(dt > limit_)) return;
    if (info.gap_count == 0) {
      first_index_ = index;
      first_t_ = t_s;
    }
    ++info.gap_count;
    info.max_gap_s = std::max(info.max_gap_s, dt);
  }
  void warn(ReplayInfo& info) const {
    if (info.gap_count == 0) return;
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "%s: %zu time gap(s) longer than 3 nominal periods (%.6g s at %.6g Hz); largest %.6g s; "
                  "first before t_s = %.9g (data row %zu)",
                  info.path.c_str(), info.gap_count, limit_, rate_, info.max_gap_s, first_t_, first_index_ + 1);
    info.warnings.push_back({buf});
  }

 private:
  double limit_ = 0.0, rate_ = 0.0, first_t_ = 0.0;
  std::size_t first_index_ = 0;
};

// The line parser of both readers: metadata lines, the header, then the data rows, line by line.
class ReplayParser {
 public:
  enum class Step { kNext, kRow, kStop, kFail };
  ReplayParser(const std::string& path, const ReadOptions& options, ReplayInfo& out, std::string& error)
      : path_(path), options_(options), out_(out), error_(error) {
    idx_.fill(-1);
    fields_.reserve(64);
    field_col_.reserve(64);
  }
  // One line (line numbers count from 1 per call); kRow: row() holds the parsed row.
  Step on_line(std::string_view line, bool terminated);
  [[nodiscard]] const ReplayRow& row() const noexcept { return row_; }
  [[nodiscard]] std::size_t line_no() const noexcept { return line_no_; }
  // At the end of the file: the header and at least one row seen; else false with the error.
  bool check_complete();
  // The nominal rate: metadata rate_hz if present and valid, else 1 / median dt of `t`.
  bool nominal_rate(const std::vector<double>& t, double& rate);

 private:
  void metadata_line(std::string_view line);
  void split(std::string_view line);
  bool header(std::string_view line, bool terminated);
  bool header_names();
  bool header_columns(bool terminated);
  [[nodiscard]] std::string found_columns() const;
  Step parse_row(std::string_view line, bool terminated);
  bool row_status(ReplayRow& r);
  bool row_sensors(ReplayRow& r);
  bool row_reference_and_moving(ReplayRow& r);
  std::pair<std::string_view, std::size_t> field(int k) const {
    const auto i = static_cast<std::size_t>(idx_[static_cast<std::size_t>(k)]);
    return {fields_[i], field_col_[i]};
  }
  bool fail(int k, const std::string& what) {
    error_ = where(path_, line_no_, field(k).second) + kKnownNames[k] + ": " + what;
    return false;
  }

  const std::string& path_;
  const ReadOptions& options_;
  ReplayInfo& out_;
  std::string& error_;
  std::array<int, kNumKnown> idx_{};
  std::size_t ncols_ = 0;
  bool have_header_ = false;
  bool blank_warned_ = false;
  std::size_t header_line_ = 0;
  std::vector<std::string_view> fields_;
  std::vector<std::size_t> field_col_;  // 1-based character column of each field
  std::size_t line_no_ = 0;
  double prev_t_ = 0.0;
  std::size_t prev_line_ = 0;
  std::size_t rows_ = 0;
  ReplayRow row_{};
};

ReplayParser::Step ReplayParser::on_line(std::string_view line, bool terminated) {
  ++line_no_;
  // A UTF-8 byte order mark before the first line (a spreadsheet's "CSV UTF-8") is no character.
  if (line_no_ == 1 && line.substr(0, 3) == "\xEF\xBB\xBF") line.remove_prefix(3);
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  if (const void* z = std::memchr(line.data(), '\0', line.size())) {
    error_ = where(path_, line_no_, static_cast<std::size_t>(static_cast<const char*>(z) - line.data()) + 1) +
             "expected text, found a NUL byte (binary or corrupt file)";
    return Step::kFail;
  }
  if (trim(line).empty()) {  // blank lines carry nothing; among the data rows they are worth a word
    if (have_header_ && !blank_warned_) {
      blank_warned_ = true;
      out_.warnings.push_back({path_ + ":" + std::to_string(line_no_) +
                               ": a blank line among the data rows (skipped; later ones are skipped without a warning)"});
    }
    return Step::kNext;
  }
  if (line.front() == '#') {
    metadata_line(line);
    return Step::kNext;
  }
  split(line);
  if (!have_header_) return header(line, terminated) ? Step::kNext : Step::kFail;
  return parse_row(line, terminated);
}

// `# key: value`; lines without a colon are plain comments.
void ReplayParser::metadata_line(std::string_view line) {
  std::string_view body = line.substr(1);
  const std::size_t colon = body.find(':');
  if (colon == std::string_view::npos) return;
  std::string key(trim(body.substr(0, colon)));
  std::string value(trim(body.substr(colon + 1)));
  if (!key.empty()) out_.metadata.emplace_back(std::move(key), std::move(value));
}

// Splits into fields with their columns.
void ReplayParser::split(std::string_view line) {
  fields_.clear();
  field_col_.clear();
  std::size_t fs = 0;
  for (std::size_t i = 0; i <= line.size(); ++i) {
    if (i == line.size() || line[i] == ',') {
      fields_.push_back(line.substr(fs, i - fs));
      field_col_.push_back(fs + 1);
      fs = i + 1;
    }
  }
}

bool ReplayParser::header(std::string_view line, bool terminated) {
  header_line_ = line_no_;
  if (!header_names()) return false;
  ncols_ = fields_.size();
  if (!header_columns(terminated)) return false;
  have_header_ = true;
  if (!terminated) {
    error_ = where(path_, line_no_, line.size() + 1) +
             "expected an end of line after the header, found the end of the file (truncated?)";
    return false;
  }
  return true;
}

// Column names: not empty, unique; the known ones go to idx_.
bool ReplayParser::header_names() {
  for (std::size_t i = 0; i < fields_.size(); ++i) {
    const std::string name(trim(fields_[i]));
    if (name.empty()) {
      error_ = where(path_, line_no_, field_col_[i]) + "expected a column name in the header, found an empty field";
      return false;
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (out_.columns[j] == name) {
        error_ = where(path_, line_no_, field_col_[i]) + "expected unique column names, found " + show(name) +
                 " again (first at column " + std::to_string(field_col_[j]) + ")";
        return false;
      }
    }
    out_.columns.push_back(name);
    for (int k = 0; k < kNumKnown; ++k)
      if (name == kKnownNames[k]) idx_[static_cast<std::size_t>(k)] = static_cast<int>(i);
  }
  return true;
}

// "N columns: 'a', 'b', ..." (the first 20), for the missing-column error; a column that holds a
// known name among other characters (spaces, quotes, a stray byte) is pointed out.
std::string ReplayParser::found_columns() const {
  constexpr std::size_t kListed = 20;
  const std::vector<std::string>& cols = out_.columns;
  std::string s = std::to_string(cols.size()) + (cols.size() == 1 ? " column: " : " columns: ");
  for (std::size_t i = 0; i < cols.size() && i < kListed; ++i) s += (i ? ", " : "") + show(cols[i]);
  if (cols.size() > kListed) s += ", ...";
  for (std::size_t i = 0; i < cols.size(); ++i)
    for (int k = kT; k <= kMz; ++k)
      if (idx_[static_cast<std::size_t>(k)] < 0 && cols[i] != kKnownNames[k] &&
          cols[i].find(kKnownNames[k]) != std::string::npos)
        return s + " (column " + std::to_string(i + 1) + " holds " + kKnownNames[k] +
               " among other characters)";
  return s;
}

// The required columns, the reference (all four or none), the optional ones.
bool ReplayParser::header_columns(bool terminated) {
  std::string missing;
  for (int k = kT; k <= kMz; ++k)
    if (idx_[static_cast<std::size_t>(k)] < 0) missing += std::string(missing.empty() ? "" : ", ") + kKnownNames[k];
  if (!missing.empty()) {
    error_ = where(path_, line_no_, 1) +
             "expected a header with t_s, gyr_x..z, acc_x..z, mag_x..z; missing: " + missing + "; found " +
             found_columns() + (terminated ? "" : " (and no data rows)");
    return false;
  }
  int nref = 0;
  for (int k = kQw; k <= kQz; ++k) nref += idx_[static_cast<std::size_t>(k)] >= 0 ? 1 : 0;
  if (nref != 0 && nref != 4) {
    error_ = where(path_, line_no_, 1) + "expected all four of ref_qw, ref_qx, ref_qy, ref_qz or none, found " +
             std::to_string(nref);
    return false;
  }
  out_.has_ref = nref == 4;
  out_.has_moving = idx_[kMoving] >= 0;
  out_.has_status = idx_[kStatus] >= 0;
  out_.has_temp = idx_[kTemp] >= 0;
  if (options_.require_reference && !out_.has_ref) {
    error_ = where(path_, line_no_, 1) +
             "expected ref_qw, ref_qx, ref_qy, ref_qz columns (a reference is needed), found none";
    return false;
  }
  return true;
}

ReplayParser::Step ReplayParser::parse_row(std::string_view line, bool terminated) {
  if (!terminated) {
    const std::string msg = where(path_, line_no_, line.size() + 1) +
                            "expected an end of line, found the end of the file: the last line is truncated";
    if (!options_.allow_truncated_last_line) {
      error_ = msg + " (pass --allow-truncated to drop it)";
      return Step::kFail;
    }
    out_.warnings.push_back({msg + "; dropped"});
    ++out_.truncated_rows_dropped;
    return Step::kStop;
  }
  if (fields_.size() != ncols_) {
    const std::size_t c = fields_.size() < ncols_ ? line.size() + 1 : field_col_[ncols_];
    error_ = where(path_, line_no_, c) + "expected " + std::to_string(ncols_) + " fields (header line " +
             std::to_string(header_line_) + "), found " + std::to_string(fields_.size());
    return Step::kFail;
  }
  ReplayRow& r = row_;
  r = ReplayRow{};
  r.ref_q = {kNanF, kNanF, kNanF, kNanF};
  if (!row_status(r) || !row_sensors(r) || !row_reference_and_moving(r)) return Step::kFail;
  r.mag_fresh = (r.status & kStatusMagNotFresh) == 0 && std::isfinite(r.mag_uT[0]) && std::isfinite(r.mag_uT[1]) &&
                std::isfinite(r.mag_uT[2]);
  if (rows_ != 0 && !(r.t_s > prev_t_)) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "expected t_s to increase strictly, found %.9g after %.9g (line %zu)", r.t_s,
                  prev_t_, prev_line_);
    fail(kT, buf);
    return Step::kFail;
  }
  prev_t_ = r.t_s;
  prev_line_ = line_no_;
  ++rows_;
  return Step::kRow;
}

// status first: it decides where nan is allowed.
bool ReplayParser::row_status(ReplayRow& r) {
  if (!out_.has_status) return true;
  const std::string_view f = field(kStatus).first;
  std::uint32_t s = 0;
  const char* b = f.data();
  const char* e = b + f.size();
  auto [ptr, ec] = std::from_chars(b, e, s);
  if (f.empty() || ec != std::errc() || ptr != e)
    return fail(kStatus, "expected an unsigned integer (flag bits), found " + show(f));
  r.status = s;
  return true;
}

// t_s, gyr_*, acc_*, mag_*.
bool ReplayParser::row_sensors(ReplayRow& r) {
  const bool sensor_nan_ok = (r.status & kStatusSensorDropout) != 0;
  const bool mag_nan_ok = (r.status & kStatusMagUnusable) != 0 || sensor_nan_ok;
  {
    const std::string why = parse_number(field(kT).first, false, r.t_s);
    if (!why.empty()) return fail(kT, why);
  }
  for (int k = kGx; k <= kMz; ++k) {
    const bool nan_ok = k >= kMx ? mag_nan_ok : sensor_nan_ok;
    float v = 0.0f;
    const std::string why = parse_number(field(k).first, nan_ok, v);
    if (!why.empty()) return fail(k, why);
    const auto a = static_cast<std::size_t>((k - kGx) % 3);
    if (k <= kGz) r.gyr_rads[a] = v;
    else if (k <= kAz) r.acc_ms2[a] = v;
    else r.mag_uT[a] = v;
  }
  return true;
}

bool ReplayParser::row_reference_and_moving(ReplayRow& r) {
  if (out_.has_ref) {
    for (int k = kQw; k <= kQz; ++k) {
      float v = 0.0f;
      const std::string why = parse_number(field(k).first, true, v);
      if (!why.empty()) return fail(k, why);
      r.ref_q[static_cast<std::size_t>(k - kQw)] = v;
    }
  }
  if (out_.has_moving) {
    const std::string_view f = field(kMoving).first;
    if (f == "0") r.moving = 0;
    else if (f == "1") r.moving = 1;
    else return fail(kMoving, "expected 0 or 1, found " + show(f));
  }
  if (out_.has_temp) {
    float v = 0.0f;
    const std::string why = parse_number(field(kTemp).first, false, v);
    if (!why.empty()) return fail(kTemp, why);
    r.temp_degC = v;
  }
  return true;
}

bool ReplayParser::check_complete() {
  if (!have_header_) {
    error_ = path_ + ":" + std::to_string(line_no_) +
             ":1: expected a header line (t_s,gyr_x,...), found the end of the file";
    return false;
  }
  if (rows_ == 0) {
    error_ = path_ + ":" + std::to_string(line_no_ + 1) + ":1: expected data rows after the header, found none";
    return false;
  }
  return true;
}

bool ReplayParser::nominal_rate(const std::vector<double>& t, double& rate) {
  rate = 0.0;
  if (const std::string* r = out_.meta("rate_hz")) {
    double v = 0.0;
    const std::string why = parse_number(std::string_view(*r), false, v);
    if (!why.empty() || !(v > 0.0)) {
      error_ = path_ + ": metadata rate_hz: expected a positive number, found " + show(*r);
      return false;
    }
    rate = v;
  } else if (t.size() >= 2) {
    std::vector<double> dts;
    dts.reserve(t.size() - 1);
    for (std::size_t i = 1; i < t.size(); ++i) dts.push_back(t[i] - t[i - 1]);
    std::nth_element(dts.begin(), dts.begin() + static_cast<std::ptrdiff_t>(dts.size() / 2), dts.end());
    rate = 1.0 / dts[dts.size() / 2];
  }
  return true;
}

// The whole-file readers: every row into out.rows, then the rate (median over all rows) and gaps.
// `next_line` yields (line, terminated) as LineReader::next does.
template <typename NextLine>
bool parse_all(const std::string& path, const ReadOptions& options, ReplayData& out, std::string& error,
               NextLine&& next_line) {
  ReplayParser parser(path, options, out, error);
  for (;;) {
    std::string_view line;
    bool terminated = true;
    const int got = next_line(line, terminated, parser.line_no() + 1);
    if (got < 0) return false;
    if (got == 0) break;
    const ReplayParser::Step step = parser.on_line(line, terminated);
    if (step == ReplayParser::Step::kFail) return false;
    if (step == ReplayParser::Step::kStop) break;
    if (step == ReplayParser::Step::kRow) {
      out.rows.push_back(parser.row());
      if (options.max_rows != 0 && out.rows.size() >= options.max_rows) break;
    }
  }
  if (!parser.check_complete()) return false;
  std::vector<double> t;
  if (out.meta("rate_hz") == nullptr) {
    t.reserve(out.rows.size());
    for (const ReplayRow& r : out.rows) t.push_back(r.t_s);
  }
  double rate = 0.0;
  if (!parser.nominal_rate(t, rate)) return false;
  out.rate_hz = rate;
  GapCounter gaps;
  gaps.start(rate);
  for (std::size_t i = 1; i < out.rows.size(); ++i) gaps.add(i, out.rows[i].t_s, out.rows[i - 1].t_s, out);
  gaps.warn(out);
  MagZeroCounter zeros;
  for (std::size_t i = 0; i < out.rows.size(); ++i) zeros.add(i, out.rows[i]);
  zeros.warn(out, out.rows.size());
  return true;
}

}  // namespace

const std::string* ReplayInfo::meta(const std::string& key) const {
  for (const auto& kv : metadata)
    if (kv.first == key) return &kv.second;
  return nullptr;
}

std::size_t ReplayData::scored_rows() const {
  std::size_t n = 0;
  for (const ReplayRow& r : rows)
    if (r.moving == 1 && std::isfinite(r.ref_q[0]) && std::isfinite(r.ref_q[1]) && std::isfinite(r.ref_q[2]) &&
        std::isfinite(r.ref_q[3]))
      ++n;
  return n;
}

bool read_replay_csv(const std::string& path, ReplayData& out, std::string& error, const ReadOptions& options) {
  out = ReplayData{};
  out.path = path;
  LineReader reader;
  if (!reader.open(path, error)) return false;
  bool any = false;
  auto next_line = [&](std::string_view& line, bool& terminated, std::size_t line_no) {
    const int got = reader.next(line, terminated, line_no, error);
    if (got == 0 && !any) {
      error = path + ": empty file (expected metadata lines and a header)";
      return -1;
    }
    any = true;
    return got;
  };
  return parse_all(path, options, out, error, next_line);
}

bool parse_replay_csv(const std::string& path, const std::string& text, ReplayData& out, std::string& error,
                      const ReadOptions& options) {
  out = ReplayData{};
  out.path = path;
  if (text.empty()) {
    error = path + ": empty file (expected metadata lines and a header)";
    return false;
  }
  if (!check_no_nul(path, text, error)) return false;
  std::size_t pos = 0;
  auto next_line = [&](std::string_view& line, bool& terminated, std::size_t) {
    if (pos >= text.size()) return 0;
    const std::size_t nl = text.find('\n', pos);
    terminated = nl != std::string::npos;
    const std::size_t end = terminated ? nl : text.size();
    line = std::string_view(text.data() + pos, end - pos);
    pos = terminated ? nl + 1 : text.size();
    return 1;
  };
  return parse_all(path, options, out, error, next_line);
}

// ---- ReplayStream ------------------------------------------------------------------------------

struct ReplayStream::Impl {
  Impl(const std::string& p, const ReadOptions& o) : path(p), options(o), parser(path, options, info, error) {
    info.path = path;
  }
  // The parser's next row; Error also for a read error.
  Next read_row(ReplayRow& row);
  Next deliver(const ReplayRow& in, ReplayRow& row);

  std::string path;
  ReadOptions options;
  ReplayInfo info;
  std::string error;
  LineReader reader;
  ReplayParser parser;
  GapCounter gaps;
  MagZeroCounter mag_zeros;
  std::vector<ReplayRow> ahead;  // the look-ahead rows, served first
  std::size_t ahead_next = 0;
  Next pending = Next::Row;      // End / Error once the file is done (served after `ahead`)
  std::size_t delivered = 0;
  double prev_t = 0.0;
  bool any_bytes = false;
  bool finished = false;         // gaps warning written
  std::uint64_t file_size = 0;
};

ReplayStream::Next ReplayStream::Impl::read_row(ReplayRow& row) {
  for (;;) {
    std::string_view line;
    bool terminated = true;
    const int got = reader.next(line, terminated, parser.line_no() + 1, error);
    if (got < 0) return Next::Error;
    if (got == 0) {
      if (!any_bytes) {
        error = path + ": empty file (expected metadata lines and a header)";
        return Next::Error;
      }
      return Next::End;
    }
    any_bytes = true;
    const ReplayParser::Step step = parser.on_line(line, terminated);
    if (step == ReplayParser::Step::kFail) return Next::Error;
    if (step == ReplayParser::Step::kStop) return Next::End;
    if (step == ReplayParser::Step::kRow) {
      row = parser.row();
      return Next::Row;
    }
  }
}

ReplayStream::Next ReplayStream::Impl::deliver(const ReplayRow& in, ReplayRow& row) {
  if (delivered != 0) gaps.add(delivered, in.t_s, prev_t, info);
  mag_zeros.add(delivered, in);
  prev_t = in.t_s;
  row = in;
  ++delivered;
  return Next::Row;
}

ReplayStream::ReplayStream() = default;
ReplayStream::~ReplayStream() = default;

bool ReplayStream::open(const std::string& path, std::string& error, const ReadOptions& options) {
  impl_ = std::make_unique<Impl>(path, options);
  Impl& m = *impl_;
  if (!m.reader.open(path, m.error)) {
    error = m.error;
    return false;
  }
  {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (f != nullptr && std::fseek(f, 0, SEEK_END) == 0) {
      const long n = std::ftell(f);
      m.file_size = n > 0 ? static_cast<std::uint64_t>(n) : 0;
    }
    if (f != nullptr) std::fclose(f);
  }
  const std::size_t want =
      options.max_rows != 0 ? std::min(options.max_rows, kLookaheadRows) : kLookaheadRows;
  m.ahead.reserve(want);
  while (m.ahead.size() < want) {
    ReplayRow r;
    const Next n = m.read_row(r);
    if (n == Next::Error) {
      error = m.error;
      return false;
    }
    if (n == Next::End) {
      m.pending = Next::End;
      break;
    }
    m.ahead.push_back(r);
  }
  if (m.ahead.empty() && !m.parser.check_complete()) {
    error = m.error;
    return false;
  }
  std::vector<double> t;
  if (m.info.meta("rate_hz") == nullptr) {
    t.reserve(m.ahead.size());
    for (const ReplayRow& r : m.ahead) t.push_back(r.t_s);
  }
  double rate = 0.0;
  if (!m.parser.nominal_rate(t, rate)) {
    error = m.error;
    return false;
  }
  m.info.rate_hz = rate;
  m.gaps.start(rate);
  return true;
}

ReplayStream::Next ReplayStream::next(ReplayRow& row) {
  Impl& m = *impl_;
  if (m.ahead_next < m.ahead.size()) return m.deliver(m.ahead[m.ahead_next++], row);
  if (m.pending == Next::Row) {
    if (m.options.max_rows != 0 && m.delivered >= m.options.max_rows) {
      m.pending = Next::End;
    } else {
      ReplayRow r;
      const Next n = m.read_row(r);
      if (n == Next::Row) return m.deliver(r, row);
      m.pending = n;
    }
  }
  if (m.pending == Next::End && !m.finished) {
    m.finished = true;
    m.gaps.warn(m.info);
    m.mag_zeros.warn(m.info, m.delivered);
    m.reader.close();
  }
  return m.pending;
}

const ReplayInfo& ReplayStream::info() const noexcept { return impl_->info; }
const std::string& ReplayStream::error() const noexcept { return impl_->error; }
std::size_t ReplayStream::rows() const noexcept { return impl_ ? impl_->delivered : 0; }
std::uint64_t ReplayStream::bytes_read() const noexcept { return impl_ ? impl_->reader.compressed_offset() : 0; }
std::uint64_t ReplayStream::file_bytes() const noexcept { return impl_ ? impl_->file_size : 0; }

bool recording_mag_hold(const ReplayInfo& info, bool& hold, std::string& error) {
  hold = false;
  const std::string* v = info.meta(kMagHoldKey);
  if (v == nullptr) return true;
  if (*v == "true") hold = true;
  else if (*v != "false") {
    error = info.path + ": metadata " + kMagHoldKey + ": expected true or false, found " + show(*v);
    return false;
  }
  return true;
}

core::SensorSample sensor_sample(const ReplayRow& row) noexcept {
  core::SensorSample s;
  s.t_ns = std::llround(row.t_s * 1e9);
  s.gyr_rads = row.gyr_rads;
  s.acc_ms2 = row.acc_ms2;
  s.mag_uT = row.mag_uT;
  // A replay CSV without a temp_degC column (the recorder writes none): a gyro temperature model
  // does nothing on it.
  s.temp_degC = row.temp_degC;
  s.temp_valid = std::isfinite(row.temp_degC);
  const bool finite = std::isfinite(row.mag_uT[0]) && std::isfinite(row.mag_uT[1]) && std::isfinite(row.mag_uT[2]);
  if ((row.status & kStatusMagUnusable) != 0 || !finite) s.mag = core::MagState::Invalid;
  else if (!row.mag_fresh) s.mag = core::MagState::Held;
  else s.mag = core::MagState::Fresh;
  // a recording's status column: the driver's saturation flags (SampleFlag bits 3 and 4)
  s.acc_valid = (row.status & kStatusAccSaturated) == 0;
  s.gyr_valid = (row.status & kStatusGyrSaturated) == 0;
  return s;
}

}  // namespace ahrs::firmware::io
