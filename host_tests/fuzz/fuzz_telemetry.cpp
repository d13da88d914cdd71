// A random core::AttitudeReport (every bit pattern, NaN and Inf included) through the message
// formats of telemetry.hpp and the registered encoders, decoded by decoders.hpp.
// MAVLink: every field bit-equal to the float32 (or integer) it came from, sequence numbers,
// ids, CRC. NMEA and text: checksum, length limits, every number within half a unit of its last
// printed decimal of the finite value it came from, flags and names as the report says.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <span>
#include <string>
#include <vector>

#include "ahrs/core/estimator.hpp"
#include "ahrs/firmware/run/encoder.hpp"
#include "ahrs/firmware/run/telemetry.hpp"
#include "decoders.hpp"
#include "fuzz_check.hpp"
#include "targets.hpp"

namespace ahrs::fuzz {

namespace {

namespace run = firmware::run;

// Consumes the input in order; zeros once it is used up.
class Bytes {
 public:
  Bytes(const std::uint8_t* d, std::size_t n) noexcept : d_(d), n_(n) {}
  template <class T>
  T get() noexcept {
    T v{};
    const std::size_t k = sizeof(T) < n_ - i_ ? sizeof(T) : n_ - i_;
    std::memcpy(&v, d_ + i_, k);
    i_ += k;
    return v;
  }
  void fill(std::span<float> v) noexcept {
    for (float& x : v) x = get<float>();
  }
  [[nodiscard]] bool empty() const noexcept { return i_ >= n_; }

