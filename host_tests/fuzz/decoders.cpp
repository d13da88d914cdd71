#include "decoders.hpp"

#include <charconv>
#include <cstdio>
#include <cstring>

namespace ahrs::fuzz {

std::uint16_t crc16_mcrf4xx(std::span<const std::uint8_t> bytes, std::uint16_t crc) noexcept {
  for (std::uint8_t b : bytes) {
    crc = static_cast<std::uint16_t>(crc ^ b);
    for (int i = 0; i < 8; ++i)
      crc = (crc & 1u) != 0 ? static_cast<std::uint16_t>((crc >> 1) ^ 0x8408u) : static_cast<std::uint16_t>(crc >> 1);
  }
  return crc;
}

std::uint16_t MavlinkFrame::u16(std::size_t off) const noexcept {
  return static_cast<std::uint16_t>(payload[off] | (payload[off + 1] << 8));
}
std::uint32_t MavlinkFrame::u32(std::size_t off) const noexcept {
  std::uint32_t v = 0;
  for (std::size_t i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(payload[off + i]) << (8 * i);
  return v;
}
std::uint64_t MavlinkFrame::u64(std::size_t off) const noexcept {
  std::uint64_t v = 0;
  for (std::size_t i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(payload[off + i]) << (8 * i);
  return v;
}

namespace {

struct KnownMessage {
  std::uint32_t id;
  std::uint8_t crc_extra;
  std::uint8_t max_len;  // with extensions
};
// MAVLink common.xml: HEARTBEAT, SCALED_IMU, ATTITUDE, ATTITUDE_QUATERNION (+ repr_offset_q),
// HIGHRES_IMU (+ id), and the component's answers PARAM_VALUE, COMMAND_ACK (+ progress,
// result_param2, target_system, target_component).
constexpr KnownMessage kKnown[] = {{0, 50, 9},    {26, 170, 24}, {30, 39, 28}, {31, 246, 48},
                                   {105, 93, 63}, {22, 220, 25}, {77, 143, 10}};

std::string hex(unsigned v) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%X", v);
  return b;
}

}  // namespace

std::string parse_mavlink(std::span<const std::uint8_t> b, MavlinkFrame& out) {
  constexpr std::size_t kHeader = 10;
  if (b.size() < kHeader + 1 + 2) return "shorter than a MAVLink v2 frame: " + std::to_string(b.size()) + " bytes";
  if (b[0] != 0xFD) return "STX " + hex(b[0]) + ", expected 0xFD";
  const std::size_t len = b[1];
  if (b.size() != kHeader + len + 2)
    return "length byte " + std::to_string(len) + " but " + std::to_string(b.size()) + " bytes";
  if (b[2] != 0) return "incompat_flags " + hex(b[2]) + " (unsigned frames only)";
  out.len = static_cast<std::uint8_t>(len);
  out.seq = b[4];
  out.sysid = b[5];
  out.compid = b[6];
  out.msgid = static_cast<std::uint32_t>(b[7] | (b[8] << 8) | (b[9] << 16));
  const KnownMessage* m = nullptr;
  for (const KnownMessage& k : kKnown)
    if (k.id == out.msgid) m = &k;
  if (m == nullptr) return "unknown message id " + std::to_string(out.msgid);
  if (len < 1 || len > m->max_len)
    return "payload length " + std::to_string(len) + " not in [1, " + std::to_string(m->max_len) + "]";
  if (len > 1 && b[kHeader + len - 1] == 0) return "payload not truncated (trailing zero byte)";
  std::uint16_t crc = crc16_mcrf4xx(b.subspan(1, kHeader - 1 + len));
  crc = crc16_mcrf4xx(std::span<const std::uint8_t>(&m->crc_extra, 1), crc);
  const auto got = static_cast<std::uint16_t>(b[kHeader + len] | (b[kHeader + len + 1] << 8));
  if (got != crc) return "CRC " + hex(got) + ", expected " + hex(crc);
  out.payload.fill(0);
  std::memcpy(out.payload.data(), b.data() + kHeader, len);
  return {};
}

std::string parse_nmea(std::string_view s, NmeaSentence& out) {
  if (s.size() > 82) return "longer than 82 bytes: " + std::to_string(s.size());
  if (s.size() < 9 || s[0] != '$') return "does not start with '$'";
  if (s.substr(s.size() - 2) != "\r\n") return "does not end with CR LF";
  const std::size_t star = s.size() - 5;
  if (s[star] != '*') return "no '*' before the checksum";
  const std::string_view body = s.substr(1, star - 1);
  std::uint8_t x = 0;
  for (char c : body) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u > 0x7E) return "byte " + hex(u) + " is not printable ASCII";
    if (std::strchr("$*!\\^~", c) != nullptr) return std::string("reserved character '") + c + "' in the body";
    x = static_cast<std::uint8_t>(x ^ u);
  }
  const char* digits = "0123456789ABCDEF";
  if (s[star + 1] != digits[x >> 4] || s[star + 2] != digits[x & 0xF])
    return "checksum " + std::string(s.substr(star + 1, 2)) + ", expected " + digits[x >> 4] + digits[x & 0xF];
  out.address.clear();
  out.fields.clear();
  std::size_t start = 0;
  bool first = true;
  for (std::size_t i = 0; i <= body.size(); ++i) {
    if (i == body.size() || body[i] == ',') {
      const std::string f(body.substr(start, i - start));
      if (first) out.address = f;
      else out.fields.push_back(f);
      first = false;
      start = i + 1;
    }
  }
  if (out.address.size() < 2) return "address field '" + out.address + "' too short";
  return {};
}

std::string parse_text_line(std::string_view s, std::vector<std::pair<std::string, std::string>>& out) {
  out.clear();
  if (s.empty() || s.back() != '\n') return "does not end with '\\n'";
  const std::string_view body = s.substr(0, s.size() - 1);
  if (body.find('\n') != std::string_view::npos) return "more than one line";
  std::size_t start = 0;
  while (start <= body.size()) {
    std::size_t sp = body.find(' ', start);
    if (sp == std::string_view::npos) sp = body.size();
    const std::string_view tok = body.substr(start, sp - start);
    const std::size_t eq = tok.find('=');
    if (tok.empty()) return "empty token at byte " + std::to_string(start) + " (double or trailing space)";
    if (eq == std::string_view::npos || eq == 0 || eq + 1 == tok.size())
      return "token '" + std::string(tok) + "' is not key=value";
    out.emplace_back(std::string(tok.substr(0, eq)), std::string(tok.substr(eq + 1)));
    start = sp + 1;
  }
  return {};
}

bool parse_fixed(std::string_view s, int decimals, double& v) {
  std::size_t i = 0;
  if (i < s.size() && s[i] == '-') ++i;
  const std::size_t int_start = i;
  while (i < s.size() && s[i] >= '0' && s[i] <= '9') ++i;
  if (i == int_start) return false;
  int frac = 0;
  if (i < s.size() && s[i] == '.') {
    ++i;
    while (i < s.size() && s[i] >= '0' && s[i] <= '9') ++i, ++frac;
    if (frac == 0) return false;
  }
  if (i != s.size() || (decimals >= 0 && frac != decimals)) return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return r.ec == std::errc{} && r.ptr == s.data() + s.size();
}

}  // namespace ahrs::fuzz
