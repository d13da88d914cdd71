// PeriodicTimer driven by fake clocks: absolute deadlines, late / missed accounting, timeouts,
// no spinning after an overrun, failures kept apart from "no event yet".
#include "ahrs/hal/periodic_timer.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"

#include <cstdint>
#include <deque>
#include <string>
#include <vector>

namespace {

using ahrs::hal::Clock;
using ahrs::hal::DataReadyEvent;
using ahrs::hal::PeriodicTimer;
using ahrs::hal::Status;
using ahrs::hal::VirtualClock;

// A clock whose sleeps end `oversleep_ns` (or the next scripted amount) after their target,
// and which records every sleep target.
class ScriptedClock final : public Clock {
 public:
  explicit ScriptedClock(std::int64_t start = 0) : now(start) {}
  std::int64_t now_ns() noexcept override { return now; }
  Status sleep_until(std::int64_t t) noexcept override {
    targets.push_back(t);
    if (fail_sleeps) return Status::IoError;
    if (frozen) return Status::Ok;  // returns without time moving: a broken clock
    std::int64_t extra = oversleep_ns;
    if (!script.empty()) {
      extra = script.front();
      script.pop_front();
    }
    if (t > now) now = t + extra;
    return Status::Ok;
  }
  std::int64_t now;
  std::int64_t oversleep_ns = 0;
  std::deque<std::int64_t> script;
  std::vector<std::int64_t> targets;
  bool fail_sleeps = false;
  bool frozen = false;
};

constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kForever = INT64_C(1) << 62;

TEST(PeriodicTimer, DeadlinesAreAbsoluteAndDoNotDriftUnderJitter) {
  ScriptedClock clock(5 * kMs);
  const std::int64_t period = 2'500'000;  // 400 Hz
  PeriodicTimer timer(clock, period);
  // Each sleep ends 0.1..0.2 periods late (scheduling jitter): never late enough to miss one.
  for (int k = 0; k < 1000; ++k) clock.script.push_back((k % 3 == 0) ? period / 10 : period / 5);
  DataReadyEvent ev;
  for (std::int64_t k = 1; k <= 1000; ++k) {
    ASSERT_EQ(timer.wait(kForever, ev), Status::Ok) << "event " << k;
    EXPECT_EQ(ev.timestamp_ns, 5 * kMs + k * period) << "event " << k;
    EXPECT_EQ(clock.targets.back(), 5 * kMs + k * period) << "sleep target of event " << k;
    EXPECT_EQ(ev.missed, 0U);
    EXPECT_FALSE(ev.late) << "0.2 periods after the deadline is within the default tolerance (period/4)";
  }
  EXPECT_EQ(clock.targets.size(), 1000U);
  EXPECT_EQ(timer.counters().events, 1000U);
  EXPECT_EQ(timer.counters().late_events, 0U);
  EXPECT_EQ(timer.counters().missed_periods, 0U);
  EXPECT_EQ(timer.counters().max_lateness_ns, period / 5);
}

TEST(PeriodicTimer, VirtualClockLongRunHasNoDriftWithAnOddPeriod) {
  VirtualClock clock(123);
  const std::int64_t period = 3'333'333;  // 300.00003 Hz: an accumulating step would drift
  PeriodicTimer timer(clock, period);
  DataReadyEvent ev;
  const std::int64_t n = 200'000;
  for (std::int64_t k = 1; k <= n; ++k) {
    ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
    ASSERT_EQ(ev.timestamp_ns, 123 + k * period);
    ASSERT_FALSE(ev.late);
  }
  EXPECT_EQ(clock.now_ns(), 123 + n * period);
  EXPECT_EQ(timer.next_deadline_ns(), 123 + (n + 1) * period);
}

TEST(PeriodicTimer, LateWakeupBeyondToleranceIsFlaggedLateButNotMissed) {
  ScriptedClock clock(0);
  PeriodicTimer timer(clock, 10 * kMs);  // tolerance 2.5 ms
  clock.script = {3 * kMs, 2 * kMs};
  DataReadyEvent ev;
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  EXPECT_EQ(ev.timestamp_ns, 10 * kMs);
  EXPECT_TRUE(ev.late);
  EXPECT_EQ(ev.missed, 0U);
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  EXPECT_EQ(ev.timestamp_ns, 20 * kMs);
  EXPECT_FALSE(ev.late);
  EXPECT_EQ(timer.counters().late_events, 1U);
  EXPECT_EQ(timer.counters().max_lateness_ns, 3 * kMs);
}

TEST(PeriodicTimer, ToleranceIsConfigurable) {
  ScriptedClock clock(0);
  PeriodicTimer timer(clock, 10 * kMs, 0);
  clock.oversleep_ns = 1;
  DataReadyEvent ev;
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  EXPECT_TRUE(ev.late) << "1 ns after the deadline with a zero tolerance";
  EXPECT_EQ(timer.late_tolerance_ns(), 0);
  PeriodicTimer dflt(clock, 10 * kMs);
  EXPECT_EQ(dflt.late_tolerance_ns(), 10 * kMs / 4);
}

TEST(PeriodicTimer, OverrunCountsMissedPeriodsAndResynchronisesWithoutSpinning) {
  ScriptedClock clock(0);
  const std::int64_t p = 10 * kMs;
  PeriodicTimer timer(clock, p);
  DataReadyEvent ev;
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  ASSERT_EQ(ev.timestamp_ns, p);
  // The caller's processing takes 3.5 periods: deadlines 2p, 3p and 4p pass meanwhile.
  clock.now += 35 * kMs;  // now = 4.5 p
  const std::size_t sleeps_before = clock.targets.size();
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  EXPECT_EQ(clock.targets.size(), sleeps_before) << "nothing to sleep for: a deadline has passed";
  EXPECT_EQ(ev.timestamp_ns, 4 * p) << "the newest passed deadline";
  EXPECT_EQ(ev.missed, 2U) << "deadlines 2p and 3p were skipped";
  EXPECT_TRUE(ev.late);
  EXPECT_EQ(timer.next_deadline_ns(), 5 * p) << "the first deadline still in the future";
  // The next wait sleeps to 5p: no burst of stale events.
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  EXPECT_EQ(clock.targets.back(), 5 * p);
  EXPECT_EQ(ev.timestamp_ns, 5 * p);
  EXPECT_EQ(ev.missed, 0U);
  EXPECT_FALSE(ev.late);
  EXPECT_EQ(timer.counters().events, 3U);
  EXPECT_EQ(timer.counters().missed_periods, 2U);
  EXPECT_EQ(timer.counters().late_events, 1U);
  EXPECT_EQ(timer.counters().max_lateness_ns, 25 * kMs) << "4.5p - 2p";
}

TEST(PeriodicTimer, LateSleepReturnCountsMissedPeriods) {
  ScriptedClock clock(0);
  const std::int64_t p = 4 * kMs;
  PeriodicTimer timer(clock, p);
  clock.script = {0, 9 * kMs, 0};  // the second sleep oversleeps by 2.25 periods
  DataReadyEvent ev;
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);  // target 2p, woke at 2p + 9 ms = 4.25 p
  EXPECT_EQ(ev.timestamp_ns, 4 * p);
  EXPECT_EQ(ev.missed, 2U);
  EXPECT_TRUE(ev.late);
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  EXPECT_EQ(ev.timestamp_ns, 5 * p);
  // Every deadline is accounted for exactly once: delivered or missed.
  EXPECT_EQ(timer.counters().events + timer.counters().missed_periods, 5U);
}

