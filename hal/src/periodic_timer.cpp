#include "ahrs/hal/periodic_timer.hpp"

#include <cstdio>
#include <limits>

namespace ahrs::hal {

namespace {

// A clock whose sleep_until keeps returning before the target is broken; give up instead of spinning.
constexpr int kMaxEarlySleeps = 8;

std::int64_t saturating_add(std::int64_t a, std::int64_t b) noexcept {
  if (b > 0 && a > std::numeric_limits<std::int64_t>::max() - b) return std::numeric_limits<std::int64_t>::max();
  return a + b;
}

}  // namespace

PeriodicTimer::PeriodicTimer(Clock& clock, std::int64_t period_ns, std::int64_t late_tolerance_ns) noexcept
    : clock_(clock),
      period_ns_(period_ns),
      late_tolerance_ns_(late_tolerance_ns >= 0 ? late_tolerance_ns : (period_ns > 0 ? period_ns / 4 : 0)) {}

void PeriodicTimer::start_at(std::int64_t start_ns) noexcept {
  start_ns_ = start_ns;
  next_index_ = 1;
  started_ = true;
  counters_ = PeriodicTimerCounters{};
  error_.clear();
}

Status PeriodicTimer::fail(Status s, const char* detail) noexcept {
  char where[48];
  std::snprintf(where, sizeof where, "(period %lld ns)", static_cast<long long>(period_ns_));
  ++counters_.failures;
  return error_.set(s, "periodic timer", where, 0, detail);
}

Status PeriodicTimer::wait(std::int64_t timeout_ns, DataReadyEvent& ev) noexcept {
  if (period_ns_ <= 0) return fail(Status::InvalidArgument, "the period must be > 0 ns");
  if (timeout_ns < 0) return fail(Status::InvalidArgument, "the timeout must be >= 0 ns");
  if (!started_) start();

  std::int64_t now = clock_.now_ns();
  const std::int64_t wait_end = saturating_add(now, timeout_ns);
  const std::int64_t deadline = next_deadline_ns();

  for (int sleeps = 0; now < deadline; ++sleeps) {
    if (now >= wait_end) {
      ++counters_.timeouts;
      return Status::Timeout;
    }
    if (sleeps == kMaxEarlySleeps) {
      return fail(Status::IoError, "the clock returned from sleep_until before the target time 8 times in a row");
    }
    const std::int64_t target = deadline < wait_end ? deadline : wait_end;
    const Status s = clock_.sleep_until(target);
    if (s != Status::Ok) {
      char detail[64];
      std::snprintf(detail, sizeof detail, "clock sleep_until failed: %.*s",
                    static_cast<int>(to_string(s).size()), to_string(s).data());
      ++counters_.failures;
      char where[48];
      std::snprintf(where, sizeof where, "(period %lld ns)", static_cast<long long>(period_ns_));
      return error_.set(s, "periodic timer", where, 0, detail);
    }
    now = clock_.now_ns();
  }

  // `deadline` has passed. Deliver the newest passed deadline; the ones in between are missed.
  const std::int64_t behind = (now - deadline) / period_ns_;
  const std::int64_t delivered = deadline + behind * period_ns_;
  next_index_ += behind + 1;  // first deadline strictly after `now`

  const std::int64_t lateness = now - delivered;
  ev.timestamp_ns = delivered;
  ev.missed = behind > static_cast<std::int64_t>(std::numeric_limits<std::uint32_t>::max())
                  ? std::numeric_limits<std::uint32_t>::max()
                  : static_cast<std::uint32_t>(behind);
  ev.late = behind > 0 || lateness > late_tolerance_ns_;

  ++counters_.events;
  if (ev.late) ++counters_.late_events;
  counters_.missed_periods += static_cast<std::uint64_t>(behind);
  if (now - deadline > counters_.max_lateness_ns) counters_.max_lateness_ns = now - deadline;
  return Status::Ok;
}

}  // namespace ahrs::hal
