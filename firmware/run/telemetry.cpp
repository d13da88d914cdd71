// Telemetry encoders: MAVLink v2, NMEA 0183, text. Fixed buffers, no heap, no exceptions.
#include "ahrs/firmware/run/telemetry.hpp"

#include "ahrs/core/estimator.hpp"

#include <charconv>
#include <cmath>
#include <cstring>

namespace ahrs::firmware::run {

namespace {

constexpr float kPi = 3.14159265358979f;
constexpr float kRadToDeg = 180.0f / kPi;

// A tiny append-only writer into a char span: no heap, no locale.
class Writer {
 public:
  explicit Writer(std::span<char> out) noexcept : out_(out) {}
  void put(std::string_view s) noexcept {
    if (!ok_ || s.size() > out_.size() - len_) {
      ok_ = false;
      return;
    }
    std::memcpy(out_.data() + len_, s.data(), s.size());
    len_ += s.size();
  }
  void put(char c) noexcept { put(std::string_view(&c, 1)); }
  void fixed(float v, int decimals) noexcept {
    if (!ok_) return;
    if (!std::isfinite(v)) {  // no encoder writes a non-finite number: the whole message is dropped
      ok_ = false;
      return;
    }
    if (v == 0.0f) v = 0.0f;  // no "-0.000"
    auto r = std::to_chars(out_.data() + len_, out_.data() + out_.size(), v,
                           std::chars_format::fixed, decimals);
    if (r.ec != std::errc{}) {
      ok_ = false;
      return;
    }
    len_ = static_cast<std::size_t>(r.ptr - out_.data());
  }
  void fixed(double v, int decimals) noexcept {
    if (!ok_) return;
    auto r = std::to_chars(out_.data() + len_, out_.data() + out_.size(), v,
                           std::chars_format::fixed, decimals);
    if (r.ec != std::errc{}) {
      ok_ = false;
      return;
    }
    len_ = static_cast<std::size_t>(r.ptr - out_.data());
  }
  // A heading as NMEA writes it (see telemetry.hpp): tenths in [0, 3600), "ddd.d".
  void heading(float heading_mag_deg, float declination_deg) noexcept {
    if (!ok_) return;
    if (!std::isfinite(heading_mag_deg) || !std::isfinite(declination_deg)) {
      ok_ = false;
      return;
    }
    // 10 * a float is exact in double; the declination in thousandths of a degree, then tenths: an
    // integer for a declination of one decimal, so the sum's rounding is the magnetic heading's.
    const double d_tenths = std::round(static_cast<double>(declination_deg) * 1000.0) / 100.0;
    // A tie rounded up (not away from zero): round(x + k) = round(x) + k for an integer k, also where
    // x + k is negative (before the wrap). x - floor(x) is exact (no "+ 0.5" rounded in double).
    const double x = 10.0 * static_cast<double>(heading_mag_deg) + d_tenths;
    const double fl = std::floor(x);
    double t = std::fmod(x - fl >= 0.5 ? fl + 1.0 : fl, 3600.0);
    if (t < 0.0) t += 3600.0;
    const auto n = static_cast<unsigned>(t);  // [0, 3600)
    auto r = std::to_chars(out_.data() + len_, out_.data() + out_.size(), n / 10u);
    if (r.ec != std::errc{}) {
      ok_ = false;
      return;
    }
    len_ = static_cast<std::size_t>(r.ptr - out_.data());
    put('.');
    put(static_cast<char>('0' + n % 10u));
  }
  // The shortest decimal that reads back as v (finite values only).
  void shortest(float v) noexcept {
    if (!ok_) return;
    if (!std::isfinite(v)) {
      ok_ = false;
      return;
    }
    auto r = std::to_chars(out_.data() + len_, out_.data() + out_.size(), v);
    if (r.ec != std::errc{}) {
      ok_ = false;
      return;
    }
    len_ = static_cast<std::size_t>(r.ptr - out_.data());
  }
  void hex(std::uint32_t v) noexcept {
    if (!ok_) return;
    auto r = std::to_chars(out_.data() + len_, out_.data() + out_.size(), v, 16);
    if (r.ec != std::errc{}) {
      ok_ = false;
      return;
    }
    len_ = static_cast<std::size_t>(r.ptr - out_.data());
  }
  void hex2_upper(std::uint8_t v) noexcept {
    constexpr char kDigits[] = "0123456789ABCDEF";
    put(kDigits[v >> 4]);
    put(kDigits[v & 0x0F]);
  }
  [[nodiscard]] std::size_t size() const noexcept { return ok_ ? len_ : 0; }
  [[nodiscard]] bool ok() const noexcept { return ok_; }
  [[nodiscard]] const char* data() const noexcept { return out_.data(); }
  [[nodiscard]] std::size_t len() const noexcept { return len_; }

