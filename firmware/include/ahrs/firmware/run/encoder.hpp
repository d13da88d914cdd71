// Telemetry protocols of `ahrs run` behind one interface. The loop hands every output slot's
// core::AttitudeReport to each selected encoder; an encoder formats its messages into its own fixed
// buffers and passes each to a MessageOut (the loop, which counts and writes them).
//
// A new protocol is one class implementing Encoder plus one line in kEncoders (encoders.cpp).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>

#include "ahrs/core/attitude_report.hpp"
#include "ahrs/firmware/run/mavlink_params.hpp"
#include "ahrs/hal/byte_sink.hpp"

namespace ahrs::firmware::run {

// Receives encoded messages (one call per message). Must not allocate or block.
class MessageOut {
 public:
  virtual void message(std::span<const std::uint8_t> bytes) noexcept = 0;
  // A message the encoder did not send because one of its values was not finite (no encoder
  // writes a non-finite number). Counted by the loop; default: ignored.
  virtual void suppressed() noexcept {}

 protected:
  ~MessageOut() = default;
};

// What an answering protocol (the MAVLink component) read and answered, for the run summary.
struct ReplyCounters {
  std::uint64_t bytes_read = 0;
  std::uint64_t frames = 0;         // good frames
  std::uint64_t crc_errors = 0;     // frames of a known message with a bad CRC (skipped)
  std::uint64_t unknown = 0;        // frames of a message id not known here (skipped)
  std::uint64_t signed_frames = 0;  // signed frames (the signature not checked: skipped)
  std::uint64_t garbage = 0;        // bytes outside any frame
  std::uint64_t other_target = 0;   // frames for another system or component (ignored)
  std::uint64_t param_values = 0;   // PARAM_VALUE sent
  std::uint64_t param_set_rejected = 0;
  std::uint64_t command_acks = 0;   // COMMAND_ACK sent
  std::uint64_t read_failures = 0;  // the transport's read() failed
};

class Encoder {
 public:
  virtual ~Encoder() = default;
  // One output slot. No heap, no exceptions; decides itself what to send (e.g. nothing but a
  // heartbeat while the estimator initialises).
  virtual void encode(const core::AttitudeReport& r, MessageOut& out) noexcept = 0;
  // The loop opened the output device again (after a failed write, or on SIGHUP): a reader there
  // has not seen what was sent before. Called between slots. No heap; default: nothing.
  virtual void output_reopened() noexcept {}
  // The transport that carries what the peer sends back (a MAVLink ground station's requests), or
  // null. Read by the encoder during encode() (non-blocking, bounded). Default: not read.
  virtual void set_reply_input(hal::ByteSink* /*in*/) noexcept {}
  // What an answering protocol may change in the run (MAVLink PARAM_SET of a live parameter, a gyro
  // calibration), or null. Default: not used.
  virtual void set_host(MavlinkHost* /*host*/) noexcept {}
  // An answering protocol fills `c` and returns true; others: false (the default).
  virtual bool reply_counters(ReplyCounters& /*c*/) const noexcept { return false; }
};

// Start-up settings an encoder may use (from the run config).
struct EncoderSettings {
  std::uint8_t mavlink_sysid = 1;
  std::uint8_t mavlink_compid = 200;
  std::int64_t heartbeat_period_ns = 1'000'000'000;
  bool mavlink_highres_imu = true;
  // The text protocol's metadata line ('# ahrs text: north=...') is sent again every this much
  // sample time after the first slot (and at the first slot after a reopen); 0 = at the start only.
  std::int64_t text_metadata_period_ns = 10'000'000'000;
  // NMEA: $HCXDR (pitch, roll) and $HCROT (rate of turn) besides the heading sentences.
  bool nmea_xdr = false;  // off by default: 60 B and ~600 instructions per sample at 50 Hz
  bool nmea_rot = false;
  // SignalK: the deltas' source.label (at most kSignalkMaxLabel bytes; viewed, not owned: the
  // config it comes from outlives the encoders' construction, which copies it).
  std::string_view signalk_label = "ahrs";
  // MAVLink: the start values of the parameters the component reports (Encoder::set_host says what
  // may change them live).
  MavlinkParamInit mavlink_params{};
};

struct EncoderEntry {
  std::string_view name;  // as in --protocol and [output] protocol
  std::string_view what;  // one line for --help
  std::unique_ptr<Encoder> (*make)(const EncoderSettings&);
};

// Every protocol the program knows, in --protocol order of listing.
[[nodiscard]] std::span<const EncoderEntry> encoder_registry() noexcept;
// "mavlink | nmea | text | signalk" (for messages and --help).
[[nodiscard]] std::string encoder_names();
// The entry called `name`, or nullptr.
[[nodiscard]] const EncoderEntry* find_encoder(std::string_view name) noexcept;

// The most encoders one run may combine (the loop holds them in a fixed array).
inline constexpr std::size_t kMaxEncoders = 8;
// The most outputs one run may have (--output, [[output]]; the loop holds them in a fixed array).
inline constexpr std::size_t kMaxOutputs = 8;

// The encoders of one run, built at start-up (the only allocation) and owned here.
class EncoderSet {
 public:
  // Builds one encoder per name (registry names, e.g. from --protocol). "" or the error text.
  [[nodiscard]] std::string create(std::span<const std::string> names, const EncoderSettings& settings);
  // Adds an encoder of the caller's (a test, a custom protocol). False when the set is full.
  bool add(std::unique_ptr<Encoder> e);
  [[nodiscard]] std::span<Encoder* const> list() const noexcept { return {ptrs_.data(), n_}; }

 private:
  std::array<std::unique_ptr<Encoder>, kMaxEncoders> owned_{};
  std::array<Encoder*, kMaxEncoders> ptrs_{};
  std::size_t n_ = 0;
};

}  // namespace ahrs::firmware::run
