// The live view (issue #13): the loop's seqlock slot (whole frames for any number of concurrent
// readers, a writer that never waits and never allocates), the loop publishing into it, the HTTP
// server (page, three.js, /events for many clients; refused paths and absurd requests), the
// --web address, and a stalled browser that must not delay the loop.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/devices.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/run/pipeline.hpp"
#include "ahrs/firmware/run/report_slot.hpp"
#include "ahrs/firmware/run/web_server.hpp"
#include "test_support.hpp"

using namespace ahrs;
using namespace ahrs::firmware::run;

namespace {

// A frame whose every counter and time is k (a torn copy would mix two values of k).
LiveFrame frame_of(std::uint64_t k) {
  LiveFrame f;
  f.report.t_ns = static_cast<std::int64_t>(k);
  f.report.heading_deg = static_cast<float>(k % 360);
  f.samples = f.missed_events = f.late_events = f.gaps = f.read_failures = f.mag_used = f.mag_rejected = f.outputs =
      f.bytes_dropped = k;
  f.span_ns = static_cast<std::int64_t>(k);
  f.bus_errors = f.drdy_missed_driver = f.resets = f.mag_overflows = static_cast<std::uint32_t>(k);
  return f;
}
bool whole(const LiveFrame& f) {
  const std::uint64_t k = f.samples;
  return f.report.t_ns == static_cast<std::int64_t>(k) && f.missed_events == k && f.late_events == k && f.gaps == k &&
         f.read_failures == k && f.mag_used == k && f.mag_rejected == k && f.outputs == k && f.bytes_dropped == k &&
         f.span_ns == static_cast<std::int64_t>(k) && f.bus_errors == static_cast<std::uint32_t>(k) &&
         f.mag_overflows == static_cast<std::uint32_t>(k) && f.report.heading_deg == static_cast<float>(k % 360);
}

}  // namespace

TEST(ReportSlot, NothingToReadBeforeTheFirstWrite) {
  ReportSlot slot;
  LiveFrame f;
  std::uint32_t seq = 99;
  EXPECT_FALSE(slot.read(f, seq));
  EXPECT_EQ(slot.writes(), 0u);
}

TEST(ReportSlot, ReadGivesTheLastWriteWithASequenceThatGrowsByTwo) {
  ReportSlot slot;
  LiveFrame f;
  std::uint32_t seq = 0;
  slot.write(frame_of(7));
  ASSERT_TRUE(slot.read(f, seq));
  EXPECT_TRUE(whole(f));
  EXPECT_EQ(f.samples, 7u);
  EXPECT_EQ(seq, 2u);
  slot.write(frame_of(8));
  slot.write(frame_of(9));
  ASSERT_TRUE(slot.read(f, seq));
  EXPECT_EQ(f.samples, 9u);
  EXPECT_EQ(seq, 6u);
  EXPECT_EQ(slot.writes(), 3u);
}

TEST(ReportSlot, WritesAllocateNothing) {
  ReportSlot slot;
  LiveFrame f = frame_of(1);
  test::HeapGuard guard;
  for (std::uint64_t k = 0; k < 100000; ++k) {
    f.samples = k;
    slot.write(f);
  }
  EXPECT_EQ(guard.allocations(), 0u);
}

// One writer as fast as it can, three readers at once: every frame read is whole (never a mix of
// two writes) and the readers never go back in time. Runs in the ASan+UBSan build too.
TEST(ReportSlot, ConcurrentReadersGetWholeFramesInOrder) {
#ifdef AHRS_TEST_UNDER_EMULATOR
  GTEST_SKIP() << "qemu-user hangs in pthread_create on this kernel (docs/known-limits.md)";
#endif
  ReportSlot slot;
  constexpr std::uint64_t kWrites = 300000;
  std::atomic<bool> done{false};
  std::atomic<std::uint64_t> torn{0}, backwards{0}, reads{0}, failed{0};
  auto reader = [&] {
    LiveFrame f;
    std::uint32_t seq = 0, last_seq = 0;
    std::uint64_t last = 0;
    while (!done.load(std::memory_order_relaxed)) {
      if (!slot.read(f, seq)) {
        ++failed;
        continue;
      }
      ++reads;
      if (!whole(f)) ++torn;
      if (f.samples < last || seq < last_seq) ++backwards;
      last = f.samples;
      last_seq = seq;
    }
  };
  std::vector<std::thread> readers;
  for (int i = 0; i < 3; ++i) readers.emplace_back(reader);
  for (std::uint64_t k = 1; k <= kWrites; ++k) slot.write(frame_of(k));
  // let the readers see the last frame too
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  done = true;
  for (auto& t : readers) t.join();
  EXPECT_EQ(torn.load(), 0u);
  EXPECT_EQ(backwards.load(), 0u);
  EXPECT_GT(reads.load(), 100u);
  LiveFrame f;
  std::uint32_t seq = 0;
  ASSERT_TRUE(slot.read(f, seq));
  EXPECT_EQ(f.samples, kWrites);
  EXPECT_EQ(seq, 2 * kWrites);
}

