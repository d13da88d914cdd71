// The telemetry protocols (MAVLink v2, NMEA 0183, text) as Encoders, and their registry. The
// message formats themselves are in telemetry.cpp.
#include <array>
#include <cmath>
#include <string>
#include <utility>

#include "ahrs/firmware/io/text_escape.hpp"
#include "ahrs/firmware/run/encoder.hpp"
#include "ahrs/firmware/run/mavlink_component.hpp"
#include "ahrs/firmware/run/telemetry.hpp"

namespace ahrs::firmware::run {

namespace {

constexpr float kRadToDeg = 57.29577951308232f;

// n == 0: the formatter refused the message (a non-finite value): counted, not sent.
void send(MessageOut& out, const std::uint8_t* p, std::size_t n) noexcept {
  if (n > 0)
    out.message({p, n});
  else
    out.suppressed();
}
void send(MessageOut& out, const char* p, std::size_t n) noexcept {
  send(out, reinterpret_cast<const std::uint8_t*>(p), n);
}

// HEARTBEAT at its own period (by sample time), ATTITUDE + ATTITUDE_QUATERNION (+ HIGHRES_IMU)
// per slot while the attitude is valid. Attitude of the FRD body in NED, relative to the report's
// north: true north with a declination, magnetic north without one.
// Validity (MAVLink's ATTITUDE has no validity field, so an invalid attitude is not sent): ATTITUDE
// and ATTITUDE_QUATERNION only when core::heading_valid() (they carry a yaw: not before the
// magnetometer has set the heading, not while the sensor is frozen, initialising or the gyro
// invalid); HIGHRES_IMU (the sensor values) once initialised and not while the sensor is frozen.
// HEARTBEAT system_status MAV_STATE_CRITICAL while the sensor is frozen, after a stall, or with the
// gyro or the accelerometer invalid; MAV_STATE_ACTIVE otherwise (also while initialising). A change
// of that state sends a HEARTBEAT at once, besides the periodic ones.
class MavlinkProtocol final : public Encoder {
 public:
  explicit MavlinkProtocol(const EncoderSettings& s) noexcept
      : mav_(s.mavlink_sysid, s.mavlink_compid),
        component_(mav_, s.mavlink_sysid, s.mavlink_compid, component_init(s), nullptr),
        period_ns_(s.heartbeat_period_ns),
        period_hz_(component_.heartbeat_hz()) {}
  void encode(const core::AttitudeReport& r, MessageOut& out) noexcept override {
    component_.slot(r, out);  // answers what the ground station sent (set_reply_input)
    const std::uint8_t asked = component_.take_requested();
    constexpr std::uint32_t kCritical =
        core::kFlagGyroInvalid | core::kFlagAccRejected | core::kFlagSensorFrozen | core::kFlagStall;
    const bool healthy = (r.est_flags & kCritical) == 0;
    if (component_.heartbeat_hz() != period_hz_) {  // HEARTBEAT_HZ set live: the period in force from now
      period_hz_ = component_.heartbeat_hz();
      period_ns_ = std::llround(1e9 / static_cast<double>(period_hz_));
      if (started_ && last_heartbeat_ns_ + period_ns_ < next_heartbeat_ns_)
        next_heartbeat_ns_ = last_heartbeat_ns_ + period_ns_;
    }
    const std::int64_t period_ns = period_ns_;
    if (!started_ || r.t_ns >= next_heartbeat_ns_) {
      if (!started_) next_heartbeat_ns_ = r.t_ns;
      started_ = true;
      const std::int64_t behind = r.t_ns - next_heartbeat_ns_;
      next_heartbeat_ns_ += (behind / period_ns + 1) * period_ns;
      last_heartbeat_ns_ = r.t_ns;
      send(out, buf_.data(), mav_.heartbeat(buf_, healthy));
      healthy_sent_ = healthy;
    } else if (healthy != healthy_sent_ || (asked & 1u) != 0) {
      // The state changed (said at once, not at the next period), or MAV_CMD_REQUEST_MESSAGE asked.
      send(out, buf_.data(), mav_.heartbeat(buf_, healthy));
      healthy_sent_ = healthy;
    }
    const auto ms = static_cast<std::uint32_t>(r.t_ns / 1'000'000);
    if (core::heading_valid(r.est_flags)) {
      send(out, buf_.data(), mav_.attitude(buf_, ms, r));
      send(out, buf_.data(), mav_.attitude_quaternion(buf_, ms, r));
    }
    const bool imu_ok = !r.initialising && (r.est_flags & core::kFlagSensorFrozen) == 0;
    if ((component_.highres_imu() || (asked & 8u) != 0) && imu_ok)
      send(out, buf_.data(), mav_.highres_imu(buf_, r));
  }
  void set_reply_input(hal::ByteSink* in) noexcept override { component_.set_input(in); }
  void set_host(MavlinkHost* host) noexcept override { component_.set_host(host); }
  bool reply_counters(ReplyCounters& c) const noexcept override {
    const mavlink::ParserStats& p = component_.parser_stats();
    const ComponentStats& k = component_.stats();
    c = {k.bytes_read,   p.frames,       p.crc_errors,         p.unknown,      p.signed_frames, p.garbage,
         k.other_target, k.param_values, k.param_set_rejected, k.command_acks, k.read_failures};
    return true;
  }

