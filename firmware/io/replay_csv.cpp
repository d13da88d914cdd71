// Replay CSV reader. See replay_csv.hpp and ../shared/design/REPLAY_FORMAT.md.
#include "ahrs/firmware/io/replay_csv.hpp"

#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/robust_estimator.hpp"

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
  kNumKnown
};
constexpr const char* kKnownNames[kNumKnown] = {
    "t_s",    "gyr_x",  "gyr_y",  "gyr_z",  "acc_x",  "acc_y", "acc_z",  "mag_x",
    "mag_y",  "mag_z",  "ref_qw", "ref_qx", "ref_qy", "ref_qz", "moving", "status"};

std::string where(const std::string& path, std::size_t line, std::size_t col) {
  return path + ":" + std::to_string(line) + ":" + std::to_string(col) + ": ";
}

std::string show(std::string_view s) {
  constexpr std::size_t kMax = 40;
  std::string r = "'";
  r += s.size() > kMax ? std::string(s.substr(0, kMax)) + "..." : std::string(s);
  r += "'";
  return r;
}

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

// Reads the file (all of it, or with max_data_lines != 0 only up to the end of the line that
// completes max_data_lines non-comment, non-blank lines: header + rows).
bool read_whole_file(const std::string& path, std::string& text, std::string& error, std::size_t max_data_lines) {
  gzFile f = gzopen(path.c_str(), "rb");
  if (f == nullptr) {
    error = path + ": cannot open: " + std::strerror(errno);
    return false;
  }
  text.clear();
  std::vector<char> chunk(1u << 16);
  bool at_line_start = true, line_is_data = false;
  std::size_t data_lines = 0;
  for (;;) {
    const int n = gzread(f, chunk.data(), static_cast<unsigned>(chunk.size()));
    if (n < 0) {
      int code = 0;
      const char* msg = gzerror(f, &code);
      error = path + ": read error after " + std::to_string(text.size()) + " bytes: " + (msg ? msg : "?") +
              " (corrupt or truncated gzip file?)";
      gzclose(f);
      return false;
    }
    if (n == 0) break;
    const std::size_t from = text.size();
    text.append(chunk.data(), static_cast<std::size_t>(n));
    if (max_data_lines != 0) {
      for (std::size_t i = from; i < text.size(); ++i) {
        const char c = text[i];
        if (at_line_start) {
          line_is_data = c != '#' && c != '\n' && c != '\r';
          at_line_start = false;
        }
        if (c == '\n') {
          if (line_is_data) ++data_lines;
          at_line_start = true;
          line_is_data = false;
          if (data_lines >= max_data_lines) {
            text.resize(i + 1);
            gzclose(f);
            return true;  // enough rows: the rest of the file is not read
          }
        }
      }
    }
  }
  // A gzip stream cut short returns the data it had and then Z_BUF_ERROR at the end.
  int code = 0;
  const char* msg = gzerror(f, &code);
  if (code != Z_OK && code != Z_STREAM_END) {
    error = path + ": " + (msg ? msg : "read error") + " after " + std::to_string(text.size()) +
            " bytes (truncated gzip file?)";
    gzclose(f);
    return false;
  }
  gzclose(f);
  return true;
}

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

// One parse_replay_csv call: metadata lines, the header, then the data rows, line by line.
class ReplayParser {
 public:
  ReplayParser(const std::string& path, const ReadOptions& options, ReplayData& out, std::string& error)
      : path_(path), options_(options), out_(out), error_(error) {
    idx_.fill(-1);
  }
  bool parse(const std::string& text);

 private:
  enum class Step { kNext, kStop, kFail };
  Step on_line(std::string_view line, bool terminated);
  void metadata_line(std::string_view line);
  void split(std::string_view line);
  bool header(std::string_view line, bool terminated);
  bool header_names();
  bool header_columns(bool terminated);
  Step row(std::string_view line, bool terminated);
  bool row_status(ReplayRow& r);
  bool row_sensors(ReplayRow& r);
  bool row_reference_and_moving(ReplayRow& r);
  bool finish();
  bool nominal_rate(double& rate);
  void gap_warning(double rate);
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
  ReplayData& out_;
  std::string& error_;
  std::array<int, kNumKnown> idx_{};
  std::size_t ncols_ = 0;
  bool have_header_ = false;
  std::size_t header_line_ = 0;
  std::vector<std::string_view> fields_;
  std::vector<std::size_t> field_col_;  // 1-based character column of each field
  std::size_t line_no_ = 0;
  double prev_t_ = 0.0;
  std::size_t prev_line_ = 0;
};

bool ReplayParser::parse(const std::string& text) {
  const std::size_t n = text.size();
  std::size_t pos = 0;
  while (pos < n) {
    ++line_no_;
    const std::size_t nl = text.find('\n', pos);
    const bool terminated = nl != std::string::npos;
    const std::size_t end = terminated ? nl : n;
    std::string_view line(text.data() + pos, end - pos);
    pos = terminated ? nl + 1 : n;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    const Step step = on_line(line, terminated);
    if (step == Step::kFail) return false;
    if (step == Step::kStop) break;
  }
  return finish();
}

ReplayParser::Step ReplayParser::on_line(std::string_view line, bool terminated) {
  if (trim(line).empty()) return Step::kNext;  // blank lines carry nothing
  if (line.front() == '#') {
    metadata_line(line);
    return Step::kNext;
  }
  split(line);
  if (!have_header_) return header(line, terminated) ? Step::kNext : Step::kFail;
  return row(line, terminated);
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
        error_ = where(path_, line_no_, field_col_[i]) + "expected unique column names, found '" + name +
                 "' again (first at column " + std::to_string(field_col_[j]) + ")";
        return false;
      }
    }
    out_.columns.push_back(name);
    for (int k = 0; k < kNumKnown; ++k)
      if (name == kKnownNames[k]) idx_[static_cast<std::size_t>(k)] = static_cast<int>(i);
  }
  return true;
}

