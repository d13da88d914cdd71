// LinuxClock: monotonic, absolute sleeps that survive signals; PeriodicTimer on the real clock
// keeps its exact schedule (properties only: no assertion on how long anything took).
#include "ahrs/hal/linux/linux_clock.hpp"

#include <gtest/gtest.h>

#include <csignal>
#include <cstdint>
#include <cstring>

#include <sys/time.h>

#include "ahrs/hal/periodic_timer.hpp"

namespace {

using ahrs::hal::LinuxClock;
using ahrs::hal::Status;

volatile std::sig_atomic_t g_signals = 0;
void on_alarm(int) { g_signals = g_signals + 1; }

TEST(LinuxClock, IsMonotonic) {
  LinuxClock clock;
  std::int64_t prev = clock.now_ns();
  EXPECT_GT(prev, 0);
  for (int i = 0; i < 10000; ++i) {
    const std::int64_t t = clock.now_ns();
    ASSERT_GE(t, prev);
    prev = t;
  }
}

TEST(LinuxClock, SleepUntilReachesTheTargetAndPastTargetsReturnAtOnce) {
  LinuxClock clock;
  const std::int64_t t0 = clock.now_ns();
  ASSERT_EQ(clock.sleep_until(t0 - 1'000'000'000), Status::Ok);
  ASSERT_EQ(clock.sleep_until(0), Status::Ok);
  ASSERT_EQ(clock.sleep_until(-5), Status::Ok);
  const std::int64_t target = clock.now_ns() + 2'000'000;
  ASSERT_EQ(clock.sleep_until(target), Status::Ok);
  EXPECT_GE(clock.now_ns(), target);
}

TEST(LinuxClock, SignalsDoNotCutASleepShort) {
  struct sigaction sa {};
  sa.sa_handler = on_alarm;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: clock_nanosleep returns EINTR on each signal
  struct sigaction old {};
  ASSERT_EQ(sigaction(SIGALRM, &sa, &old), 0);
  itimerval it{};
  it.it_interval.tv_usec = 2000;
  it.it_value.tv_usec = 2000;
  g_signals = 0;
  ASSERT_EQ(setitimer(ITIMER_REAL, &it, nullptr), 0);
  LinuxClock clock;
  const std::int64_t target = clock.now_ns() + 60'000'000;
  const Status s = clock.sleep_until(target);
  const std::int64_t after = clock.now_ns();
  itimerval off{};
  setitimer(ITIMER_REAL, &off, nullptr);
  sigaction(SIGALRM, &old, nullptr);
  EXPECT_EQ(s, Status::Ok) << clock.last_error().message;
  EXPECT_GE(after, target);
  EXPECT_GT(g_signals, 0) << "the test must actually interrupt the sleep";
}

TEST(LinuxClock, PeriodicTimerKeepsItsScheduleOnTheRealClock) {
  LinuxClock clock;
  const std::int64_t period = 1'000'000;
  ahrs::hal::PeriodicTimer timer(clock, period);
  timer.start();
  const std::int64_t start = timer.next_deadline_ns() - period;
  ahrs::hal::DataReadyEvent ev;
  std::int64_t last_index = 0;
  for (int i = 0; i < 20; ++i) {
    ASSERT_EQ(timer.wait(1'000'000'000, ev), Status::Ok) << timer.last_error().message;
    const std::int64_t since = ev.timestamp_ns - start;
    ASSERT_EQ(since % period, 0) << "timestamps are exact deadlines";
    const std::int64_t index = since / period;
    ASSERT_EQ(index, last_index + 1 + static_cast<std::int64_t>(ev.missed)) << "every deadline accounted for";
    last_index = index;
    ASSERT_GE(clock.now_ns(), ev.timestamp_ns);
  }
  EXPECT_EQ(static_cast<std::int64_t>(timer.counters().events + timer.counters().missed_periods), last_index);
}

}  // namespace
