// Telemetry encoders for `ahrs run`: MAVLink v2, NMEA 0183 and a text line, each writing into a
// caller-owned fixed buffer (no heap, no exceptions). See README "Telemetry".
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

namespace ahrs::firmware::run {

using Vec3f = std::array<float, 3>;
using Quatf = std::array<float, 4>;  // Hamilton, scalar first {w, x, y, z}
using Mat3f = std::array<std::array<float, 3>, 3>;

// ---- frames ---------------------------------------------------------------------------------
// Attitude of the vehicle body (x forward, y right, z down) in NED, as MAVLink and NMEA want it,
// from the estimator's sensor -> ENU quaternion and the mount rotation (v_body = mount * v_sensor).
struct BodyAttitude {
  Quatf q_ned{1.0f, 0.0f, 0.0f, 0.0f};  // body -> NED, w >= 0
  float roll_rad = 0.0f;                 // ZYX Euler of q_ned: right wing down positive
  float pitch_rad = 0.0f;                // nose up positive
  float yaw_rad = 0.0f;                  // (-pi, pi], clockwise from north seen from above
  Vec3f rate_rads{};                     // body-frame angular rate (mount * gyro)
};

[[nodiscard]] Quatf quat_from_matrix(const Mat3f& r) noexcept;
[[nodiscard]] Mat3f matrix_from_quat(const Quatf& q) noexcept;
// ZYX Euler angles (roll, pitch, yaw) [deg] -> quaternion (frame -> nav of that convention).
[[nodiscard]] Quatf quat_from_euler_deg(const Vec3f& rpy_deg) noexcept;
[[nodiscard]] BodyAttitude body_attitude(const Quatf& q_sensor_enu, const Mat3f& mount,
                                         const Vec3f& gyr_sensor_rads) noexcept;
// Heading in [0, 360) degrees from a yaw in radians.
[[nodiscard]] float heading_deg(float yaw_rad) noexcept;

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

struct ImuReport {
  std::uint64_t time_us = 0;
  Vec3f acc_ms2{};   // body frame
  Vec3f gyr_rads{};  // body frame
  Vec3f mag_uT{};    // body frame
  float temp_degC = 0.0f;
};

class MavlinkEncoder {
 public:
  MavlinkEncoder(std::uint8_t sysid = 1, std::uint8_t compid = 200) noexcept
      : sysid_(sysid), compid_(compid) {}
  void set_ids(std::uint8_t sysid, std::uint8_t compid) noexcept {
    sysid_ = sysid;
    compid_ = compid;
  }
  // Each returns the frame length written into `out` (0 if `out` is smaller than kMaxFrame).
  std::size_t heartbeat(std::span<std::uint8_t> out, bool healthy) noexcept;
  std::size_t attitude(std::span<std::uint8_t> out, std::uint32_t time_boot_ms,
                       const BodyAttitude& a) noexcept;
  std::size_t attitude_quaternion(std::span<std::uint8_t> out, std::uint32_t time_boot_ms,
                                  const BodyAttitude& a) noexcept;
  std::size_t highres_imu(std::span<std::uint8_t> out, const ImuReport& imu) noexcept;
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
// "$HCHDT,<heading>,T*hh\r\n"; returns the length (0 if it does not fit).
std::size_t nmea_hchdt(std::span<char> out, float heading_deg) noexcept;
// "$PTNTHTM,<heading>,N,<pitch>,N,<roll>,N,<dip>,<mag_len>*hh\r\n" (TNT Revolution compass
// sentence; gpsd reports it as ATT). Angles in degrees, mag_len in uT.
std::size_t nmea_ptnthtm(std::span<char> out, float heading_deg, float pitch_deg, float roll_deg,
                         float dip_deg, float mag_len_uT) noexcept;

// ---- text line ------------------------------------------------------------------------------
struct TextRecord {
  double t_s = 0.0;
  Quatf q_enu{};     // sensor -> ENU
  Vec3f euler_deg{};       // raw EKF roll, pitch, yaw (estimator nav frame)
  Vec3f euler_comp_deg{};  // compensated
  std::uint32_t est_flags = 0;
  std::uint32_t sample_flags = 0;
  Vec3f gyro_bias_rads{};  // the estimator's gyro bias
  float mag_age_s = 0.0f;  // since the last accepted magnetometer update
};
inline constexpr std::size_t kTextMaxLine = 320;
// "t=<s> q=<w>,<x>,<y>,<z> rpy=<r>,<p>,<y> rpy_comp=<r>,<p>,<y> est=0x<hex> imu=0x<hex>
//  bias=<x>,<y>,<z> rest=<0|1> mag=<ok|disturbed|offset|stale|rejected> mag_age=<s> acc=<ok|rejected>\n"
// (one line; bias in deg/s, 4 decimals; mag_age in s, 2 decimals)
std::size_t text_line(std::span<char> out, const TextRecord& r) noexcept;

}  // namespace ahrs::firmware::run
