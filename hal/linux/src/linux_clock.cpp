#include "ahrs/hal/linux/linux_clock.hpp"

#include <cerrno>
#include <ctime>

namespace ahrs::hal {

std::int64_t LinuxClock::now_ns() noexcept {
  timespec ts{};
  // CLOCK_MONOTONIC cannot fail with a valid timespec pointer.
  (void)clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + static_cast<std::int64_t>(ts.tv_nsec);
}

Status LinuxClock::sleep_until(std::int64_t t_ns) noexcept {
  if (t_ns <= 0) return Status::Ok;  // before the monotonic epoch: long passed
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(t_ns / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(t_ns % 1'000'000'000);
  int rc;
  // With TIMER_ABSTIME an interrupted sleep restarts towards the same absolute deadline.
  while ((rc = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr)) == EINTR) {
  }
  if (rc != 0) return error_.set(Status::IoError, "clock_nanosleep", "CLOCK_MONOTONIC", rc);
  return Status::Ok;
}

}  // namespace ahrs::hal