TEST(PeriodicTimer, HugeStallIsOneEventNotABacklog) {
  VirtualClock clock(0);
  const std::int64_t p = kMs;
  PeriodicTimer timer(clock, p);
  DataReadyEvent ev;
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  clock.advance(10'000 * p + p / 2);  // ten seconds frozen
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  EXPECT_EQ(ev.missed, 9'999U);
  EXPECT_EQ(ev.timestamp_ns, 10'001 * p);
  ASSERT_EQ(timer.wait(0, ev), Status::Timeout) << "no stale deadline is left to deliver";
  EXPECT_EQ(timer.counters().missed_periods, 9'999U);
}

TEST(PeriodicTimer, ExactlyOnTheDeadlineIsNotLate) {
  VirtualClock clock(0);
  PeriodicTimer timer(clock, 10 * kMs, 0);
  timer.start();
  clock.set(10 * kMs);
  DataReadyEvent ev;
  ASSERT_EQ(timer.wait(0, ev), Status::Ok);
  EXPECT_EQ(ev.timestamp_ns, 10 * kMs);
  EXPECT_FALSE(ev.late);
  EXPECT_EQ(ev.missed, 0U);
}

TEST(PeriodicTimer, TimeoutBeforeTheDeadlineIsHonouredAndKeepsTheDeadline) {
  ScriptedClock clock(0);
  PeriodicTimer timer(clock, 10 * kMs);
  timer.start();
  DataReadyEvent ev;
  ev.timestamp_ns = -7;
  EXPECT_EQ(timer.wait(3 * kMs, ev), Status::Timeout);
  EXPECT_EQ(ev.timestamp_ns, -7) << "no event filled on a timeout";
  ASSERT_EQ(clock.targets.size(), 1U);
  EXPECT_EQ(clock.targets[0], 3 * kMs) << "slept until the end of the timeout, not to the deadline";
  EXPECT_EQ(clock.now, 3 * kMs);
  EXPECT_EQ(timer.wait(3 * kMs, ev), Status::Timeout);
  EXPECT_EQ(clock.now, 6 * kMs);
  ASSERT_EQ(timer.wait(4 * kMs, ev), Status::Ok) << "the deadline at 10 ms is within 6 + 4 ms";
  EXPECT_EQ(ev.timestamp_ns, 10 * kMs);
  EXPECT_EQ(timer.counters().timeouts, 2U);
  EXPECT_EQ(timer.counters().events, 1U);
  EXPECT_EQ(timer.counters().failures, 0U);
}

TEST(PeriodicTimer, ZeroTimeoutPollsWithoutSleeping) {
  ScriptedClock clock(0);
  PeriodicTimer timer(clock, 10 * kMs);
  timer.start();
  DataReadyEvent ev;
  EXPECT_EQ(timer.wait(0, ev), Status::Timeout);
  EXPECT_TRUE(clock.targets.empty());
  clock.now = 12 * kMs;
  EXPECT_EQ(timer.wait(0, ev), Status::Ok);
  EXPECT_EQ(ev.timestamp_ns, 10 * kMs);
  EXPECT_TRUE(clock.targets.empty());
}

TEST(PeriodicTimer, FirstWaitStartsTheScheduleAtTheCurrentTime) {
  VirtualClock clock(777);
  PeriodicTimer timer(clock, 1000);
  EXPECT_FALSE(timer.started());
  DataReadyEvent ev;
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  EXPECT_TRUE(timer.started());
  EXPECT_EQ(ev.timestamp_ns, 1777);
  timer.start_at(5000);
  ASSERT_EQ(timer.wait(kForever, ev), Status::Ok);
  EXPECT_EQ(ev.timestamp_ns, 6000);
  EXPECT_EQ(timer.counters().events, 1U) << "start_at resets the counters";
}

TEST(PeriodicTimer, InvalidPeriodAndTimeoutAreFailuresNotTimeouts) {
  VirtualClock clock(0);
  PeriodicTimer zero(clock, 0);
  DataReadyEvent ev;
  EXPECT_EQ(zero.wait(kMs, ev), Status::InvalidArgument);
  EXPECT_NE(std::string(zero.last_error().message).find("period"), std::string::npos) << zero.last_error().message;
  PeriodicTimer neg(clock, -5);
  EXPECT_EQ(neg.wait(kMs, ev), Status::InvalidArgument);
  PeriodicTimer ok(clock, kMs);
  EXPECT_EQ(ok.wait(-1, ev), Status::InvalidArgument);
  EXPECT_NE(std::string(ok.last_error().message).find("timeout"), std::string::npos) << ok.last_error().message;
  EXPECT_EQ(ok.counters().failures, 1U);
  EXPECT_EQ(ok.counters().timeouts, 0U);
}

TEST(PeriodicTimer, ClockFailureIsReportedAsTheClocksStatus) {
  ScriptedClock clock(0);
  clock.fail_sleeps = true;
  PeriodicTimer timer(clock, kMs);
  DataReadyEvent ev;
  EXPECT_EQ(timer.wait(kForever, ev), Status::IoError);
  EXPECT_NE(std::string(timer.last_error().message).find("sleep_until"), std::string::npos)
      << timer.last_error().message;
  EXPECT_EQ(timer.counters().events, 0U);
}

TEST(PeriodicTimer, ClockThatNeverAdvancesEndsInAFailureInsteadOfSpinning) {
  ScriptedClock clock(0);
  clock.frozen = true;
  PeriodicTimer timer(clock, kMs);
  DataReadyEvent ev;
  EXPECT_EQ(timer.wait(kForever, ev), Status::IoError);
  EXPECT_LE(clock.targets.size(), 8U);
  EXPECT_NE(std::string(timer.last_error().message).find("before the target"), std::string::npos)
      << timer.last_error().message;
}

TEST(PeriodicTimer, HasNoHeapInWait) {
  VirtualClock clock(0);
  PeriodicTimer timer(clock, kMs);
  DataReadyEvent ev;
  std::uint64_t sum = 0;
  int failures = 0;
  const ahrs::test::HeapGuard guard;
  for (int k = 0; k < 100; ++k) {
    if (timer.wait(kForever, ev) != Status::Ok) ++failures;
    sum += static_cast<std::uint64_t>(ev.timestamp_ns);
  }
  const std::size_t allocations = guard.allocations();
  EXPECT_EQ(allocations, 0U);
  EXPECT_EQ(failures, 0);
  EXPECT_EQ(sum, static_cast<std::uint64_t>(kMs) * 5050U);
}

}  // namespace
