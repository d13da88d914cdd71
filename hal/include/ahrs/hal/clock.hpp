// A monotonic clock. Linux: CLOCK_MONOTONIC; tests and replays: a virtual clock.
#pragma once

#include <cstdint>

#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

class Clock {
 public:
  virtual ~Clock() = default;
  // Monotonic time in nanoseconds (arbitrary epoch).
  [[nodiscard]] virtual std::int64_t now_ns() noexcept = 0;
  // Sleeps until the absolute monotonic time `t_ns` (returns at once if it has passed).
  [[nodiscard]] virtual Status sleep_until(std::int64_t t_ns) noexcept = 0;
};

// A clock that only moves when told to: sleep_until() jumps to the target time.
// Used by replays (as fast as possible) and by tests of timing logic.
class VirtualClock final : public Clock {
 public:
  explicit VirtualClock(std::int64_t start_ns = 0) noexcept : now_(start_ns) {}
  std::int64_t now_ns() noexcept override { return now_; }
  Status sleep_until(std::int64_t t_ns) noexcept override {
    if (t_ns > now_) now_ = t_ns;
    return Status::Ok;
  }
  void advance(std::int64_t dt_ns) noexcept { now_ += dt_ns; }
  void set(std::int64_t t_ns) noexcept { now_ = t_ns; }

 private:
  std::int64_t now_;
};

}  // namespace ahrs::hal