 private:
  const std::uint8_t* d_;
  std::size_t n_;
  std::size_t i_ = 0;
};

core::AttitudeReport report_from(Bytes& b) {
  core::AttitudeReport r;
  r.t_ns = b.get<std::int64_t>();
  r.initialising = (b.get<std::uint8_t>() & 1u) != 0;
  b.fill(r.q_enu_raw);
  b.fill(r.q_enu);
  b.fill(r.q_ned);
  b.fill(r.rpy_raw_rad);
  b.fill(r.rpy_rad);
  r.heading_deg = b.get<float>();
  b.fill(r.euler_raw_deg);
  b.fill(r.euler_comp_deg);
  b.fill(r.rate_rads);
  b.fill(r.acc_ms2);
  b.fill(r.mag_uT);
  r.mag_norm_uT = b.get<float>();
  r.mag_dip_deg = b.get<float>();
  r.temp_degC = b.get<float>();
  r.est_flags = b.get<std::uint32_t>();
  r.sample_flags = b.get<std::uint32_t>();
  b.fill(r.gyro_bias_rads);
  r.mag_age_s = b.get<float>();
  r.heading_mag_deg = b.get<float>();
  r.north = (b.get<std::uint8_t>() & 1u) != 0 ? core::North::True : core::North::Magnetic;
  r.declination_deg = b.get<float>();
  return r;
}

std::uint32_t bits(float v) noexcept {
  std::uint32_t u = 0;
  std::memcpy(&u, &v, sizeof u);
  return u;
}

std::string str(double v) { return std::to_string(v); }

// ---- MAVLink --------------------------------------------------------------------------------

MavlinkFrame decode_mav(std::span<const std::uint8_t> bytes, std::uint32_t id, std::uint8_t seq, std::uint8_t sysid,
                        std::uint8_t compid) {
  MavlinkFrame f;
  const std::string err = parse_mavlink(bytes, f);
  AHRS_FUZZ_CHECK(err.empty(), err);
  AHRS_FUZZ_CHECK(f.msgid == id, "msgid " + std::to_string(f.msgid) + ", expected " + std::to_string(id));
  AHRS_FUZZ_CHECK(f.seq == seq, "seq " + std::to_string(f.seq) + ", expected " + std::to_string(seq));
  AHRS_FUZZ_CHECK(f.sysid == sysid && f.compid == compid, "sysid/compid");
  return f;
}

void check_floats(const MavlinkFrame& f, std::size_t off, std::span<const float> v, const char* what) {
  for (std::size_t i = 0; i < v.size(); ++i)
    AHRS_FUZZ_CHECK(f.f32_bits(off + 4 * i) == bits(v[i]),
                    std::string(what) + "[" + std::to_string(i) + "] not bit-equal to the report's float");
}

bool all_finite(std::span<const float> v) {
  for (float x : v)
    if (!std::isfinite(x)) return false;
  return true;
}

// A message that would carry a non-finite float is not sent (0 bytes, no sequence number used).
void check_mavlink_messages(Bytes& b, const core::AttitudeReport& r) {
  const auto sysid = b.get<std::uint8_t>();
  const auto compid = b.get<std::uint8_t>();
  const auto ms = b.get<std::uint32_t>();
  const bool healthy = (b.get<std::uint8_t>() & 1u) != 0;
  run::MavlinkEncoder enc(sysid, compid);
  std::array<std::uint8_t, run::mavlink::kMaxFrame> buf{};
  std::uint8_t seq = 0;

  std::size_t n = enc.heartbeat(buf, healthy);
  MavlinkFrame f = decode_mav({buf.data(), n}, 0, seq++, sysid, compid);
  AHRS_FUZZ_CHECK(f.u32(0) == 0 && f.u8(4) == 0 && f.u8(5) == 8 && f.u8(6) == 0 && f.u8(8) == 3, "HEARTBEAT fields");
  AHRS_FUZZ_CHECK(f.u8(7) == (healthy ? 4 : 5), "HEARTBEAT system_status");

  n = enc.attitude(buf, ms, r);
  if (!all_finite(r.rpy_rad) || !all_finite(r.rate_rads)) {
    AHRS_FUZZ_CHECK(n == 0, "ATTITUDE sent with a non-finite value");
  } else {
    f = decode_mav({buf.data(), n}, 30, seq++, sysid, compid);
    AHRS_FUZZ_CHECK(f.u32(0) == ms, "ATTITUDE time_boot_ms");
    check_floats(f, 4, r.rpy_rad, "ATTITUDE roll/pitch/yaw");
    check_floats(f, 16, r.rate_rads, "ATTITUDE rates");
  }

  n = enc.attitude_quaternion(buf, ms, r);
  if (!all_finite(r.q_ned) || !all_finite(r.rate_rads)) {
    AHRS_FUZZ_CHECK(n == 0, "ATTITUDE_QUATERNION sent with a non-finite value");
  } else {
    f = decode_mav({buf.data(), n}, 31, seq++, sysid, compid);
    AHRS_FUZZ_CHECK(f.u32(0) == ms, "ATTITUDE_QUATERNION time_boot_ms");
    check_floats(f, 4, r.q_ned, "ATTITUDE_QUATERNION q");
    check_floats(f, 20, r.rate_rads, "ATTITUDE_QUATERNION rates");
    for (std::size_t i = 32; i < 48; ++i) AHRS_FUZZ_CHECK(f.u8(i) == 0, "ATTITUDE_QUATERNION repr_offset_q not zero");
  }

  n = enc.highres_imu(buf, r);
  const std::array<float, 3> gauss{r.mag_uT[0] * 0.01f, r.mag_uT[1] * 0.01f, r.mag_uT[2] * 0.01f};
  const std::array<float, 4> rest{0.0f, 0.0f, 0.0f, r.temp_degC};
  if (!all_finite(r.acc_ms2) || !all_finite(r.rate_rads) || !all_finite(gauss) || !std::isfinite(r.temp_degC)) {
    AHRS_FUZZ_CHECK(n == 0, "HIGHRES_IMU sent with a non-finite value");
  } else {
    f = decode_mav({buf.data(), n}, 105, seq++, sysid, compid);
    AHRS_FUZZ_CHECK(f.u64(0) == static_cast<std::uint64_t>(r.t_ns / 1000), "HIGHRES_IMU time_usec");
    check_floats(f, 8, r.acc_ms2, "HIGHRES_IMU acc");
    check_floats(f, 20, r.rate_rads, "HIGHRES_IMU gyro");
    check_floats(f, 32, gauss, "HIGHRES_IMU mag [gauss]");
    check_floats(f, 44, rest, "HIGHRES_IMU pressures, temperature");
    AHRS_FUZZ_CHECK(f.u16(60) == 0x11FF, "HIGHRES_IMU fields_updated");
    AHRS_FUZZ_CHECK(f.u8(62) == 0, "HIGHRES_IMU id");
  }
  AHRS_FUZZ_CHECK(enc.next_sequence() == seq, "sequence counter");
}

// ---- NMEA -----------------------------------------------------------------------------------

// The length of the value as "%.1f" would print it (the encoders turn -0 into 0).
std::size_t printed_len(float v, int decimals) {
  if (v == 0.0f) v = 0.0f;
  return static_cast<std::size_t>(std::snprintf(nullptr, 0, "%.*f", decimals, static_cast<double>(v)));
}

// A printed field against the finite value it came from: within half a unit of the last decimal
// (a small negative value prints as "-0.0", as test_telemetry.cpp expects).
void check_number(const std::string& text, double v, int decimals, double rel_tol, const std::string& what) {
  AHRS_FUZZ_CHECK(std::isfinite(v), what + ": '" + text + "' written for a non-finite value");
  double got = 0.0;
  AHRS_FUZZ_CHECK(parse_fixed(text, decimals, got), what + ": '" + text + "' is not a number with " +
                                                        std::to_string(decimals) + " decimals");
  // Half a unit of the last decimal (a tie rounds either way), plus the double rounding of the
  // parse and the float scaling of the encoder (rel_tol).
  const double tol = 0.5 * std::pow(10.0, -decimals) * (1.0 + 1e-9) + std::fabs(v) * (rel_tol + 1e-15);
  AHRS_FUZZ_CHECK(std::fabs(got - v) <= tol, what + ": '" + text + "' for " + str(v));
}

// A printed heading against heading_mag + declination (the declination to 0.001 deg, as the
// encoders take it): in [0, 360), within half a tenth of the value modulo 360.
void check_heading(const std::string& text, float mag, float decl, const std::string& what) {
  double got = 0.0;
  AHRS_FUZZ_CHECK(parse_fixed(text, 1, got), what + ": '" + text + "' is not a number with 1 decimal");
  AHRS_FUZZ_CHECK(got >= 0.0 && got < 360.0, what + ": '" + text + "' is outside [0, 360)");
  const double x = 10.0 * static_cast<double>(mag) + std::round(static_cast<double>(decl) * 1000.0) / 100.0;
  double d = std::fmod(std::fabs(10.0 * got - std::fmod(x, 3600.0)), 3600.0);
  d = std::min(d, 3600.0 - d);
  AHRS_FUZZ_CHECK(d <= 0.5 + 1e-9, what + ": '" + text + "' for " + str(static_cast<double>(mag)) + " + " +
                                       str(static_cast<double>(decl)));
}

// One sentence through a buffer of exactly 83 bytes and a larger one: the same, at most 82 bytes;
// refused only when a value is not finite or it does not fit (`fits`: it would). False when refused.
bool nmea_sent(std::span<char> small, std::span<char> big, std::size_t n_small, std::size_t n_big,
               bool finite, bool fits, const char* address, NmeaSentence& s) {
  AHRS_FUZZ_CHECK(n_small == n_big, std::string(address) + ": length differs with a larger buffer");
  AHRS_FUZZ_CHECK(n_big <= run::kNmeaMaxSentence, std::string(address) + ": longer than 82 bytes");
  AHRS_FUZZ_CHECK(n_big == 0 || std::memcmp(small.data(), big.data(), n_big) == 0,
                  std::string(address) + ": differs with a larger buffer");
  if (n_big == 0) {
    AHRS_FUZZ_CHECK(!(finite && fits), std::string(address) + ": refused although the sentence fits in 82 bytes");
    return false;
  }
  AHRS_FUZZ_CHECK(finite, std::string(address) + ": sent with a non-finite value");
  const std::string err = parse_nmea({big.data(), n_big}, s);
  AHRS_FUZZ_CHECK(err.empty(), std::string(address) + ": " + err);
  AHRS_FUZZ_CHECK(s.address == address, "address " + s.address);
  return true;
}

void check_nmea_messages(const core::AttitudeReport& r) {
  std::array<char, run::kNmeaMaxSentence + 1> small{};
  std::array<char, 1024> big{};
  const float mag = r.heading_mag_deg;
  const float decl = r.declination_deg;
  const bool heading_ok = std::isfinite(mag) && std::isfinite(decl);
  NmeaSentence s;
  // $HCHDM,<heading>,M: at most 7 + 5 + 2 + 5 bytes
  if (nmea_sent(small, big, run::nmea_hchdm(small, mag), run::nmea_hchdm(big, mag), std::isfinite(mag), true,
                "HCHDM", s)) {
    AHRS_FUZZ_CHECK(s.fields.size() == 2 && s.fields[1] == "M", "HCHDM fields");
    check_heading(s.fields[0], mag, 0.0f, "HCHDM heading");
  }
  // $HCHDG,<heading>,,,<|d|>,<E|W> or $HCHDG,<heading>,,,,
  for (const bool has : {false, true}) {
    const bool finite = std::isfinite(mag) && (!has || std::isfinite(decl));
    const bool fits = !has || 7 + 5 + 3 + printed_len(std::fabs(decl), 1) + 2 + 5 <= run::kNmeaMaxSentence;
    if (!nmea_sent(small, big, run::nmea_hchdg(small, mag, has, decl), run::nmea_hchdg(big, mag, has, decl), finite,
                   fits, "HCHDG", s))
      continue;
    AHRS_FUZZ_CHECK(s.fields.size() == 5 && s.fields[1].empty() && s.fields[2].empty(), "HCHDG fields");
    check_heading(s.fields[0], mag, 0.0f, "HCHDG heading");
    if (!has) {
      AHRS_FUZZ_CHECK(s.fields[3].empty() && s.fields[4].empty(), "HCHDG variation without a declination");
    } else {
      check_number(s.fields[3], std::fabs(static_cast<double>(decl)), 1, 0.0, "HCHDG variation");
      AHRS_FUZZ_CHECK(s.fields[4] == (decl < 0.0f ? "W" : "E"), "HCHDG variation direction " + s.fields[4]);
    }
  }
  // $HCHDT,<heading + declination>,T
  if (nmea_sent(small, big, run::nmea_hchdt(small, mag, decl), run::nmea_hchdt(big, mag, decl), heading_ok, true,
                "HCHDT", s)) {
    AHRS_FUZZ_CHECK(s.fields.size() == 2 && s.fields[1] == "T", "HCHDT fields");
    check_heading(s.fields[0], mag, decl, "HCHDT heading");
  }
  // $PTNTHTM,<heading + declination>,N,<pitch>,N,<roll>,N,<dip>,<mag_len>
  const float htm[4] = {r.rpy_rad[1], r.rpy_rad[0], r.mag_dip_deg, r.mag_norm_uT};
  bool finite = heading_ok;
  std::size_t len = 24 + 5;
  for (float x : htm) {
    finite = finite && std::isfinite(x);
    len += printed_len(x, 1);
  }
  const std::size_t n_small = run::nmea_ptnthtm(small, mag, decl, htm[0], htm[1], htm[2], htm[3]);
  const std::size_t n_big = run::nmea_ptnthtm(big, mag, decl, htm[0], htm[1], htm[2], htm[3]);
  if (nmea_sent(small, big, n_small, n_big, finite, len <= run::kNmeaMaxSentence, "PTNTHTM", s)) {
    AHRS_FUZZ_CHECK(s.fields.size() == 8 && s.fields[1] == "N" && s.fields[3] == "N" && s.fields[5] == "N",
                    "PTNTHTM fields");
    check_heading(s.fields[0], mag, decl, "PTNTHTM heading");
    const std::size_t idx[] = {2, 4, 6, 7};
    for (std::size_t i = 0; i < 4; ++i)
      check_number(s.fields[idx[i]], static_cast<double>(htm[i]), 1, 0.0, "PTNTHTM field " + std::to_string(idx[i]));
  }
}

// ---- text line ------------------------------------------------------------------------------

const char* mag_state(std::uint32_t f) {
  if ((f & core::kFlagMagRejected) != 0) return "rejected";
  if ((f & core::kFlagMagDisturbed) != 0) return "disturbed";
  if ((f & core::kFlagMagOffset) != 0) return "offset";
  if ((f & core::kFlagMagStale) != 0) return "stale";
  return "ok";
}

void check_list(const std::string& text, std::span<const double> v, int decimals, double rel_tol, const char* what) {
  std::vector<std::string> items;
  std::size_t start = 0;
  for (;;) {
    const std::size_t c = text.find(',', start);
    items.push_back(text.substr(start, c == std::string::npos ? std::string::npos : c - start));
    if (c == std::string::npos) break;
    start = c + 1;
  }
  AHRS_FUZZ_CHECK(items.size() == v.size(), std::string(what) + ": " + std::to_string(items.size()) + " values");
  for (std::size_t i = 0; i < v.size(); ++i)
    check_number(items[i], v[i], decimals, rel_tol, std::string(what) + "[" + std::to_string(i) + "]");
}

std::string hex_text(std::uint32_t v) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%x", v);
  return b;
}

void check_text(const core::AttitudeReport& r) {
  std::array<char, run::kTextMaxLine> small{};
  std::array<char, 4096> big{};
  const std::size_t n_small = run::text_line(small, r);
  const std::size_t n_big = run::text_line(big, r);
  // Sent iff every printed number is finite (the scaled angles may overflow to inf: either then).
  constexpr float kDegF = 57.2957795f;
  const bool raw_finite = all_finite(r.q_enu_raw) && all_finite(r.rpy_raw_rad) && all_finite(r.rpy_rad) &&
                          all_finite(r.gyro_bias_rads) && std::isfinite(r.mag_age_s);
  bool scaled_small = true;
  for (const core::Vec3f* v : {&r.rpy_raw_rad, &r.rpy_rad, &r.gyro_bias_rads})
    for (float x : *v) scaled_small = scaled_small && std::fabs(x) < 3e38f / kDegF;
  if (!raw_finite) {
    AHRS_FUZZ_CHECK(n_big == 0 && n_small == 0, "text line sent with a non-finite value");
    return;
  }
  if (n_big == 0) {
    AHRS_FUZZ_CHECK(!scaled_small, "text line refused with a 4096-byte buffer");
    return;
  }
  if (n_big <= run::kTextMaxLine)
    AHRS_FUZZ_CHECK(n_small == n_big && std::memcmp(small.data(), big.data(), n_big) == 0,
                    "text line differs in a kTextMaxLine buffer");
  else
    AHRS_FUZZ_CHECK(n_small == 0, "text line longer than kTextMaxLine written into it");
  std::vector<std::pair<std::string, std::string>> kv;
  const std::string line(big.data(), n_big);
  const std::string err = parse_text_line(line, kv);
  AHRS_FUZZ_CHECK(err.empty(), err + " in '" + line + "'");
  const char* keys[] = {"t", "q", "rpy", "rpy_comp", "est", "imu", "bias", "rest", "mag", "mag_age", "acc"};
  AHRS_FUZZ_CHECK(kv.size() == std::size(keys), "text line has " + std::to_string(kv.size()) + " tokens");
  for (std::size_t i = 0; i < kv.size(); ++i) AHRS_FUZZ_CHECK(kv[i].first == keys[i], "key " + kv[i].first);
  constexpr double kDeg = 180.0 / 3.14159265358979323846;
  constexpr double kRel = 4e-7;  // the encoders scale in float
  check_number(kv[0].second, static_cast<double>(r.t_ns) * 1e-9, 4, 1e-15, "t");
  const double q[4] = {r.q_enu_raw[0], r.q_enu_raw[1], r.q_enu_raw[2], r.q_enu_raw[3]};
  check_list(kv[1].second, q, 5, 0.0, "q");
  double a[3];
  for (std::size_t i = 0; i < 3; ++i) a[i] = static_cast<double>(r.rpy_raw_rad[i] * static_cast<float>(kDeg));
  check_list(kv[2].second, a, 2, kRel, "rpy");
  for (std::size_t i = 0; i < 3; ++i) a[i] = static_cast<double>(r.rpy_rad[i] * static_cast<float>(kDeg));
  check_list(kv[3].second, a, 2, kRel, "rpy_comp");
  AHRS_FUZZ_CHECK(kv[4].second == hex_text(r.est_flags), "est " + kv[4].second);
  AHRS_FUZZ_CHECK(kv[5].second == hex_text(r.sample_flags), "imu " + kv[5].second);
  for (std::size_t i = 0; i < 3; ++i) a[i] = static_cast<double>(r.gyro_bias_rads[i] * static_cast<float>(kDeg));
  check_list(kv[6].second, a, 4, kRel, "bias");
  AHRS_FUZZ_CHECK(kv[7].second == ((r.est_flags & core::kFlagRest) != 0 ? "1" : "0"), "rest");
  AHRS_FUZZ_CHECK(kv[8].second == mag_state(r.est_flags), "mag " + kv[8].second);
  check_number(kv[9].second, static_cast<double>(r.mag_age_s), 2, 0.0, "mag_age");
  AHRS_FUZZ_CHECK(kv[10].second == ((r.est_flags & core::kFlagAccRejected) != 0 ? "rejected" : "ok"), "acc");
}

// ---- the registered encoders over a sequence of reports -------------------------------------

class Collect final : public run::MessageOut {
 public:
  void message(std::span<const std::uint8_t> bytes) noexcept override {
    msgs.emplace_back(bytes.begin(), bytes.end());
  }
  std::vector<std::vector<std::uint8_t>> msgs;
};

void check_registry(Bytes& b) {
  run::EncoderSettings s;
  s.mavlink_sysid = b.get<std::uint8_t>();
  s.mavlink_compid = b.get<std::uint8_t>();
  s.heartbeat_period_ns = 1'000'000 + (b.get<std::uint32_t>() % 10'000'000'000ull);
  s.mavlink_highres_imu = (b.get<std::uint8_t>() & 1u) != 0;
  for (const run::EncoderEntry& e : run::encoder_registry()) {
    if (e.make == nullptr) continue;  // a name the parsers know whose encoder is not built (signalk)
    std::unique_ptr<run::Encoder> enc = e.make(s);
    AHRS_FUZZ_CHECK(enc != nullptr, "registry entry made no encoder");
  }
  run::EncoderSet set;
  std::vector<std::string> names;
  for (const run::EncoderEntry& e : run::encoder_registry())
    if (e.make != nullptr) names.emplace_back(e.name);
  const std::string err = set.create(names, s);
  AHRS_FUZZ_CHECK(err.empty(), err);
  std::uint8_t seq = 0;
  std::int64_t t_ns = 0;
  std::int64_t next_metadata_ns = 0;  // the text metadata line: at the first slot, then every period
  for (int k = 0; k < 4 && !b.empty(); ++k) {
    core::AttitudeReport r = report_from(b);
    t_ns += static_cast<std::int64_t>(b.get<std::uint32_t>());  // sample time moves forward
    r.t_ns = t_ns;
    const bool metadata_due = k == 0 || t_ns >= next_metadata_ns;
    if (metadata_due) {
      if (k == 0) next_metadata_ns = t_ns;
      while (next_metadata_ns <= t_ns) next_metadata_ns += s.text_metadata_period_ns;
    }
    for (std::size_t i = 0; i < set.list().size(); ++i) {
      Collect c;
      set.list()[i]->encode(r, c);
      const std::string_view name = names[i];
      for (const auto& m : c.msgs) {
        if (name == "mavlink") {
          MavlinkFrame f;
          const std::string e = parse_mavlink(m, f);
          AHRS_FUZZ_CHECK(e.empty(), "mavlink encoder: " + e);
          AHRS_FUZZ_CHECK(f.seq == seq++ && f.sysid == s.mavlink_sysid && f.compid == s.mavlink_compid,
                          "mavlink encoder: seq/ids");
        } else if (name == "nmea") {
          NmeaSentence ns;
          const std::string e = parse_nmea({reinterpret_cast<const char*>(m.data()), m.size()}, ns);
          AHRS_FUZZ_CHECK(e.empty(), "nmea encoder: " + e);
        } else if (name == "text" && !m.empty() && m[0] == '#') {
          // the metadata line, first, at the first slot and every text_metadata_period_ns after
          // it: which north the angles are relative to
          const std::string line(m.begin(), m.end());
          AHRS_FUZZ_CHECK(metadata_due && &m == &c.msgs.front(), "text metadata line not first or not due");
          const std::string want = r.north == core::North::True ? "# ahrs text: north=true declination_deg="
                                                                 : "# ahrs text: north=magnetic (";
          AHRS_FUZZ_CHECK(line.rfind(want, 0) == 0 && line.find('\n') == line.size() - 1,
                          "text metadata line '" + line + "'");
        } else if (name == "text") {
          // (not sent only when its declination is not finite)
          const bool metadata_sendable = r.north != core::North::True || std::isfinite(r.declination_deg);
          AHRS_FUZZ_CHECK(!(metadata_due && metadata_sendable) || &m != &c.msgs.front(),
                          "text metadata line missing when due");
          std::vector<std::pair<std::string, std::string>> kv;
          const std::string e = parse_text_line({reinterpret_cast<const char*>(m.data()), m.size()}, kv);
          AHRS_FUZZ_CHECK(e.empty(), "text encoder: " + e);
        }
      }
    }
  }
}

}  // namespace

int fuzz_telemetry(const std::uint8_t* data, std::size_t size) {
  Bytes b(data, size);
  const core::AttitudeReport r = report_from(b);
  check_mavlink_messages(b, r);
  check_nmea_messages(r);
  check_text(r);
  check_registry(b);
  return 0;
}

}  // namespace ahrs::fuzz
