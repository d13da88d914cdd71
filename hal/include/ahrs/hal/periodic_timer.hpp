// A periodic data-ready source driven by any hal::Clock: the fallback when no interrupt line
// is wired (LinuxClock), and the pacing of replays and tests (VirtualClock, scripted clocks).
//
// Deadlines are absolute: deadline k = start + k * period (k = 1, 2, ...), computed from the
// index, never by adding the period to the previous wake-up time, so the schedule cannot drift
// however late individual wake-ups are.
//
// wait(timeout_ns, ev):
//  * Ok: a deadline has passed; ev.timestamp_ns is that deadline (the scheduled time, not the
//    wake-up time). If the caller comes back so late that later deadlines have passed too, the
//    event is the newest passed deadline, ev.missed counts the deadlines skipped since the
//    previous event and ev.late is set; the next deadline is the first one still in the future
//    (an overrun never makes the caller spin through a backlog of stale deadlines).
//  * Timeout: the next deadline lies beyond now + timeout_ns; the timer slept until the end of
//    the timeout and keeps the same deadline for the next call. Not an error.
//  * a failure status (InvalidArgument for a non-positive period or a negative timeout,
//    the clock's own failure from sleep_until, IoError when the clock does not advance):
//    last_error() says what happened.
// Lateness: an event is `late` when it is delivered more than late_tolerance_ns after its
// deadline (default period / 4), or when periods were missed.
#pragma once

#include <cstdint>

#include "ahrs/hal/clock.hpp"
#include "ahrs/hal/data_ready.hpp"
#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

struct PeriodicTimerCounters {
  std::uint64_t events = 0;          // Ok returns of wait()
  std::uint64_t late_events = 0;     // events delivered with late = true
  std::uint64_t missed_periods = 0;  // sum of DataReadyEvent::missed
  std::uint64_t timeouts = 0;        // Timeout returns of wait()
  std::uint64_t failures = 0;        // other non-Ok returns
  std::int64_t max_lateness_ns = 0;  // largest (wake-up time - deadline) seen on an event
};

class PeriodicTimer final : public DataReady {
 public:
  // period_ns must be > 0 (checked: wait() returns InvalidArgument otherwise).
  // late_tolerance_ns < 0 selects the default, period_ns / 4.
  PeriodicTimer(Clock& clock, std::int64_t period_ns, std::int64_t late_tolerance_ns = -1) noexcept;

  // Starts the schedule at `start_ns`: the first deadline is start_ns + period. Without a call,
  // the first wait() starts it at the clock's current time. Resets the counters.
  void start_at(std::int64_t start_ns) noexcept;
  void start() noexcept { start_at(clock_.now_ns()); }
  [[nodiscard]] bool started() const noexcept { return started_; }

  [[nodiscard]] Status wait(std::int64_t timeout_ns, DataReadyEvent& ev) noexcept override;
  [[nodiscard]] const ErrorInfo& last_error() const noexcept override { return error_; }

  [[nodiscard]] std::int64_t period_ns() const noexcept { return period_ns_; }
  [[nodiscard]] std::int64_t late_tolerance_ns() const noexcept { return late_tolerance_ns_; }
  // The deadline the next event will carry (start + index * period).
  [[nodiscard]] std::int64_t next_deadline_ns() const noexcept { return start_ns_ + next_index_ * period_ns_; }
  [[nodiscard]] const PeriodicTimerCounters& counters() const noexcept { return counters_; }

 private:
  Status fail(Status s, const char* detail) noexcept;

  Clock& clock_;
  std::int64_t period_ns_;
  std::int64_t late_tolerance_ns_;
  std::int64_t start_ns_ = 0;
  std::int64_t next_index_ = 1;  // index k of the next deadline start + k * period
  bool started_ = false;
  PeriodicTimerCounters counters_{};
  ErrorInfo error_{};
};

}  // namespace ahrs::hal
