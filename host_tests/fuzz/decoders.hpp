// Decoders of what `ahrs run` sends, written from the protocol specifications and independent of
// firmware/run/telemetry.cpp: MAVLink v2 frames (own CRC-16/MCRF4XX, CRC_EXTRA table, v2 payload
// truncation), NMEA 0183 sentences (checksum, reserved characters, 82-byte limit, fields) and the
// text line (key=value tokens). Each parse returns "" or why the bytes are not a valid message.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace ahrs::fuzz {

// CRC-16/MCRF4XX bit by bit (reflected polynomial 0x8408, init 0xFFFF, no final xor).
[[nodiscard]] std::uint16_t crc16_mcrf4xx(std::span<const std::uint8_t> bytes, std::uint16_t crc = 0xFFFF) noexcept;

struct MavlinkFrame {
  std::uint8_t len = 0;  // payload length as sent (after truncation)
  std::uint8_t seq = 0;
  std::uint8_t sysid = 0;
  std::uint8_t compid = 0;
  std::uint32_t msgid = 0;
  std::array<std::uint8_t, 255> payload{};  // zero-extended to the message's full length

  [[nodiscard]] std::uint8_t u8(std::size_t off) const noexcept { return payload[off]; }
  [[nodiscard]] std::uint16_t u16(std::size_t off) const noexcept;
  [[nodiscard]] std::uint32_t u32(std::size_t off) const noexcept;
  [[nodiscard]] std::uint64_t u64(std::size_t off) const noexcept;
  [[nodiscard]] std::uint32_t f32_bits(std::size_t off) const noexcept { return u32(off); }
};

// Exactly one unsigned MAVLink v2 frame of a known message (HEARTBEAT, SCALED_IMU, ATTITUDE,
// ATTITUDE_QUATERNION, HIGHRES_IMU, PARAM_VALUE, COMMAND_ACK): STX, length within the message's (extensions
// included), truncated per v2 (no trailing zero byte but the first), CRC with the message's CRC_EXTRA.
[[nodiscard]] std::string parse_mavlink(std::span<const std::uint8_t> bytes, MavlinkFrame& out);

struct NmeaSentence {
  std::string address;              // e.g. "HCHDT"
  std::vector<std::string> fields;  // after the address
};
// One sentence "$ADDR,f1,...*hh\r\n": at most 82 bytes, printable ASCII, no reserved character in
// the fields, two upper-case hex digits equal to the XOR of the bytes between '$' and '*'.
[[nodiscard]] std::string parse_nmea(std::string_view s, NmeaSentence& out);

// One text line "k=v k=v ...\n": single spaces, no empty key or value, one '\n' at the end.
[[nodiscard]] std::string parse_text_line(std::string_view s, std::vector<std::pair<std::string, std::string>>& out);

// A decimal number as the encoders write it: -?[0-9]+(.[0-9]+)? with exactly `decimals` digits
// after the point (decimals < 0: any). False for anything else (nan, inf, exponents, spaces).
[[nodiscard]] bool parse_fixed(std::string_view s, int decimals, double& v);

}  // namespace ahrs::fuzz
