// CLOCK_MONOTONIC clock for the board: now_ns() from clock_gettime, sleep_until() with
// clock_nanosleep(TIMER_ABSTIME) (absolute deadlines, so a periodic loop does not drift),
// restarted after EINTR until the target time is reached.
#pragma once

#include <cstdint>

#include "ahrs/hal/clock.hpp"
#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

class LinuxClock final : public Clock {
 public:
  [[nodiscard]] std::int64_t now_ns() noexcept override;
  // Ok once CLOCK_MONOTONIC >= t_ns (at once when t_ns has passed); IoError with last_error()
  // set when clock_nanosleep fails with anything but EINTR.
  [[nodiscard]] Status sleep_until(std::int64_t t_ns) noexcept override;
  [[nodiscard]] const ErrorInfo& last_error() const noexcept { return error_; }

 private:
  ErrorInfo error_{};
};

}  // namespace ahrs::hal
