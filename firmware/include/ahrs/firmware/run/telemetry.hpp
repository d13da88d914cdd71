// Message formats of `ahrs run`'s telemetry: MAVLink v2 frames, NMEA 0183 sentences and a text line,
// each written into a caller-owned fixed buffer (no heap, no exceptions) from a core::AttitudeReport.
// The protocols that send them are Encoders (encoder.hpp). See docs/run.md "Protocols".
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "ahrs/core/attitude_report.hpp"

namespace ahrs::firmware::run {

// ---- MAVLink v2 -----------------------------------------------------------------------------
// CRC-16/MCRF4XX (X.25 polynomial, init 0xFFFF, reflected, no final xor), as MAVLink uses.
[[nodiscard]] std::uint16_t crc_mcrf4xx(std::span<const std::uint8_t> bytes,
                                        std::uint16_t crc = 0xFFFF) noexcept;
[[nodiscard]] std::uint16_t crc_mcrf4xx_accumulate(std::uint8_t byte, std::uint16_t crc) noexcept;

namespace mavlink {
inline constexpr std::uint8_t kStx = 0xFD;
inline constexpr std::size_t kHeaderLen = 10;
inline constexpr std::size_t kMaxPayload = 255;
inline constexpr std::size_t kMaxFrame = kHeaderLen + kMaxPayload + 2;

struct MessageInfo {
  std::uint32_t id;
  std::uint8_t crc_extra;
  std::uint8_t payload_len;  // without extensions
};
inline constexpr MessageInfo kHeartbeat{0, 50, 9};
inline constexpr MessageInfo kScaledImu{26, 170, 22};
inline constexpr MessageInfo kAttitude{30, 39, 28};
inline constexpr MessageInfo kAttitudeQuaternion{31, 246, 32};
inline constexpr MessageInfo kHighresImu{105, 93, 62};

// MAV_TYPE / MAV_AUTOPILOT / MAV_STATE values used in HEARTBEAT.
inline constexpr std::uint8_t kMavTypeGeneric = 0;
inline constexpr std::uint8_t kMavAutopilotInvalid = 8;
inline constexpr std::uint8_t kMavStateActive = 4;
inline constexpr std::uint8_t kMavStateCritical = 5;
inline constexpr std::uint8_t kMavlinkVersion = 3;
}  // namespace mavlink

class MavlinkEncoder {
 public:
  MavlinkEncoder(std::uint8_t sysid = 1, std::uint8_t compid = 200) noexcept
      : sysid_(sysid), compid_(compid) {}
  // Each returns the frame length written into `out` (0 if `out` is smaller than kMaxFrame).
  std::size_t heartbeat(std::span<std::uint8_t> out, bool healthy) noexcept;
  // ATTITUDE (rpy_rad, rate_rads), ATTITUDE_QUATERNION (q_ned, rate_rads), HIGHRES_IMU (body-frame
  // acc, rate, mag, temperature at t_ns) of the report.
  std::size_t attitude(std::span<std::uint8_t> out, std::uint32_t time_boot_ms,
                       const core::AttitudeReport& r) noexcept;
  std::size_t attitude_quaternion(std::span<std::uint8_t> out, std::uint32_t time_boot_ms,
                                  const core::AttitudeReport& r) noexcept;
  std::size_t highres_imu(std::span<std::uint8_t> out, const core::AttitudeReport& r) noexcept;
  // Frames any payload (zero-truncated per MAVLink v2); exposed for tests.
  std::size_t frame(std::span<std::uint8_t> out, const mavlink::MessageInfo& msg,
                    std::span<const std::uint8_t> payload) noexcept;
  [[nodiscard]] std::uint8_t next_sequence() const noexcept { return seq_; }