 private:
  static MavlinkParamInit component_init(const EncoderSettings& s) noexcept {
    MavlinkParamInit p = s.mavlink_params;
    p.heartbeat_hz = static_cast<float>(1e9 / static_cast<double>(s.heartbeat_period_ns));
    p.highres_imu = s.mavlink_highres_imu;
    return p;
  }
  MavlinkEncoder mav_;
  MavlinkComponent component_;
  std::int64_t period_ns_;
  float period_hz_;
  bool started_ = false;
  bool healthy_sent_ = true;  // system_status of the last HEARTBEAT sent: ACTIVE
  std::int64_t next_heartbeat_ns_ = 0;
  std::int64_t last_heartbeat_ns_ = 0;  // of the last periodic HEARTBEAT
  std::array<std::uint8_t, mavlink::kMaxFrame> buf_{};
};

// While the heading is valid (core::heading_valid(): not initialising, not frozen, the gyro valid,
// the heading set by the magnetometer), per slot: $HCHDM (magnetic heading), $HCHDG (magnetic heading
// and the declination as the variation, empty without one), $HCHDT (true heading; only with a
// declination: without one the true heading is not known) and $PTNTHTM (heading relative to the
// report's north, as $HCHDT's when there is one: gpsd puts both in ATT.heading; pitch, roll, dip, |B|).
// While the attitude is valid (core::attitude_valid(): a heading is not needed), when switched on
// ([nmea] xdr, rot): $HCXDR (pitch and roll as the transducers PTCH and ROLL) and $HCROT (rate of
// turn about the vertical, deg/min).
class NmeaProtocol final : public Encoder {
 public:
  explicit NmeaProtocol(const EncoderSettings& s) noexcept : xdr_(s.nmea_xdr), rot_(s.nmea_rot) {}
  void encode(const core::AttitudeReport& r, MessageOut& out) noexcept override {
    if (core::heading_valid(r.est_flags)) {  // these sentences carry the heading
      const bool true_north = r.north == core::North::True;
      const float decl = true_north ? r.declination_deg : 0.0f;
      emit(out, nmea_hchdm(buf_, r.heading_mag_deg));
      emit(out, nmea_hchdg(buf_, r.heading_mag_deg, true_north, decl));
      if (true_north) emit(out, nmea_hchdt(buf_, r.heading_mag_deg, decl));
      emit(out, nmea_ptnthtm(buf_, r.heading_mag_deg, decl, r.rpy_rad[1] * kRadToDeg,
                             r.rpy_rad[0] * kRadToDeg, r.mag_dip_deg, r.mag_norm_uT));
    }
    if (!core::attitude_valid(r.est_flags)) return;
    if (xdr_) emit(out, nmea_hcxdr(buf_, r.rpy_rad[1] * kRadToDeg, r.rpy_rad[0] * kRadToDeg));
    if (rot_) emit(out, nmea_hcrot(buf_, vertical_rate_rads(r) * kRadToDeg * 60.0f));
  }

 private:
  void emit(MessageOut& out, std::size_t n) noexcept { send(out, buf_.data(), n); }
  bool xdr_;
  bool rot_;
  std::array<char, kNmeaMaxSentence + 1> buf_{};
};

// One SignalK delta per slot while the attitude is valid (signalk_delta(): navigation.attitude,
// the headings while the heading is valid, headingTrue with a declination, rateOfTurn), with the
// configured source.label. Nothing while the attitude is not valid.
class SignalkProtocol final : public Encoder {
 public:
  explicit SignalkProtocol(const EncoderSettings& s) {
    const std::string j = io::json_string(s.signalk_label);  // start-up: may allocate
    const std::string_view inner = std::string_view(j).substr(1, j.size() - 2);
    label_len_ = inner.size() <= label_.size() ? inner.size() : 0;  // longer: refused by check_signalk_label
    inner.copy(label_.data(), label_len_);
  }
  void encode(const core::AttitudeReport& r, MessageOut& out) noexcept override {
    if (!core::attitude_valid(r.est_flags)) return;
    send(out, buf_.data(), signalk_delta(buf_, r, std::string_view(label_.data(), label_len_)));
  }

