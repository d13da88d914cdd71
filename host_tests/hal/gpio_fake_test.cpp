// GpioDataReady's open() and wait() logic through a fake libgpiod (GpiodApi): the requested
// edge, level and consumer, line range, busy lines, timeouts vs signals vs failures, and the
// queued-edge accounting. Runs the same with or without libgpiod in the build.
#include <gtest/gtest.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <deque>
#include <string>
#include <utility>
#include <vector>

#include "ahrs/hal/linux/gpio_data_ready.hpp"

namespace {

using ahrs::hal::DataReadyEvent;
using ahrs::hal::Edge;
using ahrs::hal::GpioConfig;
using ahrs::hal::GpioDataReady;
using ahrs::hal::GpiodApi;
using ahrs::hal::Status;

struct FakeGpio {
  unsigned lines = 54;
  int open_errno = 0;
  int request_errno = 0;
  std::string opened_path;
  std::string consumer;
  bool rising = false;
  bool active_low = false;
  unsigned line = 999;
  int releases = 0;
  int closes = 0;
  std::int64_t last_timeout_ns = -1;
  std::deque<std::pair<int, int>> waits;             // {rc, errno}
  std::deque<std::vector<std::int64_t>> reads;       // timestamps per read
  int read_errno = 0;
};
FakeGpio g;
int g_chip_object = 0;
int g_line_object = 0;

gpiod_chip* f_open(const char* path) noexcept {
  g.opened_path = path;
  if (g.open_errno != 0) {
    errno = g.open_errno;
    return nullptr;
  }
  return reinterpret_cast<gpiod_chip*>(&g_chip_object);
}
void f_close(gpiod_chip*) noexcept { ++g.closes; }
unsigned f_lines(gpiod_chip*) noexcept { return g.lines; }
gpiod_line* f_get_line(gpiod_chip*, unsigned offset) noexcept {
  g.line = offset;
  return reinterpret_cast<gpiod_line*>(&g_line_object);
}
int f_request(gpiod_line*, const char* consumer, bool rising, bool active_low) noexcept {
  g.consumer = consumer;
  g.rising = rising;
  g.active_low = active_low;
  if (g.request_errno != 0) {
    errno = g.request_errno;
    return -1;
  }
  return 0;
}
void f_release(gpiod_line*) noexcept { ++g.releases; }
int f_wait(gpiod_line*, std::int64_t timeout_ns) noexcept {
  g.last_timeout_ns = timeout_ns;
  if (g.waits.empty()) return 0;
  const auto [rc, e] = g.waits.front();
  g.waits.pop_front();
  errno = e;
  return rc;
}
int f_read(gpiod_line*, std::int64_t* ts, unsigned max) noexcept {
  if (g.read_errno != 0) {
    errno = g.read_errno;
    return -1;
  }
  if (g.reads.empty()) return 0;
  std::vector<std::int64_t> v = g.reads.front();
  g.reads.pop_front();
  unsigned n = 0;
  for (; n < v.size() && n < max; ++n) ts[n] = v[n];
  return static_cast<int>(n);
}

constexpr GpiodApi kFake{f_open, f_close, f_lines, f_get_line, f_request, f_release, f_wait, f_read};

GpioConfig cfg(unsigned line, Edge edge, bool active_low) {
  GpioConfig c;
  c.chip = "/dev/null";  // exists and is a character device; the fake "opens" it
  c.line = line;
  c.edge = edge;
  c.active_low = active_low;
  return c;
}

class GpioFake : public ::testing::Test {
 protected:
  void SetUp() override { g = FakeGpio{}; }
};

TEST_F(GpioFake, OpenRequestsTheConfiguredEdgeLevelAndConsumer) {
  GpioDataReady gpio(&kFake);
  ASSERT_EQ(gpio.open(cfg(17, Edge::Falling, true)), Status::Ok) << gpio.last_error().message;
  EXPECT_TRUE(gpio.is_open());
  EXPECT_EQ(g.opened_path, "/dev/null");
  EXPECT_EQ(g.line, 17U);
  EXPECT_EQ(g.consumer, "ahrs");
  EXPECT_FALSE(g.rising);
  EXPECT_TRUE(g.active_low);
  ASSERT_EQ(gpio.open(cfg(4, Edge::Rising, false)), Status::Ok);
  EXPECT_TRUE(g.rising);
  EXPECT_FALSE(g.active_low);
  EXPECT_EQ(g.releases, 1) << "re-opening releases the previous line";
  gpio.close();
  EXPECT_FALSE(gpio.is_open());
  EXPECT_EQ(g.releases, 2);
  EXPECT_EQ(g.closes, 2);
}

TEST_F(GpioFake, LineOutOfRangeIsInvalidArgument) {
  GpioDataReady gpio(&kFake);
  EXPECT_EQ(gpio.open(cfg(54, Edge::Rising, false)), Status::InvalidArgument);
  EXPECT_FALSE(gpio.is_open());
  const std::string msg = gpio.last_error().message;
  EXPECT_NE(msg.find("line 54"), std::string::npos) << msg;
  EXPECT_NE(msg.find("54 lines"), std::string::npos) << msg;
  EXPECT_EQ(g.closes, 1);
}

TEST_F(GpioFake, BusyLineFailsWithTheErrno) {
  g.request_errno = EBUSY;
  GpioDataReady gpio(&kFake);
  EXPECT_EQ(gpio.open(cfg(17, Edge::Rising, false)), Status::IoError);
  EXPECT_FALSE(gpio.is_open());
  const std::string msg = gpio.last_error().message;
  EXPECT_NE(msg.find("line 17"), std::string::npos) << msg;
  EXPECT_NE(msg.find("/dev/null"), std::string::npos) << msg;
  EXPECT_NE(msg.find(std::strerror(EBUSY)), std::string::npos) << msg;
  EXPECT_EQ(g.releases, 0) << "a line that was never requested is not released";
  EXPECT_EQ(g.closes, 1);
}

TEST_F(GpioFake, ChipThatIsNotAGpiochipIsWrongDevice) {
  g.open_errno = ENOTTY;
  GpioDataReady gpio(&kFake);
  EXPECT_EQ(gpio.open(cfg(0, Edge::Rising, false)), Status::WrongDevice);
  g.open_errno = EACCES;
  EXPECT_EQ(gpio.open(cfg(0, Edge::Rising, false)), Status::PermissionDenied);
  EXPECT_NE(std::string(gpio.last_error().message).find(std::strerror(EACCES)), std::string::npos);
}

TEST_F(GpioFake, TimeoutSignalAndFailureAreThreeDifferentThings) {
  GpioDataReady gpio(&kFake);
  ASSERT_EQ(gpio.open(cfg(17, Edge::Rising, false)), Status::Ok);
  DataReadyEvent ev;
  ev.timestamp_ns = -1;
  g.waits = {{0, 0}, {-1, EINTR}, {-1, EBADF}};
  EXPECT_EQ(gpio.wait(5'000'000, ev), Status::Timeout);
  EXPECT_EQ(g.last_timeout_ns, 5'000'000);
  EXPECT_EQ(gpio.wait(5'000'000, ev), Status::NoData);
  const Status s = gpio.wait(5'000'000, ev);
  EXPECT_NE(s, Status::Ok);
  EXPECT_FALSE(ahrs::hal::is_transient(s));
  EXPECT_NE(std::string(gpio.last_error().message).find(std::strerror(EBADF)), std::string::npos)
      << gpio.last_error().message;
  EXPECT_EQ(ev.timestamp_ns, -1) << "no event filled without an edge";
  EXPECT_EQ(gpio.counters().timeouts, 1U);
  EXPECT_EQ(gpio.counters().events, 0U);
  EXPECT_EQ(gpio.wait(-1, ev), Status::InvalidArgument);
}

TEST_F(GpioFake, QueuedEdgesDeliverTheNewestAndCountTheRestAsMissed) {
  GpioDataReady gpio(&kFake);
  ASSERT_EQ(gpio.open(cfg(17, Edge::Rising, false)), Status::Ok);
  DataReadyEvent ev;
  g.waits = {{1, 0}, {1, 0}};
  g.reads = {{1'000'000, 3'500'000, 6'000'000}, {8'500'000}};
  ASSERT_EQ(gpio.wait(10'000'000, ev), Status::Ok);
  EXPECT_EQ(ev.timestamp_ns, 6'000'000) << "the kernel timestamp of the newest edge";
  EXPECT_EQ(ev.missed, 2U);
  EXPECT_FALSE(ev.late);
  ASSERT_EQ(gpio.wait(10'000'000, ev), Status::Ok);
  EXPECT_EQ(ev.timestamp_ns, 8'500'000);
  EXPECT_EQ(ev.missed, 0U);
  EXPECT_EQ(gpio.counters().events, 2U);
  EXPECT_EQ(gpio.counters().missed_edges, 2U);
}

TEST_F(GpioFake, ReadFailureAfterAnEdgeIsAFailure) {
  GpioDataReady gpio(&kFake);
  ASSERT_EQ(gpio.open(cfg(17, Edge::Rising, false)), Status::Ok);
  DataReadyEvent ev;
  g.waits = {{1, 0}, {1, 0}};
  g.read_errno = EIO;
  const Status s = gpio.wait(1'000'000, ev);
  EXPECT_NE(s, Status::Ok);
  EXPECT_FALSE(ahrs::hal::is_transient(s));
  EXPECT_NE(std::string(gpio.last_error().message).find("read line event"), std::string::npos);
  g.read_errno = EAGAIN;  // the edge was consumed elsewhere: nothing to deliver, not a failure
  EXPECT_EQ(gpio.wait(1'000'000, ev), Status::NoData);
}

TEST(GpioSystem, AvailabilityMatchesTheBuild) {
  EXPECT_EQ(ahrs::hal::system_gpiod_api() != nullptr, GpioDataReady::kAvailable);
}

}  // namespace