// ---- the loop publishing ----------------------------------------------------------------------

namespace {
struct SimRun {
  RunConfig cfg;
  DeviceStack dev;
  std::unique_ptr<core::AnyEstimator> est;
  std::unique_ptr<RunLoop> loop;
  explicit SimRun(double duration_s, double output_rate_hz = 50.0) {
    EXPECT_EQ(parse_device("sim-spi:synthetic", cfg.device), "");
    cfg.duration_s = duration_s;
    cfg.output_rate_hz = output_rate_hz;
    EXPECT_EQ(open_device(cfg, dev), "");
    est = std::make_unique<core::AnyEstimator>(cfg.estimator);
    loop = std::make_unique<RunLoop>(loop_options(cfg, dev), *dev.loop_clock, *dev.drdy, *dev.imu, *est);
  }
};
}  // namespace

TEST(LiveView, TheLoopPublishesAt50HzOfSampleTimeWithoutHeap) {
  SimRun run(60.0, 10.0);  // telemetry at 10 Hz: the live view keeps its own 50 Hz
  ReportSlot slot;
  run.loop->set_report_slot(&slot);
  LoopSignals sig;
  {
    test::HeapGuard guard;
    run.loop->run(sig);
    EXPECT_EQ(guard.allocations(), 0u) << "heap allocations inside RunLoop::run() with the live view's slot";
  }
  const LoopStats& s = run.loop->stats();
  EXPECT_EQ(s.samples, 12001u);
  EXPECT_EQ(s.outputs, 601u);
  EXPECT_EQ(slot.writes(), 3001u) << "every 20 ms of sample time, from the first sample";
  LiveFrame f;
  std::uint32_t seq = 0;
  ASSERT_TRUE(slot.read(f, seq));
  EXPECT_EQ(f.samples, s.samples);
  EXPECT_EQ(f.report.t_ns, 60'000'000'000);
  EXPECT_EQ(f.span_ns, 60'000'000'000);
  EXPECT_FALSE(f.report.initialising);
  EXPECT_EQ(f.outputs, s.outputs);
  EXPECT_EQ(f.missed_events, 0u);
  // the magnetometer counts split the steps: fresh and used, rejected or disturbed, stale
  const std::uint64_t stale = s.est_flag_counts[3];
  EXPECT_EQ(f.mag_used + f.mag_rejected + stale, s.samples);
  EXPECT_GT(f.mag_used, s.samples / 2);
}

TEST(LiveView, ThePublishedReportIsTheTelemetrysWhenBothFallOnASample) {
  SimRun run(5.0, 50.0);
  ReportSlot slot;
  run.loop->set_report_slot(&slot);
  LoopSignals sig;
  run.loop->run(sig);
  LiveFrame f;
  std::uint32_t seq = 0;
  ASSERT_TRUE(slot.read(f, seq));
  const core::AttitudeReport& r = run.loop->last_report();
  EXPECT_EQ(f.report.t_ns, r.t_ns);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(f.report.rpy_rad[i], r.rpy_rad[i]);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_EQ(f.report.q_ned[i], r.q_ned[i]);
}

TEST(LiveView, PublishingDoesNotChangeWhatTheLoopComputes) {
  SimRun a(20.0), b(20.0);
  ReportSlot slot;
  b.loop->set_report_slot(&slot);
  LoopSignals sig;
  a.loop->run(sig);
  b.loop->run(sig);
  EXPECT_EQ(a.loop->stats().samples, b.loop->stats().samples);
  EXPECT_EQ(a.loop->stats().outputs, b.loop->stats().outputs);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_EQ(a.loop->last_output().q[i], b.loop->last_output().q[i]);
}

// ---- the --web address ------------------------------------------------------------------------

TEST(WebAddress, LiteralAddressesAndPortsAreAccepted) {
  ListenAddress a;
  EXPECT_EQ(parse_listen_address("127.0.0.1:8080", a), "");
  EXPECT_EQ(a.host, "127.0.0.1");
  EXPECT_EQ(a.port, 8080);
  EXPECT_EQ(parse_listen_address("localhost:0", a), "");
  EXPECT_EQ(a.host, "127.0.0.1");
  EXPECT_EQ(a.port, 0);
  EXPECT_EQ(parse_listen_address("0.0.0.0:65535", a), "");
  EXPECT_EQ(parse_listen_address("[::1]:8080", a), "");
  EXPECT_EQ(a.host, "::1");
}

TEST(WebAddress, BadAddressesAndPortsSayWhatIsExpected) {
  ListenAddress a;
  for (const char* bad : {"8080", ":8080", "127.0.0.1:", "127.0.0.1:65536", "127.0.0.1:-1", "127.0.0.1:80x",
                          "127.0.0.1:0080000", "256.0.0.1:80", "1.2.3:80", "board.local:80", "[::g]:80", "[]:80"}) {
    const std::string e = parse_listen_address(bad, a);
    EXPECT_NE(e, "") << bad;
    EXPECT_NE(e.find(bad), std::string::npos) << e;
  }
  EXPECT_NE(parse_listen_address("127.0.0.1:65536", a).find("[0, 65535]"), std::string::npos);
  EXPECT_NE(parse_listen_address("board.local:80", a).find("not an IPv4 address"), std::string::npos);
}

TEST(WebAddress, TheConfigKeyIsCheckedWithItsLocation) {
  RunConfig cfg;
  EXPECT_EQ(load_config_string("[output]\nweb = \"127.0.0.1:8080\"\nweb_root = \"/tmp\"\n", "t.toml", cfg), "");
  ASSERT_TRUE(cfg.web.has_value());
  EXPECT_EQ(cfg.web->port, 8080);
  EXPECT_EQ(cfg.web_root, "/tmp");
  RunConfig bad;
  const std::string e = load_config_string("[output]\nweb = \"127.0.0.1:99999\"\n", "t.toml", bad);
  EXPECT_EQ(e.rfind("t.toml:2:7: output.web: ", 0), 0u) << e;
  EXPECT_FALSE(bad.web.has_value());
  EXPECT_NE(load_config_string("[output]\nweb = 8080\n", "t.toml", bad).find("expected a string"), std::string::npos);
}

TEST(WebAddress, AWebViewIsAnOutputForARealDevice) {
  RunConfig cfg;
  ASSERT_EQ(parse_device("spi:/dev/spidev0.0", cfg.device), "");
  cfg.protocols.names.clear();
  EXPECT_NE(validate(cfg), "");
  cfg.web = ListenAddress{"127.0.0.1", 8080};
  EXPECT_EQ(validate(cfg), "");
}

// ---- the server -----------------------------------------------------------------------------------

namespace {

int connect_to(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  timeval tv{5, 0};  // a guard against a hang, not a measurement
  (void)::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

void send_all(int fd, const std::string& s) {
  std::size_t off = 0;
  while (off < s.size()) {
    const ssize_t n = ::send(fd, s.data() + off, s.size() - off, MSG_NOSIGNAL);
    if (n <= 0) return;
    off += static_cast<std::size_t>(n);
  }
}

// Sends `request` as it is and reads the whole answer (the server closes: Connection: close).
std::string http_exchange(int port, const std::string& request) {
  const int fd = connect_to(port);
  if (fd < 0) return "connect failed";
  send_all(fd, request);
  std::string out;
  char buf[65536];
  ssize_t n;
  while ((n = ::recv(fd, buf, sizeof buf, 0)) > 0) out.append(buf, static_cast<std::size_t>(n));
  ::close(fd);
  return out;
}
std::string get(int port, const std::string& target, const std::string& extra = "") {
  return http_exchange(port, "GET " + target + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n" + extra + "\r\n");
}
int status_of(const std::string& response) {
  if (response.rfind("HTTP/1.1 ", 0) != 0) return 0;
  return std::atoi(response.c_str() + 9);
}
std::string body_of(const std::string& response) {
  const auto p = response.find("\r\n\r\n");
  return p == std::string::npos ? std::string() : response.substr(p + 4);
}

// A running server over a slot that holds one frame, with the source tree's page.
struct Served {
  ReportSlot slot;
  WebServer server;
  int port = -1;
  explicit Served(WebOptions opt = {}) {
    std::string err;
    opt.host = "127.0.0.1";
    opt.port = 0;
    if (opt.root.empty()) opt.root = find_web_root(test::source_dir() + "/firmware/web", err);
    slot.write(frame_of(3));
    const std::string e = server.start(opt, slot);
    EXPECT_EQ(e, "");
    port = server.port();
  }
};

#define SKIP_WITHOUT_WEB()                                                                   \
  do {                                                                                       \
    if (!web_available()) GTEST_SKIP() << "built without cpp-httplib (libcpp-httplib-dev)"; \
  } while (0)
#ifdef AHRS_TEST_UNDER_EMULATOR
#define SKIP_SERVER_TEST() \
  GTEST_SKIP() << "qemu-user hangs in pthread_create on this kernel (docs/known-limits.md)"
#else
#define SKIP_SERVER_TEST() SKIP_WITHOUT_WEB()
#endif

}  // namespace

TEST(WebServer, ServesThePageThreeJsTheRunInfoAndAFrame) {
  SKIP_SERVER_TEST();
  WebOptions opt;
  opt.info_json = "{\"device\":\"test\"}";
  Served s(opt);
  const std::string page = get(s.port, "/");
  EXPECT_EQ(status_of(page), 200);
  EXPECT_NE(page.find("text/html"), std::string::npos);
  EXPECT_NE(body_of(page).find("three/three.min.js"), std::string::npos);
  EXPECT_EQ(status_of(get(s.port, "/app.js")), 200);
  EXPECT_EQ(status_of(get(s.port, "/style.css")), 200);
  const std::string three = get(s.port, "/three/three.min.js");
  EXPECT_EQ(status_of(three), 200);
  EXPECT_GT(body_of(three).size(), 100000u);
  EXPECT_EQ(body_of(get(s.port, "/api/info")), "{\"device\":\"test\"}");
  const std::string frame = body_of(get(s.port, "/api/frame"));
  EXPECT_NE(frame.find("\"samples\":3,"), std::string::npos) << frame;
  EXPECT_EQ(status_of(get(s.port, "/nothing-here.js")), 404);
}

TEST(WebServer, RefusesPathsOutsideItsFolders) {
  SKIP_SERVER_TEST();
  // a folder with a symbolic link that leads out of it
  const std::string root = ::testing::TempDir() + "/ahrs_web_root";
  (void)std::system(("rm -rf '" + root + "' && mkdir -p '" + root + "'").c_str());
  std::ofstream(root + "/index.html") << "<html></html>";
  ASSERT_EQ(::symlink("/etc/passwd", (root + "/leak.txt").c_str()), 0);
  WebOptions opt;
  opt.root = root;
  Served s(opt);
  EXPECT_EQ(status_of(get(s.port, "/index.html")), 200);
  for (const char* t : {"/../../../../etc/passwd", "/%2e%2e/%2e%2e/%2e%2e/etc/passwd", "/%2E%2E/%2E%2E/etc/passwd",
                        "/three/../../../../etc/passwd", "/three/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
                        "/.%2e/.%2e/etc/passwd", "/./index.html"}) {
    const std::string r = get(s.port, t);
    EXPECT_EQ(status_of(r), 403) << t;
    EXPECT_EQ(r.find("root:"), std::string::npos) << t;
  }
  for (const char* t : {"/leak.txt", "/%00", "/index.html%00.js", "/a%2fb", "/..%2f..%2fetc%2fpasswd", "/three/"}) {
    const std::string r = get(s.port, t);
    EXPECT_NE(status_of(r), 200) << t;
    EXPECT_EQ(r.find("root:"), std::string::npos) << t;
  }
  EXPECT_GE(s.server.stats().refused, 13u);
  (void)std::system(("rm -rf '" + root + "'").c_str());
}

TEST(WebServer, RefusesAbsurdRequestsAndStaysUp) {
  SKIP_SERVER_TEST();
  Served s;
  EXPECT_EQ(status_of(http_exchange(s.port, "POST / HTTP/1.1\r\nHost: x\r\nConnection: close\r\nContent-Length: 2\r\n\r\nab")), 405);
  EXPECT_EQ(status_of(http_exchange(s.port, "DELETE /index.html HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")), 405);
  // a body announced far above the limit: refused before it is read
  EXPECT_EQ(status_of(get(s.port, "/", "Content-Length: 100000000\r\n")), 413);
  EXPECT_EQ(status_of(get(s.port, "/", "Content-Length: 2000\r\n" )), 413);
  // one header line of 20 KiB, a URI of 10 KiB, 100 header fields, an 8 KiB Range header
  EXPECT_NE(status_of(get(s.port, "/", "X-Big: " + std::string(20000, 'a') + "\r\n")), 200);
  EXPECT_NE(status_of(get(s.port, "/" + std::string(10000, 'a'))), 200);
  std::string many;
  for (int i = 0; i < 100; ++i) many += "X-H" + std::to_string(i) + ": v\r\n";
  EXPECT_EQ(status_of(get(s.port, "/", many)), 431);
  std::string ranges = "Range: bytes=0-1";
  while (ranges.size() < 8000) ranges += ",0-1";
  (void)get(s.port, "/", ranges + "\r\n");
  // still serving
  EXPECT_EQ(status_of(get(s.port, "/")), 200);
}

TEST(WebServer, ManyClientsGetFramesAtOnceAndTooManyAreRefused) {
  SKIP_SERVER_TEST();
  WebOptions opt;
  opt.max_streams = 10;
  opt.push_period_ms = 10;
  Served s(opt);
  std::atomic<bool> writing{true};
  std::thread writer([&] {  // the loop's side: a new frame every millisecond
    for (std::uint64_t k = 4; writing.load(); ++k) {
      s.slot.write(frame_of(k));
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  });
  constexpr int kClients = 10;
  std::vector<int> fds;
  for (int i = 0; i < kClients; ++i) {
    const int fd = connect_to(s.port);
    ASSERT_GE(fd, 0);
    send_all(fd, "GET /events HTTP/1.1\r\nHost: x\r\n\r\n");
    fds.push_back(fd);
  }
  // every client reads 10 frames, each with a sample count above the one before
  for (int fd : fds) {
    std::string got;
    char buf[4096];
    int frames = 0;
    long last = -1;
    bool increasing = true;
    while (frames < 10) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      ASSERT_GT(n, 0) << "a stream ended early";
      got.append(buf, static_cast<std::size_t>(n));
      std::size_t at;
      while ((at = got.find("\"samples\":")) != std::string::npos) {
        const long v = std::atol(got.c_str() + at + 10);
        if (v <= last) increasing = false;
        last = v;
        ++frames;
        got.erase(0, at + 10);
      }
    }
    EXPECT_TRUE(increasing);
  }
  EXPECT_EQ(s.server.stats().streams_open, static_cast<std::uint64_t>(kClients));
  // one more than max_streams: 503
  EXPECT_EQ(status_of(get(s.port, "/events")), 503);
  EXPECT_EQ(s.server.stats().streams_refused, 1u);
  for (int fd : fds) ::close(fd);
  writing = false;
  writer.join();
}

// A client that asks for /events and then reads nothing: its stream fills the socket buffers, its
// writes time out and it is dropped; stop() ends everything (the test would hang otherwise).
TEST(WebServer, AStalledClientIsDroppedAndStopEndsEverything) {
  SKIP_SERVER_TEST();
  WebOptions opt;
  opt.push_period_ms = 2;
  opt.write_timeout_ms = 300;
  opt.send_buffer = 4096;
  Served s(opt);
  std::atomic<bool> writing{true};
  std::thread writer([&] {
    for (std::uint64_t k = 4; writing.load(); ++k) {
      s.slot.write(frame_of(k));
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  });
  const int fd = connect_to(s.port);
  ASSERT_GE(fd, 0);
  int small = 2048;
  (void)::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
  send_all(fd, "GET /events HTTP/1.1\r\nHost: x\r\n\r\n");
  // wait (bounded) for the server to give the stream up
  for (int i = 0; i < 1000 && s.server.stats().streams_dropped == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(s.server.stats().streams_dropped, 1u);
  EXPECT_EQ(s.server.stats().streams_open, 0u);
  // a second stalled client still connected when the server stops
  const int fd2 = connect_to(s.port);
  send_all(fd2, "GET /events HTTP/1.1\r\nHost: x\r\n\r\n");
  s.server.stop();
  writing = false;
  writer.join();
  ::close(fd);
  ::close(fd2);
}

TEST(WebServer, ABindThatFailsSaysWhy) {
  SKIP_SERVER_TEST();
  Served first;
  ReportSlot slot;
  WebServer second;
  WebOptions opt;
  opt.root = test::source_dir() + "/firmware/web";
  opt.port = static_cast<std::uint16_t>(first.port);
  const std::string e = second.start(opt, slot);
  EXPECT_NE(e.find("Address already in use"), std::string::npos) << e;
  opt.host = "192.0.2.1";  // TEST-NET-1: not an address of this machine (nothing is sent)
  opt.port = 8080;
  const std::string e2 = second.start(opt, slot);
  EXPECT_NE(e2.find("not an address of this machine"), std::string::npos) << e2;
  opt.host = "127.0.0.1";
  opt.root = "/nonexistent";
  EXPECT_NE(second.start(opt, slot).find("no index.html"), std::string::npos);
  opt.root = test::source_dir() + "/firmware/web";
  opt.three_dir = "/nonexistent";
  EXPECT_NE(second.start(opt, slot).find("libjs-three"), std::string::npos);
}

namespace {

// A client socket bound to the loopback address `from` (127.0.0.x: another client address on this
// machine) connected to the server; -1 when that is not possible here.
int connect_from(const char* from, int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in src{};
  src.sin_family = AF_INET;
  if (fd < 0 || ::inet_pton(AF_INET, from, &src.sin_addr) != 1 ||
      ::bind(fd, reinterpret_cast<sockaddr*>(&src), sizeof src) != 0) {
    if (fd >= 0) ::close(fd);
    return -1;
  }
  timeval tv{5, 0};  // a guard against a hang, not a measurement
  (void)::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

// Slowloris clients: each sends the start of a request as it connects (add) and then one more byte
// of its header every 100 ms (each byte within any read timeout) from start() to stop(); their
// sockets are closed at the end.
struct SlowClients {
  std::vector<int> fds;
  std::atomic<bool> running{true};
  std::thread drip;
  bool add(int fd) {
    if (fd < 0) return false;
    send_all(fd, "GET /api/info HTTP/1.1\r\nHost: x\r\n");
    fds.push_back(fd);
    return true;
  }
  void start() {
    drip = std::thread([this] {
      for (int i = 0; running.load() && i < 600; ++i) {  // at most 60 s
        for (int fd : fds) (void)::send(fd, "X", 1, MSG_NOSIGNAL | MSG_DONTWAIT);
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    });
  }
  void stop() {
    running = false;
    if (drip.joinable()) drip.join();
    for (int fd : fds) ::close(fd);
    fds.clear();
  }
  ~SlowClients() { stop(); }
};

// What a connection got before it was closed (or the guard ran out): "" when nothing.
std::string read_until_closed(int fd) {
  std::string out;
  char buf[4096];
  ssize_t n;
  while ((n = ::recv(fd, buf, sizeof buf, 0)) > 0) out.append(buf, static_cast<std::size_t>(n));
  return out;
}

}  // namespace

// 12 slowloris clients (one byte of header every 100 ms) once took every server thread: 3 of 4
// probes timed out. Now each connection has its thread (up to max_connections) and a header
// deadline, and one client address holds at most max_connections_per_address of them.
TEST(WebServer, SlowClientsDoNotKeepOthersFromBeingServed) {
  SKIP_SERVER_TEST();
  WebOptions opt;
  opt.max_connections = 48;
  opt.evict_after_ms = 60000;  // no eviction: the counts below are refusals
  Served s(opt);
  ASSERT_EQ(opt.max_connections_per_address, 12) << "the test's counts assume the default";
  SlowClients slow;  // from another client address of this machine (127.0.0.2)
  for (int i = 0; i < 12; ++i) {
    const int fd = connect_from("127.0.0.2", s.port);
    if (fd < 0) GTEST_SKIP() << "no client address 127.0.0.2 on this machine";
    ASSERT_TRUE(slow.add(fd));
  }
  slow.start();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // they hold their connections
  for (int probe = 0; probe < 4; ++probe) {
    const std::string r = get(s.port, "/api/info");
    EXPECT_EQ(status_of(r), 200) << "probe " << probe << ": '" << r.substr(0, 60) << "'";
  }
  // 14 from a third address: 12 are served, 2 refused at once with 503; the others are still served.
  SlowClients other;
  for (int i = 0; i < 14; ++i)
    if (!other.add(connect_from("127.0.0.3", s.port))) break;
  if (other.fds.size() == 14) {
    other.start();
    for (int i = 0; i < 100 && s.server.stats().connections_refused_address < 2; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    const WebStats st = s.server.stats();
    EXPECT_EQ(st.connections_refused_address, 2u)
        << "busy " << st.connections_refused_busy << ", header timeouts " << st.header_timeouts << ", idle "
        << st.idle_closed << ", requests " << st.requests;
    EXPECT_EQ(status_of(get(s.port, "/api/info")), 200);
  } else {
    std::printf("note: no client address 127.0.0.3 here: the per-address limit is not tested\n");
  }
  other.stop();
  slow.stop();
}

TEST(WebServer, ConnectionsBeyondTheLimitsAreRefusedAtOnce) {
  SKIP_SERVER_TEST();
  WebOptions opt;
  opt.max_connections = 12;  // the streams and two more
  opt.max_connections_per_address = 5;
  opt.evict_after_ms = 60000;
  Served s(opt);
  SlowClients slow;
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(slow.add(connect_to(s.port)));
  slow.start();
  for (int i = 0; i < 300 && s.server.stats().connections_open < 5; ++i)  // the five admitted first
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(s.server.stats().connections_open, 5u);
  const int sixth = connect_to(s.port);
  ASSERT_GE(sixth, 0);
  const std::string r = read_until_closed(sixth);  // answered and closed at once, whatever it sends
  ::close(sixth);
  EXPECT_EQ(status_of(r), 503) << r;
  EXPECT_NE(r.find("too many connections from this address"), std::string::npos) << r;
  EXPECT_EQ(s.server.stats().connections_refused_address, 1u);
  // every thread taken (5 + 5 + 2 from two more addresses): the next connection is refused by the server
  SlowClients other;
  for (int i = 0; i < 7; ++i) (void)other.add(connect_from(i < 5 ? "127.0.0.3" : "127.0.0.5", s.port));
  if (other.fds.size() == 7) {
    other.start();
    for (int i = 0; i < 300 && s.server.stats().connections_open < 12; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    ASSERT_EQ(s.server.stats().connections_open, 12u);
    const int fd = connect_from("127.0.0.4", s.port);
    ASSERT_GE(fd, 0);
    const std::string busy = read_until_closed(fd);
    ::close(fd);
    EXPECT_EQ(status_of(busy), 503) << busy;
    EXPECT_EQ(s.server.stats().connections_refused_busy, 1u);
  }
  other.stop();
  slow.stop();
}

// Behind an ssh tunnel every viewer has one address: a slow client of it does not keep a prompt one
// out. At the limit, the connection that has waited longest for its header (longer than
// evict_after_ms) is closed to make room.
TEST(WebServer, ASlowClientMakesRoomForAPromptOneOfItsAddress) {
  SKIP_SERVER_TEST();
  WebOptions opt;
  opt.max_connections_per_address = 4;
  opt.evict_after_ms = 300;
  Served s(opt);
  SlowClients slow;
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(slow.add(connect_to(s.port)));
  slow.start();
  for (int i = 0; i < 300 && s.server.stats().connections_open < 4; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(s.server.stats().connections_open, 4u);
  std::this_thread::sleep_for(std::chrono::milliseconds(600));  // all four have waited longer than 300 ms
  EXPECT_EQ(status_of(get(s.port, "/api/info")), 200);
  EXPECT_EQ(s.server.stats().evicted, 1u);
  EXPECT_EQ(s.server.stats().connections_refused_address, 0u);
  // one slow client was closed (the server shut it down), the other three are still open
  int closed = 0;
  for (int fd : slow.fds) {
    pollfd p{fd, POLLIN, 0};
    char c;
    if (::poll(&p, 1, 200) == 1 && ::recv(fd, &c, 1, MSG_DONTWAIT) <= 0) ++closed;
  }
  EXPECT_EQ(closed, 1);
  slow.stop();
}

// A request header that trickles in (a byte every 100 ms, each well within any read timeout) is
// answered 408 and closed at its deadline; one that never starts, at the idle timeout.
TEST(WebServer, AHeaderNotWholeByItsDeadlineIsClosed) {
  SKIP_SERVER_TEST();
  WebOptions opt;
  opt.header_timeout_ms = 1000;
  opt.idle_timeout_ms = 500;
  Served s(opt);
  SlowClients slow;
  ASSERT_TRUE(slow.add(connect_to(s.port)));
  const auto t0 = std::chrono::steady_clock::now();
  slow.start();
  // closed within 3x the deadline (bounded: the guard of connect_to is 5 s per recv, the drip 60 s)
  std::string got;
  char buf[512];
  bool closed = false;
  while (!closed && std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(3000)) {
    pollfd p{slow.fds[0], POLLIN, 0};
    if (::poll(&p, 1, 50) <= 0) continue;
    const ssize_t n = ::recv(slow.fds[0], buf, sizeof buf, 0);
    if (n > 0)
      got.append(buf, static_cast<std::size_t>(n));
    else
      closed = true;
  }
  const auto took = std::chrono::steady_clock::now() - t0;
  EXPECT_TRUE(closed) << "a slowloris connection still open after 3x the header deadline";
  EXPECT_EQ(status_of(got), 408) << got;
  EXPECT_GE(took, std::chrono::milliseconds(900)) << "closed before its deadline";
  EXPECT_EQ(s.server.stats().header_timeouts, 1u);
  slow.stop();
  // a connection that sends nothing
  const int idle = connect_to(s.port);
  ASSERT_GE(idle, 0);
  const auto t1 = std::chrono::steady_clock::now();
  EXPECT_EQ(read_until_closed(idle), "");
  EXPECT_LT(std::chrono::steady_clock::now() - t1, std::chrono::milliseconds(1500))
      << "idle not closed in 3x";
  ::close(idle);
  for (int i = 0; i < 100 && s.server.stats().idle_closed < 1; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(s.server.stats().idle_closed, 1u);
  // and the server serves as before
  EXPECT_EQ(status_of(get(s.port, "/api/info")), 200);
}

TEST(WebServer, FramesAreOneLineOfJsonWithNullForNonFiniteValues) {
  LiveFrame f = frame_of(5);
  f.report.rpy_rad = {0.1f, std::numeric_limits<float>::quiet_NaN(), 0.3f};
  const std::string j = live_frame_json(f, 10);
  EXPECT_EQ(j.find('\n'), std::string::npos);
  EXPECT_EQ(j.rfind("{\"seq\":5,\"t\":0.0000,", 0), 0u) << j;
  EXPECT_NE(j.find("\"rpy\":[5.730,null,17.189]"), std::string::npos) << j;
  EXPECT_NE(j.find("\"samples\":5,"), std::string::npos);
  EXPECT_EQ(j.back(), '}');
}

// Issue 21: each output's counters (bytes, messages, dropped, receivers, slow clients closed).
TEST(WebServer, FramesCarryEachOutputsCounters) {
  LiveFrame f = frame_of(5);
  EXPECT_NE(live_frame_json(f, 10).find("\"out\":[]}"), std::string::npos) << "no output";
  f.n_outputs = 2;
  f.per_output[0] = {1000, 40, 0, 1, 0};
  f.per_output[1] = {2000, 30, 77, 9, 2};
  const std::string j = live_frame_json(f, 10);
  EXPECT_NE(j.find("\"out\":[{\"bytes\":1000,\"messages\":40,\"dropped\":0,\"clients\":1,\"slow\":0},"
                   "{\"bytes\":2000,\"messages\":30,\"dropped\":77,\"clients\":9,\"slow\":2}]}"),
            std::string::npos)
      << j;
}

TEST(WebServer, FramesSayWhetherTheAttitudeAndTheHeadingAreValid) {
  LiveFrame f = frame_of(5);
  f.report.initialising = false;
  f.report.est_flags = 0;
  std::string j = live_frame_json(f, 10);
  EXPECT_NE(j.find("\"valid\":true,\"heading_valid\":true"), std::string::npos) << j;
  f.report.est_flags = core::kFlagSensorFrozen;
  j = live_frame_json(f, 10);
  EXPECT_NE(j.find("\"valid\":false,\"heading_valid\":false"), std::string::npos) << j;
  f.report.est_flags = core::kFlagNoHeading;
  j = live_frame_json(f, 10);
  EXPECT_NE(j.find("\"valid\":true,\"heading_valid\":false"), std::string::npos) << j;
}

// ---- a stalled browser and the loop ---------------------------------------------------------------

namespace {
// The whole device stack at 200 Hz on a real 200 Hz timer in real time (hardware-like timing: a
// loop that is held up misses timer periods and counts them), for `seconds`; with the live view
// and `stalled` clients that ask for /events and never read, when `web`.
LoopStats timed_run(double seconds, bool web, int stalled, WebStats* ws) {
  ReportSlot slot;
  WebServer server;
  std::vector<int> fds;
  if (web) {
    WebOptions opt;
    opt.port = 0;
    opt.root = test::source_dir() + "/firmware/web";
    opt.push_period_ms = 5;       // fill the stalled clients' buffers quickly
    opt.write_timeout_ms = 500;
    opt.send_buffer = 4096;
    EXPECT_EQ(server.start(opt, slot), "");
    for (int i = 0; i < stalled; ++i) {
      const int fd = connect_to(server.port());
      int small = 2048;
      (void)::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
      send_all(fd, "GET /events HTTP/1.1\r\nHost: x\r\n\r\n");
      fds.push_back(fd);
    }
  }
  // the device (and its timer) after the server and its clients are set up
  RunConfig cfg;
  EXPECT_EQ(parse_device("sim-spi:synthetic", cfg.device), "");
  EXPECT_EQ(parse_drdy("timer:200", cfg.drdy), "");
  cfg.realtime = true;
  cfg.duration_s = seconds;
  DeviceStack dev;
  EXPECT_EQ(open_device(cfg, dev), "");
  core::AnyEstimator est(cfg.estimator);
  RunLoop loop(loop_options(cfg, dev), *dev.loop_clock, *dev.drdy, *dev.imu, est);
  if (web) loop.set_report_slot(&slot);
  LoopSignals sig;
  loop.run(sig);
  if (web) {
    *ws = server.stats();
    server.stop();
  }
  for (int fd : fds) ::close(fd);
  return loop.stats();
}
}  // namespace

// A blocking hand-off would hold the loop for a write timeout (500 ms = 100 timer periods) per
// stalled client, 800 periods for the 8; the counters say the loop went on: as many samples as
// without the live view, and missed / late timer periods within 5 % of the periods (40) of the run
// without it: what a shared 2-core machine loses anyway (a CI host stage under clang-tidy's load
// measured 20 late periods with the server vs 3 without), a twentieth of a blocking hand-off.
TEST(LiveView, StalledClientsDoNotDelayTheLoop) {
  SKIP_SERVER_TEST();
#if defined(__SANITIZE_ADDRESS__)
  // A real 200 Hz timer against 8 server threads: under ASan+UBSan the instrumented server threads
  // take the two shared cores from the loop (late periods from CPU, not from waiting: 32 vs 18 in a
  // CI run); the property is measured by the host build, which runs this test.
  GTEST_SKIP() << "timing of a real-time run: measured in the non-sanitized host build";
#endif
  constexpr double kSeconds = 4.0;
  constexpr int kStalled = 8;
  WebStats ws;
  const LoopStats base = timed_run(kSeconds, false, 0, nullptr);
  const LoopStats with = timed_run(kSeconds, true, kStalled, &ws);
  EXPECT_EQ(ws.streams_opened, static_cast<std::uint64_t>(kStalled));
  EXPECT_EQ(ws.streams_dropped, static_cast<std::uint64_t>(kStalled)) << "the clients did stall the server's writes";
  const std::uint64_t periods = static_cast<std::uint64_t>(kSeconds * 200.0);
  const std::uint64_t slack = periods / 20;
  EXPECT_TRUE(base.duration_reached);
  EXPECT_TRUE(with.duration_reached) << with.failure << " signal " << with.stopped_by_signal << " finished "
                                     << with.source_finished << " samples " << with.samples << " timeouts "
                                     << with.timeouts << " late " << with.late_events;
  EXPECT_LE(with.missed_events, base.missed_events + slack) << "base " << base.missed_events;
  EXPECT_LE(with.late_events, base.late_events + slack) << "base " << base.late_events;
  EXPECT_GE(with.samples + slack, base.samples);
  EXPECT_GE(with.samples, periods - slack - with.missed_events);
}