 private:
  std::array<char, kSignalkMaxLabel * 6> label_{};  // escaped: at most 6 bytes per byte (\u00XX)
  std::size_t label_len_ = 0;
  std::array<char, kSignalkMaxDelta> buf_{};
};

// One line per slot, from the first sample on (see text_line()), also while the attitude is not
// valid: the est= field then has kFlagInitialising, kFlagSensorFrozen or kFlagGyroInvalid set. Before the
// first one, and again before the first line at or after every text_metadata_period_ns of sample time since
// then (an absolute schedule, as the heartbeat's) and before the first line after the output was reopened,
// the metadata line that says which north the angles are relative to (text_metadata_line(), made of
// this slot's report into the encoder's fixed buffer): a reader that opens the port later learns it.
class TextProtocol final : public Encoder {
 public:
  explicit TextProtocol(const EncoderSettings& s) noexcept : period_ns_(s.text_metadata_period_ns) {}
  void encode(const core::AttitudeReport& r, MessageOut& out) noexcept override {
    const bool due = !started_ || reopened_ || (period_ns_ > 0 && r.t_ns >= next_metadata_ns_);
    if (!started_) next_metadata_ns_ = r.t_ns;
    if (due) {
      started_ = true;
      reopened_ = false;
      if (period_ns_ > 0 && r.t_ns >= next_metadata_ns_) {
        const std::int64_t behind = r.t_ns - next_metadata_ns_;
        next_metadata_ns_ += (behind / period_ns_ + 1) * period_ns_;
      }
      send(out, buf_.data(), text_metadata_line(buf_, r));
    }
    send(out, buf_.data(), text_line(buf_, r));
  }
  void output_reopened() noexcept override { reopened_ = true; }

 private:
  std::int64_t period_ns_;
  bool started_ = false;
  bool reopened_ = false;
  std::int64_t next_metadata_ns_ = 0;
  std::array<char, kTextMaxLine> buf_{};
};

template <class T>
std::unique_ptr<Encoder> make(const EncoderSettings& s) {
  return std::make_unique<T>(s);
}

constexpr EncoderEntry kEncoders[] = {
    {"mavlink",
     "MAVLink v2: HEARTBEAT (MAV_STATE_CRITICAL while the sensor is frozen or the gyro/accel invalid), "
     "ATTITUDE, ATTITUDE_QUATERNION (only while the attitude and heading are valid), HIGHRES_IMU",
     &make<MavlinkProtocol>},
    {"nmea",
     "NMEA 0183: $HCHDM, $HCHDG, $HCHDT (with a declination only), $PTNTHTM (only while the attitude and "
     "heading are valid); $HCXDR (pitch, roll) and $HCROT (rate of turn) while the attitude is valid ([nmea] "
     "xdr, rot)",
     &make<NmeaProtocol>},
    {"text",
     "one text line per output: time, quaternion, angles, flags, health (after a '# ahrs text: north=' line, "
     "sent again every 10 s and after a reopen)",
     &make<TextProtocol>},
    {"signalk",
     "SignalK delta JSON, one line per slot while the attitude is valid: navigation.attitude, "
     "headingMagnetic, "
     "headingTrue (with a declination), rateOfTurn (SI units)",
     &make<SignalkProtocol>},
};

}  // namespace

std::span<const EncoderEntry> encoder_registry() noexcept { return kEncoders; }

std::string encoder_names() {
  std::string s;
  for (const EncoderEntry& e : kEncoders) {
    if (!s.empty()) s += " | ";
    s += e.name;
  }
  return s;
}

std::string EncoderSet::create(std::span<const std::string> names, const EncoderSettings& settings) {
  for (const std::string& n : names) {
    const EncoderEntry* e = find_encoder(n);
    if (e == nullptr) return "protocol '" + n + "' is not one of " + encoder_names();
    if (e->make == nullptr) return "protocol '" + n + "': " + std::string(e->what);
    if (!add(e->make(settings))) return "at most " + std::to_string(kMaxEncoders) + " protocols at once";
  }
  return {};
}

bool EncoderSet::add(std::unique_ptr<Encoder> e) {
  if (!e || n_ == kMaxEncoders) return false;
  ptrs_[n_] = e.get();
  owned_[n_++] = std::move(e);
  return true;
}

const EncoderEntry* find_encoder(std::string_view name) noexcept {
  for (const EncoderEntry& e : kEncoders)
    if (e.name == name) return &e;
  return nullptr;
}

}  // namespace ahrs::firmware::run