 private:
  std::span<char> out_;
  std::size_t len_ = 0;
  bool ok_ = true;
};

// Little-endian payload packing.
class Packer {
 public:
  explicit Packer(std::uint8_t* p) noexcept : p_(p) {}
  void u8(std::uint8_t v) noexcept { p_[n_++] = v; }
  void u16(std::uint16_t v) noexcept {
    u8(static_cast<std::uint8_t>(v & 0xFF));
    u8(static_cast<std::uint8_t>(v >> 8));
  }
  void u32(std::uint32_t v) noexcept {
    for (int i = 0; i < 4; ++i) u8(static_cast<std::uint8_t>((v >> (8 * i)) & 0xFF));
  }
  void u64(std::uint64_t v) noexcept {
    for (int i = 0; i < 8; ++i) u8(static_cast<std::uint8_t>((v >> (8 * i)) & 0xFF));
  }
  void f32(float v) noexcept {
    finite_ = finite_ && std::isfinite(v);
    std::uint32_t bits = 0;
    std::memcpy(&bits, &v, sizeof bits);
    u32(bits);
  }
  // false once a non-finite float was packed: the message is then not sent.
  [[nodiscard]] bool finite() const noexcept { return finite_; }

 private:
  std::uint8_t* p_;
  std::size_t n_ = 0;
  bool finite_ = true;
};

}  // namespace

// ---- MAVLink --------------------------------------------------------------------------------

std::uint16_t crc_mcrf4xx_accumulate(std::uint8_t byte, std::uint16_t crc) noexcept {
  std::uint8_t tmp = static_cast<std::uint8_t>(byte ^ static_cast<std::uint8_t>(crc & 0xFF));
  tmp = static_cast<std::uint8_t>(tmp ^ static_cast<std::uint8_t>(tmp << 4));
  return static_cast<std::uint16_t>((crc >> 8) ^ (static_cast<std::uint16_t>(tmp) << 8) ^
                                    (static_cast<std::uint16_t>(tmp) << 3) ^
                                    (static_cast<std::uint16_t>(tmp) >> 4));
}

std::uint16_t crc_mcrf4xx(std::span<const std::uint8_t> bytes, std::uint16_t crc) noexcept {
  for (std::uint8_t b : bytes) crc = crc_mcrf4xx_accumulate(b, crc);
  return crc;
}

std::size_t MavlinkEncoder::frame(std::span<std::uint8_t> out, const mavlink::MessageInfo& msg,
                                  std::span<const std::uint8_t> payload) noexcept {
  if (out.size() < mavlink::kMaxFrame || payload.size() > mavlink::kMaxPayload) return 0;
  // MAVLink v2 payload truncation: trailing zero bytes are dropped, the first byte always stays.
  std::size_t len = payload.size();
  while (len > 1 && payload[len - 1] == 0) --len;
  std::uint8_t* p = out.data();
  p[0] = mavlink::kStx;
  p[1] = static_cast<std::uint8_t>(len);
  p[2] = 0;  // incompat_flags: not signed
  p[3] = 0;  // compat_flags
  p[4] = seq_++;
  p[5] = sysid_;
  p[6] = compid_;
  p[7] = static_cast<std::uint8_t>(msg.id & 0xFF);
  p[8] = static_cast<std::uint8_t>((msg.id >> 8) & 0xFF);
  p[9] = static_cast<std::uint8_t>((msg.id >> 16) & 0xFF);
  if (len > 0) std::memcpy(p + mavlink::kHeaderLen, payload.data(), len);
  std::uint16_t crc = crc_mcrf4xx(std::span<const std::uint8_t>(p + 1, mavlink::kHeaderLen - 1 + len));
  crc = crc_mcrf4xx_accumulate(msg.crc_extra, crc);
  p[mavlink::kHeaderLen + len] = static_cast<std::uint8_t>(crc & 0xFF);
  p[mavlink::kHeaderLen + len + 1] = static_cast<std::uint8_t>(crc >> 8);
  return mavlink::kHeaderLen + len + 2;
}

std::size_t MavlinkEncoder::heartbeat(std::span<std::uint8_t> out, bool healthy) noexcept {
  std::array<std::uint8_t, mavlink::kHeartbeat.payload_len> pl{};
  Packer pk(pl.data());
  pk.u32(0);                               // custom_mode
  pk.u8(mavlink::kMavTypeGeneric);         // type
  pk.u8(mavlink::kMavAutopilotInvalid);    // autopilot: not a flight controller
  pk.u8(0);                                // base_mode
  pk.u8(healthy ? mavlink::kMavStateActive : mavlink::kMavStateCritical);  // system_status
  pk.u8(mavlink::kMavlinkVersion);         // mavlink_version
  return frame(out, mavlink::kHeartbeat, pl);
}

std::size_t MavlinkEncoder::attitude(std::span<std::uint8_t> out, std::uint32_t time_boot_ms,
                                     const core::AttitudeReport& r) noexcept {
  std::array<std::uint8_t, mavlink::kAttitude.payload_len> pl{};
  Packer pk(pl.data());
  pk.u32(time_boot_ms);
  for (float v : r.rpy_rad) pk.f32(v);
  for (float v : r.rate_rads) pk.f32(v);
  return pk.finite() ? frame(out, mavlink::kAttitude, pl) : 0;  // 0: not sent
}

std::size_t MavlinkEncoder::attitude_quaternion(std::span<std::uint8_t> out, std::uint32_t time_boot_ms,
                                                const core::AttitudeReport& r) noexcept {
  std::array<std::uint8_t, mavlink::kAttitudeQuaternion.payload_len> pl{};
  Packer pk(pl.data());
  pk.u32(time_boot_ms);
  for (float c : r.q_ned) pk.f32(c);  // q1..q4 = w, x, y, z
  for (float v : r.rate_rads) pk.f32(v);
  // extension repr_offset_q[4] omitted (all zero = no offset; v2 truncation allows it)
  return pk.finite() ? frame(out, mavlink::kAttitudeQuaternion, pl) : 0;  // 0: not sent
}

std::size_t MavlinkEncoder::highres_imu(std::span<std::uint8_t> out, const core::AttitudeReport& r) noexcept {
  constexpr float kUtToGauss = 0.01f;
  constexpr std::uint16_t kUpdatedAccGyrMagTemp = 0x01FF | 0x1000;
  std::array<std::uint8_t, mavlink::kHighresImu.payload_len> pl{};
  Packer pk(pl.data());
  pk.u64(static_cast<std::uint64_t>(r.t_ns / 1000));
  for (float v : r.acc_ms2) pk.f32(v);  // specific force in FRD: level reads (0, 0, -9.81)
  for (float v : r.rate_rads) pk.f32(v);
  for (float v : r.mag_uT) pk.f32(v * kUtToGauss);
  pk.f32(0.0f);  // abs_pressure (no sensor)
  pk.f32(0.0f);  // diff_pressure
  pk.f32(0.0f);  // pressure_alt
  pk.f32(r.temp_degC);
  pk.u16(kUpdatedAccGyrMagTemp);
  return pk.finite() ? frame(out, mavlink::kHighresImu, pl) : 0;  // 0: not sent
}

// ---- NMEA -----------------------------------------------------------------------------------

std::uint8_t nmea_checksum(std::string_view body) noexcept {
  std::uint8_t c = 0;
  for (char ch : body) c = static_cast<std::uint8_t>(c ^ static_cast<std::uint8_t>(ch));
  return c;
}

namespace {
std::size_t nmea_finish(Writer& w) noexcept {
  if (!w.ok() || w.len() < 1) return 0;
  const std::uint8_t cs = nmea_checksum(std::string_view(w.data() + 1, w.len() - 1));
  w.put('*');
  w.hex2_upper(cs);
  w.put("\r\n");
  if (w.size() > kNmeaMaxSentence) return 0;
  return w.size();
}
}  // namespace

std::size_t nmea_hchdm(std::span<char> out, float heading_mag_deg) noexcept {
  Writer w(out);
  w.put("$HCHDM,");
  w.heading(heading_mag_deg, 0.0f);
  w.put(",M");
  return nmea_finish(w);
}

std::size_t nmea_hchdg(std::span<char> out, float heading_mag_deg, bool has_declination,
                       float declination_deg) noexcept {
  Writer w(out);
  w.put("$HCHDG,");
  w.heading(heading_mag_deg, 0.0f);
  w.put(",,,");  // deviation: not known (the magnetometer calibration takes the board's own field out)
  if (has_declination) {
    w.fixed(std::fabs(declination_deg), 1);
    w.put(declination_deg < 0.0f ? ",W" : ",E");
  } else {
    w.put(',');
  }
  return nmea_finish(w);
}

std::size_t nmea_hchdt(std::span<char> out, float heading_mag_deg, float declination_deg) noexcept {
  Writer w(out);
  w.put("$HCHDT,");
  w.heading(heading_mag_deg, declination_deg);
  w.put(",T");
  return nmea_finish(w);
}

std::size_t nmea_ptnthtm(std::span<char> out, float heading_mag_deg, float declination_deg, float pitch, float roll,
                         float dip, float mag_len_uT) noexcept {
  Writer w(out);
  w.put("$PTNTHTM,");
  w.heading(heading_mag_deg, declination_deg);
  w.put(",N,");
  w.fixed(pitch, 1);
  w.put(",N,");
  w.fixed(roll, 1);
  w.put(",N,");
  w.fixed(dip, 1);
  w.put(',');
  w.fixed(mag_len_uT, 1);
  return nmea_finish(w);
}

std::size_t nmea_hcxdr(std::span<char> out, float pitch_deg, float roll_deg) noexcept {
  Writer w(out);
  w.put("$HCXDR,A,");
  w.fixed(pitch_deg, 1);
  w.put(",D,PTCH,A,");
  w.fixed(roll_deg, 1);
  w.put(",D,ROLL");
  return nmea_finish(w);
}

std::size_t nmea_hcrot(std::span<char> out, float rate_deg_per_min) noexcept {
  Writer w(out);
  w.put("$HCROT,");
  w.fixed(rate_deg_per_min, 1);
  w.put(",A");
  return nmea_finish(w);
}

float vertical_rate_rads(const core::AttitudeReport& r) noexcept {
  const core::Quatf& q = r.q_ned;  // body -> NED: the third row of its rotation matrix
  const float wx = r.rate_rads[0] - r.gyro_bias_rads[0];
  const float wy = r.rate_rads[1] - r.gyro_bias_rads[1];
  const float wz = r.rate_rads[2] - r.gyro_bias_rads[2];
  const float r20 = 2.0f * (q[1] * q[3] - q[0] * q[2]);
  const float r21 = 2.0f * (q[2] * q[3] + q[0] * q[1]);
  const float r22 = 1.0f - 2.0f * (q[1] * q[1] + q[2] * q[2]);
  return r20 * wx + r21 * wy + r22 * wz;
}

// ---- SignalK --------------------------------------------------------------------------------

namespace {
// An angle in [0, 2 pi) from degrees in [0, 360).
float heading_rad(float deg) noexcept {
  float a = deg * (kPi / 180.0f);
  if (a >= 2.0f * kPi) a -= 2.0f * kPi;
  if (a < 0.0f) a += 2.0f * kPi;
  return a;
}
void sk_value(Writer& w, std::string_view path, float v) noexcept {
  w.put(",{\"path\":\"");
  w.put(path);
  w.put("\",\"value\":");
  w.fixed(v, 5);
  w.put('}');
}
}  // namespace

std::size_t signalk_delta(std::span<char> out, const core::AttitudeReport& r,
                          std::string_view label_json) noexcept {
  if (!core::attitude_valid(r.est_flags)) return 0;
  const bool heading = core::heading_valid(r.est_flags);
  Writer w(out);
  w.put(R"({"context":"vessels.self","updates":[{"source":{"label":")");
  w.put(label_json);
  w.put(R"("},"values":[{"path":"navigation.attitude","value":{"roll":)");
  w.fixed(r.rpy_rad[0], 5);
  w.put(",\"pitch\":");
  w.fixed(r.rpy_rad[1], 5);
  if (heading) {
    w.put(",\"yaw\":");
    w.fixed(r.rpy_rad[2], 5);
  }
  w.put("}}");
  if (heading) {
    sk_value(w, "navigation.headingMagnetic", heading_rad(r.heading_mag_deg));
    if (r.north == core::North::True) sk_value(w, "navigation.headingTrue", heading_rad(r.heading_deg));
  }
  sk_value(w, "navigation.rateOfTurn", vertical_rate_rads(r));
  w.put("]}]}\n");
  return w.size();
}

// ---- text -----------------------------------------------------------------------------------

std::size_t text_line(std::span<char> out, const core::AttitudeReport& r) noexcept {
  Writer w(out);
  w.put("t=");
  w.fixed(static_cast<double>(r.t_ns) * 1e-9, 4);
  w.put(" q=");
  for (std::size_t i = 0; i < 4; ++i) {
    if (i) w.put(',');
    w.fixed(r.q_enu_raw[i], 5);
  }
  w.put(" rpy=");
  for (std::size_t i = 0; i < 3; ++i) {
    if (i) w.put(',');
    w.fixed(r.rpy_raw_rad[i] * kRadToDeg, 2);
  }
  w.put(" rpy_comp=");
  for (std::size_t i = 0; i < 3; ++i) {
    if (i) w.put(',');
    w.fixed(r.rpy_rad[i] * kRadToDeg, 2);
  }
  w.put(" est=0x");
  w.hex(r.est_flags);
  w.put(" imu=0x");
  w.hex(r.sample_flags);
  w.put(" bias=");
  for (std::size_t i = 0; i < 3; ++i) {
    if (i) w.put(',');
    w.fixed(r.gyro_bias_rads[i] * 57.2957795f, 4);
  }
  w.put((r.est_flags & core::kFlagRest) != 0 ? " rest=1" : " rest=0");
  const std::uint32_t f = r.est_flags;
  w.put((f & core::kFlagMagRejected) != 0    ? " mag=rejected"
        : (f & core::kFlagMagDisturbed) != 0 ? " mag=disturbed"
        : (f & core::kFlagMagOffset) != 0    ? " mag=offset"
        : (f & core::kFlagMagStale) != 0     ? " mag=stale"
                                             : " mag=ok");
  w.put(" mag_age=");
  w.fixed(r.mag_age_s, 2);
  w.put((f & core::kFlagAccRejected) != 0 ? " acc=rejected" : " acc=ok");
  w.put('\n');
  return w.size();
}

std::size_t text_metadata_line(std::span<char> out, const core::AttitudeReport& r) noexcept {
  Writer w(out);
  if (r.north == core::North::True) {
    w.put("# ahrs text: north=true declination_deg=");
    w.shortest(r.declination_deg);
    w.put(" (q, rpy and rpy_comp relative to true north: yaw = magnetic yaw + declination, east positive)\n");
  } else {
    w.put("# ahrs text: north=magnetic (q, rpy and rpy_comp relative to magnetic north: no declination configured)\n");
  }
  return w.size();
}

}  // namespace ahrs::firmware::run
