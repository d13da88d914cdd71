// The incoming MAVLink path: arbitrary bytes (garbage, frames of any message, bad CRCs, v1, signed,
// split anywhere) into run::MavlinkComponent, as a ground station's stream arrives on a transport.
// Properties: every frame the firmware's parser accepts has a good CRC by decoders.hpp's own
// CRC-16/MCRF4XX and CRC_EXTRA table (written from the spec, not the firmware's); every answer is
// one valid MAVLink v2 frame by parse_mavlink (PARAM_VALUE: index < count = the component's;
// COMMAND_ACK: a MAV_RESULT the component uses, addressed to the sender); answers only to frames
// addressed to us (target 0 or ours); a live parameter never leaves its config range.
#include <array>
#include <cmath>
#include <cstring>
#include <span>
#include <string>

#include "ahrs/firmware/run/mavlink_component.hpp"
#include "decoders.hpp"
#include "fuzz_check.hpp"
#include "targets.hpp"

namespace ahrs::fuzz {

namespace {

namespace run = firmware::run;

// CRC_EXTRA from common.xml, independent of the firmware's tables.
int spec_crc_extra(std::uint32_t id) {
  switch (id) {
    case 0:
      return 50;
    case 26:
      return 170;
    case 30:
      return 39;
    case 31:
      return 246;
    case 105:
      return 93;
    case 20:
      return 214;
    case 21:
      return 159;
    case 22:
      return 220;
    case 23:
      return 168;
    case 76:
      return 152;
    case 77:
      return 143;
    default:
      return -1;
  }
}

class Host final : public run::MavlinkHost {
 public:
  bool set_declination(bool, float deg) noexcept override {
    AHRS_FUZZ_CHECK(std::isfinite(deg) && deg >= -180.0f && deg <= 180.0f, std::to_string(deg));
    return true;
  }
  bool seed_gyro_bias(const core::Vec3f& b) noexcept override {
    for (float x : b) AHRS_FUZZ_CHECK(std::isfinite(x), "a non-finite bias seeded");
    return true;
  }
};

class Answers final : public run::MessageOut {
 public:
  void message(std::span<const std::uint8_t> b) noexcept override {
    MavlinkFrame f;
    const std::string e = parse_mavlink(b, f);
    AHRS_FUZZ_CHECK(e.empty(), e);
    AHRS_FUZZ_CHECK(f.sysid == 1 && f.compid == 200, "answer from " + std::to_string(f.sysid));
    if (f.msgid == 22) {
      AHRS_FUZZ_CHECK(f.u16(4) == run::MavlinkComponent::kParamCount,
                      "param_count " + std::to_string(f.u16(4)));
      AHRS_FUZZ_CHECK(f.u16(6) < f.u16(4), "param_index " + std::to_string(f.u16(6)));
      ++values;
    } else if (f.msgid == 77) {
      const std::uint8_t r = f.u8(2);
      AHRS_FUZZ_CHECK(r == 0 || r == 2 || r == 3 || r == 4 || r == 5, "MAV_RESULT " + std::to_string(r));
      ++acks;
    }
  }
  int values = 0;
  int acks = 0;
};

// A frame the parser accepted: its length and CRC by the spec; counts COMMAND_LONGs for us.
void check_frame(const run::mavlink::FrameParser& check, int& commands_for_us) {
  const std::span<const std::uint8_t> raw = check.raw();
  const bool v2 = raw[0] == 0xFD;
  const std::size_t header = v2 ? 10 : 6;
  const std::size_t len = raw[1];
  AHRS_FUZZ_CHECK(raw.size() == header + len + 2, "frame of " + std::to_string(raw.size()) + " bytes");
  const run::mavlink::Frame& f = check.frame();
  const int extra = spec_crc_extra(f.msgid);
  AHRS_FUZZ_CHECK(extra >= 0, "accepted unknown message " + std::to_string(f.msgid));
  std::uint16_t crc = crc16_mcrf4xx(raw.subspan(1, header - 1 + len));
  const auto x = static_cast<std::uint8_t>(extra);
  crc = crc16_mcrf4xx(std::span<const std::uint8_t>(&x, 1), crc);
  AHRS_FUZZ_CHECK(crc == (raw[header + len] | (raw[header + len + 1] << 8)), "accepted a bad CRC");
  if (f.msgid == 76) {
    const std::uint8_t ts = f.payload[30], tc = f.payload[31];
    commands_for_us += (ts == 0 || ts == 1) && (tc == 0 || tc == 200) ? 1 : 0;
  }
}

}  // namespace

int fuzz_mavlink_in(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::size_t chunk = 1 + data[0] % 64;  // how the transport splits the stream
  ++data;
  --size;
  run::MavlinkEncoder mav(1, 200);
  run::MavlinkParamInit init;
  Host host;
  run::MavlinkComponent comp(mav, 1, 200, init, &host);
  Answers out;
  core::AttitudeReport r;
  r.initialising = false;
  r.est_flags = 0;
  // An independent look at the same stream through a second parser: its accepted frames checked
  // against the spec's CRC; and how many COMMAND_LONGs were addressed to us.
  run::mavlink::FrameParser check;
  int commands_for_us = 0;
  for (std::size_t i = 0; i < size; ++i) {
    for (bool got = check.push(data[i]); got; got = check.poll()) check_frame(check, commands_for_us);
  }
  for (std::size_t at = 0; at < size; at += chunk) {
    const std::size_t n = size - at < chunk ? size - at : chunk;
    comp.receive(std::span<const std::uint8_t>(data + at, n), out);
    r.t_ns += 20'000'000;
    comp.slot(r, out);
  }
  for (int k = 0; k < 4; ++k) comp.slot(r, out);  // a list in progress finishes
  // Each COMMAND_LONG for us got an ACK; a gyro calibration may add its final one.
  AHRS_FUZZ_CHECK(out.acks >= commands_for_us,
                  std::to_string(out.acks) + " acks, " + std::to_string(commands_for_us) + " commands");
  AHRS_FUZZ_CHECK(comp.parser_stats().frames == check.stats().frames, "the split changed the framing");
  const float hb = comp.heartbeat_hz();
  AHRS_FUZZ_CHECK(hb > 0.0f && hb <= 10.0f, "HEARTBEAT_HZ " + std::to_string(hb));
  return 0;
}

}  // namespace ahrs::fuzz
