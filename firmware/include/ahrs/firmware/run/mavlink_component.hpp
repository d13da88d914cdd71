// The MAVLink component that answers (issue #21 item 2): reads what a ground station sends on the
// output's transport (hal::ByteSink::read, bounded per slot, never blocking), frames it with
// mavlink::FrameParser (the CRC of telemetry.cpp), and answers
//   PARAM_REQUEST_LIST  -> PARAM_VALUE for every parameter (kParamCount, param_index 0..count-1),
//   PARAM_REQUEST_READ  -> PARAM_VALUE of the one asked for (by name, or by index when index >= 0),
//   PARAM_SET           -> PARAM_VALUE with the value now in force (unchanged when refused: out of
//                          the config's range, read-only, or a live change the host refused; live:
//                          DECLINATION, DECL_ENABLE, HEARTBEAT_HZ, HIGHRES_IMU),
//   COMMAND_LONG        -> COMMAND_ACK always: MAV_CMD_REQUEST_MESSAGE for HEARTBEAT, ATTITUDE,
//                          ATTITUDE_QUATERNION, HIGHRES_IMU (sent at the next slot), DENIED for any
//                          other message; MAV_CMD_PREFLIGHT_CALIBRATION gyro = a rest-bias capture
//                          (IN_PROGRESS at once, then ACCEPTED with the bias seeded, or FAILED when
//                          the sensor moved or the attitude was not valid); UNSUPPORTED otherwise.
// Messages addressed to another system or component are ignored (target 0 = broadcast is ours).
// Fixed storage, no heap, no exceptions after construction.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "ahrs/core/attitude_report.hpp"
#include "ahrs/firmware/run/encoder.hpp"
#include "ahrs/firmware/run/mavlink_params.hpp"
#include "ahrs/firmware/run/telemetry.hpp"
#include "ahrs/hal/byte_sink.hpp"

namespace ahrs::firmware::run {

namespace mavlink {
// Messages read and answered (common.xml): id, CRC_EXTRA, payload length without extensions.
inline constexpr MessageInfo kParamRequestRead{20, 214, 20};
inline constexpr MessageInfo kParamRequestList{21, 159, 2};
inline constexpr MessageInfo kParamValue{22, 220, 25};
inline constexpr MessageInfo kParamSet{23, 168, 23};
inline constexpr MessageInfo kCommandLong{76, 152, 33};
inline constexpr MessageInfo kCommandAck{77, 143, 10};  // with its extensions (progress, ..., target)

inline constexpr std::uint16_t kCmdPreflightCalibration = 241;
inline constexpr std::uint16_t kCmdRequestMessage = 512;
inline constexpr std::uint8_t kResultAccepted = 0;
inline constexpr std::uint8_t kResultDenied = 2;
inline constexpr std::uint8_t kResultUnsupported = 3;
inline constexpr std::uint8_t kResultFailed = 4;
inline constexpr std::uint8_t kResultInProgress = 5;
inline constexpr std::uint8_t kParamTypeReal32 = 9;
inline constexpr std::size_t kParamIdLen = 16;

// The CRC_EXTRA of a message id this program knows (sent or read), or -1.
[[nodiscard]] int crc_extra_of(std::uint32_t msgid) noexcept;

// One received frame (v1 or v2; v2 payloads zero-extended to 255 bytes as the spec says).
struct Frame {
  std::uint8_t version = 2;
  std::uint8_t len = 0;
  std::uint8_t seq = 0;
  std::uint8_t sysid = 0;
  std::uint8_t compid = 0;
  std::uint32_t msgid = 0;
  std::array<std::uint8_t, kMaxPayload> payload{};
};

struct ParserStats {
  std::uint64_t frames = 0;         // complete frames with a good CRC
  std::uint64_t crc_errors = 0;     // complete frames of a known message with a bad CRC
  std::uint64_t unknown = 0;        // frames of a message id we do not know (CRC not checkable): skipped
  std::uint64_t signed_frames = 0;  // v2 frames with a signature (not verified here): skipped
  std::uint64_t garbage = 0;        // bytes outside any frame
};

// Byte-at-a-time MAVLink v1/v2 framing with resynchronisation: after a bad frame the search for the
// next start byte begins at the byte after the bad frame's start, so a frame hidden in garbage is found.
class FrameParser {
 public:
  // Feeds one byte; true when a good frame is complete (then frame() and raw() hold it until the
  // next push() or poll()). Bytes buffered after it (found while resynchronising) may hold more
  // frames: call poll() until it returns false before the next push().
  bool push(std::uint8_t b) noexcept;
  bool poll() noexcept;
  [[nodiscard]] const Frame& frame() const noexcept { return frame_; }
  // The bytes of that frame as received (STX to CRC), valid until the next push().
  [[nodiscard]] std::span<const std::uint8_t> raw() const noexcept { return {buf_.data(), raw_len_}; }
  [[nodiscard]] const ParserStats& stats() const noexcept { return stats_; }