// The required columns, the reference (all four or none), the optional ones.
bool ReplayParser::header_columns(bool terminated) {
  std::string missing;
  for (int k = kT; k <= kMz; ++k)
    if (idx_[static_cast<std::size_t>(k)] < 0) missing += std::string(missing.empty() ? "" : ", ") + kKnownNames[k];
  if (!missing.empty()) {
    error_ = where(path_, line_no_, 1) + "expected a header with t_s, gyr_x..z, acc_x..z, mag_x..z, found none of: " +
             missing + (terminated ? "" : " (and no data rows)");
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
  if (options_.require_reference && !out_.has_ref) {
    error_ = where(path_, line_no_, 1) +
             "expected ref_qw, ref_qx, ref_qy, ref_qz columns (a reference is needed), found none";
    return false;
  }
  return true;
}

ReplayParser::Step ReplayParser::row(std::string_view line, bool terminated) {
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
  ReplayRow r;
  r.ref_q = {kNanF, kNanF, kNanF, kNanF};
  if (!row_status(r) || !row_sensors(r) || !row_reference_and_moving(r)) return Step::kFail;
  r.mag_fresh = (r.status & kStatusMagNotFresh) == 0 && std::isfinite(r.mag_uT[0]) && std::isfinite(r.mag_uT[1]) &&
                std::isfinite(r.mag_uT[2]);
  if (!out_.rows.empty() && !(r.t_s > prev_t_)) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "expected t_s to increase strictly, found %.9g after %.9g (line %zu)", r.t_s,
                  prev_t_, prev_line_);
    fail(kT, buf);
    return Step::kFail;
  }
  prev_t_ = r.t_s;
  prev_line_ = line_no_;
  out_.rows.push_back(r);
  if (options_.max_rows != 0 && out_.rows.size() >= options_.max_rows) return Step::kStop;
  return Step::kNext;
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
  return true;
}

bool ReplayParser::finish() {
  if (!have_header_) {
    error_ = path_ + ":" + std::to_string(line_no_) +
             ":1: expected a header line (t_s,gyr_x,...), found the end of the file";
    return false;
  }
  if (out_.rows.empty()) {
    error_ = path_ + ":" + std::to_string(line_no_ + 1) + ":1: expected data rows after the header, found none";
    return false;
  }
  double rate = 0.0;
  if (!nominal_rate(rate)) return false;
  out_.rate_hz = rate;
  if (rate > 0.0) gap_warning(rate);
  return true;
}

// Nominal rate: metadata rate_hz if present and valid, else 1 / median dt.
bool ReplayParser::nominal_rate(double& rate) {
  if (const std::string* r = out_.meta("rate_hz")) {
    double v = 0.0;
    const std::string why = parse_number(std::string_view(*r), false, v);
    if (!why.empty() || !(v > 0.0)) {
      error_ = path_ + ": metadata rate_hz: expected a positive number, found '" + *r + "'";
      return false;
    }
    rate = v;
  } else if (out_.rows.size() >= 2) {
    std::vector<double> dts;
    dts.reserve(out_.rows.size() - 1);
    for (std::size_t i = 1; i < out_.rows.size(); ++i) dts.push_back(out_.rows[i].t_s - out_.rows[i - 1].t_s);
    std::nth_element(dts.begin(), dts.begin() + static_cast<std::ptrdiff_t>(dts.size() / 2), dts.end());
    rate = 1.0 / dts[dts.size() / 2];
  }
  return true;
}

// Counts the steps longer than 3 nominal periods; one warning for all of them.
void ReplayParser::gap_warning(double rate) {
  const double limit = 3.0 / rate;
  std::size_t first_gap = 0;
  for (std::size_t i = 1; i < out_.rows.size(); ++i) {
    const double dt = out_.rows[i].t_s - out_.rows[i - 1].t_s;
    if (dt > limit) {
      if (out_.gap_count == 0) first_gap = i;
      ++out_.gap_count;
      out_.max_gap_s = std::max(out_.max_gap_s, dt);
    }
  }
  if (out_.gap_count == 0) return;
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "%s: %zu time gap(s) longer than 3 nominal periods (%.6g s at %.6g Hz); largest %.6g s; "
                "first before t_s = %.9g (data row %zu)",
                path_.c_str(), out_.gap_count, limit, rate, out_.max_gap_s, out_.rows[first_gap].t_s, first_gap + 1);
  out_.warnings.push_back({buf});
}

}  // namespace

const std::string* ReplayData::meta(const std::string& key) const {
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
  std::string text;
  // With max_rows, read the header and max_rows rows (+1 so that a row cut by the limit is whole).
  if (!read_whole_file(path, text, error, options.max_rows != 0 ? options.max_rows + 2 : 0)) return false;
  return parse_replay_csv(path, text, out, error, options);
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
  ReplayParser parser(path, options, out, error);
  return parser.parse(text);
}

core::SensorSample sensor_sample(const ReplayRow& row) noexcept {
  core::SensorSample s;
  s.t_ns = std::llround(row.t_s * 1e9);
  s.gyr_rads = row.gyr_rads;
  s.acc_ms2 = row.acc_ms2;
  s.mag_uT = row.mag_uT;
  s.mag = row.mag_fresh ? core::MagState::Fresh : core::MagState::Held;
  return s;
}

}  // namespace ahrs::firmware::io
