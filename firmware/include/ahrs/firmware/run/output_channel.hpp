// One more telemetry output of the loop (--output / [[output]] beyond the first; docs/outputs.md):
// its own encoders, its own sink, its own rate. Real-time always: never waited for; what its sink does
// not take is counted as dropped; a sink that failed (a TCP client whose server went away) is
// reopened with back-off on the loop clock. No heap, no exceptions after set().
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <span>

#include "ahrs/core/attitude_report.hpp"
#include "ahrs/firmware/run/encoder.hpp"
#include "ahrs/hal/byte_sink.hpp"

namespace ahrs::firmware::run {

// The counters of one output (the summary and the live view show them).
struct OutputCounters {
  std::uint64_t slots = 0;            // output slots of this output
  std::uint64_t messages = 0;         // messages encoded
  std::uint64_t suppressed = 0;       // not sent: a non-finite value
  std::uint64_t bytes = 0;            // bytes taken (a socket: summed over its receivers)
  std::uint64_t dropped = 0;          // bytes not taken (full, refused, down; a socket: per receiver)
  std::uint32_t clients = 0;          // receivers now (a device or file: 1 while open)
  std::uint64_t clients_seen = 0;     // receivers ever
  std::uint64_t clients_dropped = 0;  // slow TCP clients closed
  std::uint64_t received = 0;         // bytes read from the receivers
  std::uint64_t write_failures = 0;
  std::uint64_t reopens = 0;  // successful reopen after a failure
};

// The counters of a sink: its fanout() when it has one (sockets), else what write() reported.
void merge_sink_counters(const hal::ByteSink* sink, OutputCounters& c) noexcept;

class OutputChannel final : private MessageOut {
 public:
  static constexpr std::size_t kLabelBytes = 96;
  OutputChannel() noexcept = default;
  // The encoders (they must outlive the run), the sink, the slot period, the label used in messages
  // ("output 2 (mavlink@udp:127.0.0.1:14550)"), the back-off of reopen(), the report stream (null:
  // nothing said).
  void set(std::span<Encoder* const> encoders, hal::ByteSink* sink, std::int64_t period_ns, const char* label,
           std::int64_t backoff_min_ns, std::int64_t backoff_max_ns, std::FILE* report) noexcept;
  // The first sample's time: the first slot.
  void start(std::int64_t t_ns) noexcept { next_ns_ = t_ns; }
  // True when sample time t_ns reached this output's next slot (the schedule then moves on:
  // absolute, no drift, no burst after a gap).
  [[nodiscard]] bool due(std::int64_t t_ns) noexcept {
    if (t_ns < next_ns_) return false;
    next_ns_ += ((t_ns - next_ns_) / period_ns_ + 1) * period_ns_;
    return true;
  }
  void emit(const core::AttitudeReport& r) noexcept;
  // A failed sink is reopened at most every back-off (loop clock now_ns); cheap while it works.
  void service(std::int64_t now_ns) noexcept;
  [[nodiscard]] bool down() const noexcept { return down_; }
  [[nodiscard]] OutputCounters counters() const noexcept;
  [[nodiscard]] const char* first_error() const noexcept { return error_; }
  [[nodiscard]] const char* label() const noexcept { return label_; }

 private:
  void message(std::span<const std::uint8_t> bytes) noexcept override;
  void suppressed() noexcept override { ++c_.suppressed; }
  void failed() noexcept;

  std::array<Encoder*, kMaxEncoders> encoders_{};
  std::size_t n_encoders_ = 0;
  hal::ByteSink* sink_ = nullptr;
  std::int64_t period_ns_ = 20'000'000;
  std::int64_t next_ns_ = 0;
  std::int64_t backoff_min_ns_ = 100'000'000;
  std::int64_t backoff_max_ns_ = 2'000'000'000;
  std::int64_t backoff_ns_ = 100'000'000;
  std::int64_t reopen_at_ns_ = 0;
  bool down_ = false;
  bool reopen_pending_ = false;  // down since the last service(): the back-off starts there
  std::FILE* report_ = nullptr;
  OutputCounters c_{};
  std::uint64_t down_dropped_ = 0;  // bytes of messages made while the sink was down
  std::uint64_t seen_ = 0;          // fanout()->clients_seen at the last slot
  char label_[kLabelBytes] = {};
  char error_[160] = {};
};

}  // namespace ahrs::firmware::run