 private:
  enum class Outcome : std::uint8_t { Good, Bad, Skipped };
  Outcome complete() noexcept;
  void resync() noexcept;
  void discard(std::size_t k) noexcept;
  bool scan() noexcept;
  std::array<std::uint8_t, kMaxFrame + 13> buf_{};  // + a v2 signature
  std::size_t n_ = 0;
  std::size_t need_ = 0;  // whole frame length once the header is in
  std::size_t raw_len_ = 0;
  std::size_t consumed_ = 0;  // the length of the frame returned last, still at the buffer's start
  Frame frame_{};
  ParserStats stats_{};
};
}  // namespace mavlink

struct ComponentStats {
  std::uint64_t bytes_read = 0;
  std::uint64_t other_target = 0;  // addressed to another system/component: ignored
  std::uint64_t param_values = 0;  // PARAM_VALUE sent
  std::uint64_t param_set_rejected = 0;
  std::uint64_t command_acks = 0;
  std::uint64_t read_failures = 0;
};

class MavlinkComponent {
 public:
  static constexpr std::size_t kReadPerSlot = 512;           // bytes read from the transport per slot
  static constexpr std::size_t kParamsPerSlot = 8;           // PARAM_VALUEs of a list sent per slot
  static constexpr std::int64_t kCaptureNs = 2'000'000'000;  // rest-bias capture length (sample time)
  static constexpr float kCaptureRestRads = 0.035f;          // |rate - first rate| above this: moved

  enum Index : std::uint8_t {
    kDeclination,
    kDeclEnable,
    kOutRate,
    kSampleRate,
    kHeartbeat,
    kHighresImu,
    kCalEnable,
    kBiasLearn,
    kEstKind,
    kEkfSigmaG,
    kEkfCMag,
    kRobTauAcc,
    kRobTauMag,
    kRobLead,
    kParamCount
  };
  struct Param {
    std::string_view name;  // <= 16 chars
    float value;
    std::uint8_t type;  // MAV_PARAM_TYPE (REAL32 for every one; flags are 0 or 1)
    bool writable;      // PARAM_SET may change it (live; DECLINATION, DECL_ENABLE need a host)
  };

  MavlinkComponent(MavlinkEncoder& mav, std::uint8_t sysid, std::uint8_t compid, const MavlinkParamInit& init,
                   MavlinkHost* host) noexcept;
  void set_input(hal::ByteSink* in) noexcept { in_ = in; }
  // What DECLINATION / DECL_ENABLE and the gyro calibration change (null: they are refused).
  void set_host(MavlinkHost* host) noexcept { host_ = host; }
  // Once per output slot: reads what arrived (at most kReadPerSlot bytes), answers it, sends what
  // is pending (a parameter list in progress, a requested message), advances a bias capture.
  void slot(const core::AttitudeReport& r, MessageOut& out) noexcept;
  // Feeds received bytes directly (tests, fuzzing; slot() calls it with what it read).
  void receive(std::span<const std::uint8_t> bytes, MessageOut& out) noexcept;

  [[nodiscard]] std::span<const Param> params() const noexcept { return params_; }
  [[nodiscard]] float heartbeat_hz() const noexcept { return params_[kHeartbeat].value; }
  [[nodiscard]] bool highres_imu() const noexcept { return params_[kHighresImu].value != 0.0f; }
  // Message ids asked for since the last call (bit 0 HEARTBEAT, 1 ATTITUDE, 2 ATTITUDE_QUATERNION,
  // 3 HIGHRES_IMU), cleared by the call.
  std::uint8_t take_requested() noexcept {
    const std::uint8_t r = requested_;
    requested_ = 0;
    return r;
  }
  [[nodiscard]] const mavlink::ParserStats& parser_stats() const noexcept { return parser_.stats(); }
  [[nodiscard]] const ComponentStats& stats() const noexcept { return stats_; }

 private:
  void handle(const mavlink::Frame& f, MessageOut& out) noexcept;
  [[nodiscard]] bool for_us(std::uint8_t target_system, std::uint8_t target_component) noexcept;
  void param_request_read(const mavlink::Frame& f, MessageOut& out) noexcept;
  void param_set(const mavlink::Frame& f, MessageOut& out) noexcept;
  void command_long(const mavlink::Frame& f, MessageOut& out) noexcept;
  [[nodiscard]] std::uint8_t request_message(float id) noexcept;
  [[nodiscard]] bool apply(std::size_t index, float v) noexcept;
  void send_param(std::size_t index, MessageOut& out) noexcept;
  void ack(std::uint16_t command, std::uint8_t result, const mavlink::Frame& to, MessageOut& out) noexcept;
  void capture_step(const core::AttitudeReport& r, MessageOut& out) noexcept;
  [[nodiscard]] int find(std::span<const std::uint8_t> id16) const noexcept;

  MavlinkEncoder& mav_;
  std::uint8_t sysid_;
  std::uint8_t compid_;
  MavlinkHost* host_;
  hal::ByteSink* in_ = nullptr;
  std::array<Param, kParamCount> params_;
  mavlink::FrameParser parser_{};
  std::size_t list_next_ = kParamCount;  // next PARAM_VALUE of a list in progress (kParamCount: none)
  std::uint8_t requested_ = 0;
  // rest-bias capture
  bool capturing_ = false;
  bool capture_started_ = false;
  std::int64_t capture_t0_ = 0;
  std::uint8_t capture_sys_ = 0;
  std::uint8_t capture_comp_ = 0;
  core::Vec3f capture_first_{};
  std::array<double, 3> capture_sum_{};
  std::uint32_t capture_n_ = 0;
  std::array<std::uint8_t, kReadPerSlot> rx_{};
  std::array<std::uint8_t, mavlink::kMaxFrame> tx_{};
  ComponentStats stats_{};
};

}  // namespace ahrs::firmware::run