 private:
  std::uint8_t sysid_;
  std::uint8_t compid_;
  std::uint8_t seq_ = 0;
};

// ---- NMEA 0183 ------------------------------------------------------------------------------
inline constexpr std::size_t kNmeaMaxSentence = 82;  // NMEA 0183 limit incl. '$' and CRLF

// XOR of every byte between '$' and '*' (the body passed here excludes both).
[[nodiscard]] std::uint8_t nmea_checksum(std::string_view body) noexcept;
// Headings (clockwise from north) are written with 1 decimal, wrapped to [0, 360) ("360.0" never):
// round(10 * heading_mag_deg + 10 * declination_deg) tenths, a tie rounded up, the declination
// taken to 0.001 deg. So a sentence's true heading is its magnetic one plus the declination to the
// tenth, exactly so for a declination of one decimal (the sentences of one slot agree).
// Each function returns the sentence's length (0 if it does not fit in `out` or 82 bytes, or a
// value is not finite).
// "$HCHDM,<magnetic heading>,M*hh\r\n".
std::size_t nmea_hchdm(std::span<char> out, float heading_mag_deg) noexcept;
// "$HCHDG,<magnetic heading>,,,<|declination|>,<E|W>*hh\r\n" (deviation unknown: empty); without a
// declination the variation fields are empty too: "$HCHDG,<magnetic heading>,,,,*hh\r\n".
std::size_t nmea_hchdg(std::span<char> out, float heading_mag_deg, bool has_declination,
                       float declination_deg) noexcept;
// "$HCHDT,<magnetic heading + declination>,T*hh\r\n": the true heading (sent only when a declination
// is configured).
std::size_t nmea_hchdt(std::span<char> out, float heading_mag_deg, float declination_deg) noexcept;
// "$PTNTHTM,<heading>,N,<pitch>,N,<roll>,N,<dip>,<mag_len>*hh\r\n" (TNT Revolution compass
// sentence; gpsd reports it as ATT, heading in the same field as $HCHDT's). The heading is
// heading_mag_deg + declination_deg: pass 0 for the magnetic heading. Angles in degrees, mag_len in uT.
std::size_t nmea_ptnthtm(std::span<char> out, float heading_mag_deg, float declination_deg, float pitch_deg,
                         float roll_deg, float dip_deg, float mag_len_uT) noexcept;

// "$HCXDR,A,<pitch>,D,PTCH,A,<roll>,D,ROLL*hh\r\n": two angular-displacement transducers in
// degrees with 1 decimal, named as OpenCPN's dashboard and SignalK's XDR converters read them
// (PTCH: bow up positive; ROLL: heel to starboard positive, i.e. MAVLink's roll, right side down).
std::size_t nmea_hcxdr(std::span<char> out, float pitch_deg, float roll_deg) noexcept;
// "$HCROT,<rate of turn>,A*hh\r\n": degrees per minute with 1 decimal, negative = bow turns to port.
std::size_t nmea_hcrot(std::span<char> out, float rate_deg_per_min) noexcept;
// The rate of turn about the earth's vertical (down positive: clockwise seen from above, the bow
// turning to starboard) [rad/s]: the body rate less the estimator's gyro bias, turned into NED by
// q_ned (its down component).
[[nodiscard]] float vertical_rate_rads(const core::AttitudeReport& r) noexcept;

// ---- SignalK delta --------------------------------------------------------------------------
inline constexpr std::size_t kSignalkMaxDelta = 768;  // 400 + the longest escaped label
inline constexpr std::size_t kSignalkMaxLabel = 64;   // source.label, as configured (before escaping)
// One SignalK delta (one line of JSON, '\n' at the end) of a report whose attitude is valid:
//   {"context":"vessels.self","updates":[{"source":{"label":"<label>"},"values":[
//    {"path":"navigation.attitude","value":{"roll":r,"pitch":p,"yaw":y}},
//    {"path":"navigation.headingMagnetic","value":h},{"path":"navigation.headingTrue","value":t},
//    {"path":"navigation.rateOfTurn","value":w}]}]}
// SI units: radians (5 decimals), rad/s (5 decimals). yaw, headingMagnetic and headingTrue only
// while the heading is valid (core::heading_valid), headingTrue only with a declination
// (r.north == True); headings in [0, 2 pi). `label_json` is the label already escaped for a JSON
// string (without the quotes). No timestamp: the server stamps what it receives. Returns the length,
// 0 when it does not fit or a value is not finite.
std::size_t signalk_delta(std::span<char> out, const core::AttitudeReport& r,
                          std::string_view label_json) noexcept;

// ---- text line ------------------------------------------------------------------------------
inline constexpr std::size_t kTextMaxLine = 320;
// "t=<s> q=<w>,<x>,<y>,<z> rpy=<r>,<p>,<y> rpy_comp=<r>,<p>,<y> est=0x<hex> imu=0x<hex>
//  bias=<x>,<y>,<z> rest=<0|1> mag=<ok|disturbed|offset|stale|rejected> mag_age=<s> acc=<ok|rejected>\n"
// (one line) with q = q_enu_raw (body -> ENU), rpy = rpy_raw_rad and rpy_comp = rpy_rad in degrees
// (roll, pitch, yaw of the body in NED, as MAVLink's ATTITUDE), bias in deg/s (4 decimals), mag_age
// in s (2 decimals). The earth frames are relative to r.north (see text_metadata_line()).
std::size_t text_line(std::span<char> out, const core::AttitudeReport& r) noexcept;
// The line the text protocol sends before its first text_line(), and again every 10 s and after a
// reopen of the output (encoders.cpp): which north q, rpy and rpy_comp are relative to. "# ahrs text: north=magnetic (...)\n" without a declination,
// "# ahrs text: north=true declination_deg=<d> (...)\n" with one (east positive).
std::size_t text_metadata_line(std::span<char> out, const core::AttitudeReport& r) noexcept;

}  // namespace ahrs::firmware::run
