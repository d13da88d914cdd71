#include "replay_checks.hpp"

#include <cmath>
#include <cstring>

#include "fuzz_check.hpp"

namespace ahrs::fuzz {

namespace io = firmware::io;

namespace {

bool finite3(const core::Vec3f& v) {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

bool same_row(const io::ReplayRow& a, const io::ReplayRow& b) {
  return std::memcmp(&a.t_s, &b.t_s, sizeof a.t_s) == 0 && std::memcmp(&a.gyr_rads, &b.gyr_rads, sizeof a.gyr_rads) == 0 &&
         std::memcmp(&a.acc_ms2, &b.acc_ms2, sizeof a.acc_ms2) == 0 &&
         std::memcmp(&a.mag_uT, &b.mag_uT, sizeof a.mag_uT) == 0 && std::memcmp(&a.ref_q, &b.ref_q, sizeof a.ref_q) == 0 &&
         a.moving == b.moving && a.status == b.status && a.mag_fresh == b.mag_fresh;
}

}  // namespace

void check_replay_result(const std::string& path, bool ok, const std::string& error, const io::ReplayData& d,
                         const io::ReadOptions& o) {
  if (!ok) {
    AHRS_FUZZ_CHECK(error.rfind(path + ":", 0) == 0, "error does not name the file: '" + error + "'");
    AHRS_FUZZ_CHECK(error.size() > path.size() + 2, "empty error text");
    return;
  }
  AHRS_FUZZ_CHECK(o.max_rows == 0 || d.rows.size() <= o.max_rows, "more rows than max_rows");
  AHRS_FUZZ_CHECK(!o.require_reference || d.has_ref, "require_reference without ref columns");
  AHRS_FUZZ_CHECK(std::isfinite(d.rate_hz) && d.rate_hz >= 0.0, "rate_hz " + std::to_string(d.rate_hz));
  AHRS_FUZZ_CHECK(o.allow_truncated_last_line || d.truncated_rows_dropped == 0, "truncated rows without the option");
  for (std::size_t i = 0; i < d.rows.size(); ++i) {
    const io::ReplayRow& r = d.rows[i];
    const std::string at = "row " + std::to_string(i) + ": ";
    AHRS_FUZZ_CHECK(std::isfinite(r.t_s), at + "t_s not finite");
    if (i > 0) AHRS_FUZZ_CHECK(r.t_s > d.rows[i - 1].t_s, at + "t_s does not increase");
    const bool dropout = (r.status & io::kStatusSensorDropout) != 0;
    const bool mag_unusable = (r.status & io::kStatusMagUnusable) != 0;
    AHRS_FUZZ_CHECK(dropout || (finite3(r.gyr_rads) && finite3(r.acc_ms2)), at + "nan in gyr/acc without a dropout flag");
    AHRS_FUZZ_CHECK(mag_unusable || finite3(r.mag_uT), at + "nan in mag without an overflow/invalid flag");
    AHRS_FUZZ_CHECK(r.mag_fresh == ((r.status & io::kStatusMagNotFresh) == 0 && finite3(r.mag_uT)), at + "mag_fresh");
    if (!d.has_ref)
      for (float c : r.ref_q) AHRS_FUZZ_CHECK(std::isnan(c), at + "ref_q without ref columns");
    AHRS_FUZZ_CHECK(d.has_moving ? (r.moving == 0 || r.moving == 1) : r.moving == -1, at + "moving");
    AHRS_FUZZ_CHECK(d.has_status || r.status == 0, at + "status without a status column");
  }
}

void check_same_replay(bool ok_a, const std::string& err_a, const io::ReplayData& a, bool ok_b,
                       const std::string& err_b, const io::ReplayData& b, const char* what) {
  const std::string w = what;
  AHRS_FUZZ_CHECK(ok_a == ok_b, w + ": one read fails, the other not ('" + err_a + "' / '" + err_b + "')");
  if (!ok_a) return;  // both name the file (check_replay_result); with two defects each may report another first
  check_same_rows(a, b, what);
  AHRS_FUZZ_CHECK(a.columns == b.columns && a.metadata == b.metadata, w + ": header or metadata differ");
  AHRS_FUZZ_CHECK(a.has_ref == b.has_ref && a.has_moving == b.has_moving && a.has_status == b.has_status,
                  w + ": column flags differ");
  AHRS_FUZZ_CHECK(a.gap_count == b.gap_count && a.truncated_rows_dropped == b.truncated_rows_dropped,
                  w + ": gap or truncation counts differ");
}

void check_same_rows(const io::ReplayData& a, const io::ReplayData& b, const char* what) {
  const std::string w = what;
  AHRS_FUZZ_CHECK(a.rows.size() == b.rows.size(),
                  w + ": " + std::to_string(a.rows.size()) + " / " + std::to_string(b.rows.size()) + " rows");
  for (std::size_t i = 0; i < a.rows.size(); ++i)
    AHRS_FUZZ_CHECK(same_row(a.rows[i], b.rows[i]), w + ": row " + std::to_string(i) + " differs");
}

}  // namespace ahrs::fuzz
