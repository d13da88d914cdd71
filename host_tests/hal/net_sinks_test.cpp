// The socket sinks (net_sinks.hpp) on 127.0.0.1: udp datagrams out and replies in, a closed UDP
// port costing nothing, udpin peers expiring on an injected clock, a tcpin server with 10 clients, a
// slow client dropped and counted, reading from any client, a tcp client reconnecting. Every wait
// is bounded (poll with a timeout; a hang is a failure).
#include "ahrs/hal/linux/net_sinks.hpp"

#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "loopback.hpp"

namespace {

using ahrs::hal::Status;

using namespace ahrs::test;  // loopback.hpp: loopback, port_of, udp_bound, tcp_connect

struct Fd {
  int fd = -1;
  explicit Fd(int f = -1) : fd(f) {}
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  void reset() {
    if (fd >= 0) ::close(fd);
    fd = -1;
  }
};

// Reads what arrives on `fd` until `n` bytes or `polls` x 10 ms (2 s).
std::string read_n(int fd, std::size_t n, int polls = 200) {
  std::string got;
  char buf[4096];
  for (int i = 0; i < polls && got.size() < n; ++i) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 10) <= 0) continue;
    const ssize_t r = ::recv(fd, buf, sizeof buf, MSG_DONTWAIT);
    if (r <= 0) break;
    got.append(buf, static_cast<std::size_t>(r));
  }
  return got;
}

std::span<const std::uint8_t> bytes_of(const std::string& s) {
  return {reinterpret_cast<const std::uint8_t*>(s.data()), s.size()};
}

// Polls sink.read() until `n` bytes arrived or 2 s.
template <typename Sink>
std::string sink_read_n(Sink& sink, std::size_t n) {
  std::string got;
  std::uint8_t buf[512];
  for (int i = 0; i < 200 && got.size() < n; ++i) {
    const auto r = sink.read(buf);
    EXPECT_EQ(r.status, Status::Ok);
    if (r.got == 0) {
      ::usleep(10000);
      continue;
    }
    got.append(reinterpret_cast<const char*>(buf), r.got);
  }
  return got;
}

TEST(NetSinks, AddressesAreNumericAndSaidInTheError) {
  ahrs::hal::NetEndpoint ep;
  ahrs::hal::ErrorInfo err;
  EXPECT_EQ(make_endpoint("127.0.0.1", 14550, ep, err), Status::Ok);
  EXPECT_STREQ(ep.text, "127.0.0.1:14550");
  EXPECT_EQ(make_endpoint("localhost", 1, ep, err), Status::Ok);
  EXPECT_STREQ(ep.text, "127.0.0.1:1");
  EXPECT_EQ(make_endpoint("::1", 2000, ep, err), Status::Ok);
  EXPECT_STREQ(ep.text, "[::1]:2000");
  EXPECT_EQ(make_endpoint("ground.example", 14550, ep, err), Status::InvalidArgument);
  EXPECT_NE(std::string(err.message).find("ground.example"), std::string::npos) << err.message;
  EXPECT_NE(std::string(err.message).find("not looked up"), std::string::npos) << err.message;
}

TEST(UdpSink, DatagramsArriveAndRepliesAreRead) {
  SKIP_UNDER_EMULATOR();
  Fd peer(udp_bound());
  ahrs::hal::UdpSink sink;
  ASSERT_EQ(sink.open("127.0.0.1", port_of(peer.fd)), Status::Ok) << sink.last_error().message;
  const std::string msg = "$HCHDM,123.4,M*00\r\n";
  const auto w = sink.write(bytes_of(msg));
  EXPECT_EQ(w.status, Status::Ok);
  EXPECT_EQ(w.written, msg.size());
  EXPECT_EQ(read_n(peer.fd, msg.size()), msg) << "one message, one datagram";
  EXPECT_EQ(sink.counters().bytes_sent, msg.size());
  EXPECT_EQ(sink.counters().clients, 1U);
  // A reply from the destination (a ground station's PARAM_REQUEST_LIST) is read back.
  const sockaddr_in to = loopback(sink.local_port());
  const std::string reply = "reply-bytes";
  ASSERT_EQ(
      ::sendto(peer.fd, reply.data(), reply.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to),
      static_cast<ssize_t>(reply.size()));
  EXPECT_EQ(sink_read_n(sink, reply.size()), reply);
  EXPECT_EQ(sink.counters().bytes_received, reply.size());
}

TEST(UdpSink, ADestinationNotListeningCostsNothing) {
  SKIP_UNDER_EMULATOR();
  std::uint16_t port;
  {
    Fd gone(udp_bound());
    port = port_of(gone.fd);
  }  // closed: datagrams to it are refused (ICMP port unreachable -> ECONNREFUSED on the next send)
  ahrs::hal::UdpSink sink;
  ASSERT_EQ(sink.open("127.0.0.1", port), Status::Ok) << sink.last_error().message;
  const std::string msg = "x";
  for (int i = 0; i < 50; ++i) {
    const auto w = sink.write(bytes_of(msg));
    ASSERT_EQ(w.status, Status::Ok) << "never a failure for the loop (message " << i << ")";
  }
  std::uint8_t buf[16];
  EXPECT_EQ(sink.read(buf).status, Status::Ok) << "the refusal is not a read error";
  EXPECT_TRUE(sink.is_open());
  EXPECT_EQ(sink.counters().bytes_sent + sink.counters().bytes_dropped, 50U);
}

TEST(UdpInSink, PeersHeardGetTheStreamAndExpireAfter10s) {
  SKIP_UNDER_EMULATOR();
  ahrs::hal::VirtualClock clock(1'000'000'000);
  ahrs::hal::UdpInSink sink(clock);
  ASSERT_EQ(sink.open("127.0.0.1", 0), Status::Ok) << sink.last_error().message;
  ASSERT_NE(sink.local_port(), 0);
  const std::string msg = "hello";
  EXPECT_EQ(sink.write(bytes_of(msg)).status, Status::Ok) << "no peer yet: nothing sent, no failure";
  EXPECT_EQ(sink.counters().bytes_sent, 0U);
  Fd a(udp_bound()), b(udp_bound());
  const sockaddr_in to = loopback(sink.local_port());
  ASSERT_EQ(::sendto(a.fd, "A", 1, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to), 1);
  ASSERT_EQ(::sendto(b.fd, "B", 1, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to), 1);
  const std::string in = sink_read_n(sink, 2);
  EXPECT_EQ(in.size(), 2U) << "both peers' datagrams are read";
  EXPECT_EQ(sink.counters().clients, 2U);
  ASSERT_EQ(sink.write(bytes_of(msg)).status, Status::Ok);
  EXPECT_EQ(read_n(a.fd, msg.size()), msg);
  EXPECT_EQ(read_n(b.fd, msg.size()), msg);
  // 9 s later only `a` speaks again; at 10.5 s after `b` spoke, `b` has expired.
  clock.advance(9'000'000'000);
  ASSERT_EQ(::sendto(a.fd, "A", 1, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to), 1);
  (void)sink_read_n(sink, 1);
  clock.advance(1'500'000'000);
  ASSERT_EQ(sink.write(bytes_of(msg)).status, Status::Ok);
  EXPECT_EQ(sink.counters().clients, 1U) << "b not heard for 10.5 s";
  EXPECT_EQ(read_n(a.fd, msg.size()), msg);
  EXPECT_EQ(read_n(b.fd, 1, 20), "") << "an expired peer gets nothing";
  clock.advance(10'500'000'000);
  ASSERT_EQ(sink.write(bytes_of(msg)).status, Status::Ok);
  EXPECT_EQ(sink.counters().clients, 0U);
  EXPECT_EQ(sink.counters().clients_seen, 2U);
}

TEST(TcpServerSink, TenClientsGetEveryMessage) {
  SKIP_UNDER_EMULATOR();
  ahrs::hal::TcpServerSink sink;
  ASSERT_EQ(sink.open("127.0.0.1", 0), Status::Ok) << sink.last_error().message;
  std::vector<int> clients;
  for (int i = 0; i < 10; ++i) clients.push_back(tcp_connect(sink.local_port()));
  sink.accept_pending();
  EXPECT_EQ(sink.counters().clients, 10U);
  std::string all;
  for (int m = 0; m < 20; ++m) {
    const std::string msg = "$HCHDM," + std::to_string(m) + ".0,M*00\r\n";
    all += msg;
    ASSERT_EQ(sink.write(bytes_of(msg)).status, Status::Ok);
  }
  for (int fd : clients) EXPECT_EQ(read_n(fd, all.size()), all);
  EXPECT_EQ(sink.counters().bytes_sent, 10 * all.size());
  EXPECT_EQ(sink.counters().bytes_dropped, 0U);
  // A client that leaves is closed (not counted as slow); the others go on.
  ::close(clients[3]);
  clients.erase(clients.begin() + 3);
  for (int m = 0; m < 200 && sink.counters().clients == 10U; ++m) {
    (void)sink.write(bytes_of(all));
    ::usleep(1000);
  }
  EXPECT_EQ(sink.counters().clients, 9U);
  EXPECT_EQ(sink.counters().clients_dropped, 0U);
  for (int fd : clients) ::close(fd);
}

TEST(TcpServerSink, ASlowClientIsDroppedAndCountedTheOthersGetEverything) {
  SKIP_UNDER_EMULATOR();
  ahrs::hal::TcpServerSink sink;
  ASSERT_EQ(sink.open("127.0.0.1", 0), Status::Ok) << sink.last_error().message;
  Fd slow(tcp_connect(sink.local_port()));
  const int small = 4096;
  setsockopt(slow.fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
  Fd fast(tcp_connect(sink.local_port()));
  sink.accept_pending();
  ASSERT_EQ(sink.counters().clients, 2U);
  const std::string msg(200, 'm');
  std::size_t fast_got = 0, sent = 0;
  char buf[65536];
  for (int i = 0; i < 20000 && sink.counters().clients == 2U; ++i) {
    ASSERT_EQ(sink.write(bytes_of(msg)).status, Status::Ok) << "never waits, never fails";
    sent += msg.size();
    ssize_t r;
    while ((r = ::recv(fast.fd, buf, sizeof buf, MSG_DONTWAIT)) > 0) fast_got += static_cast<std::size_t>(r);
  }
  EXPECT_EQ(sink.counters().clients, 1U) << "the client that never reads is closed";
  EXPECT_EQ(sink.counters().clients_dropped, 1U);
  EXPECT_GT(sink.counters().bytes_dropped, 0U);
  fast_got += read_n(fast.fd, sent - fast_got).size();
  EXPECT_EQ(fast_got, sent) << "the reading client lost nothing";
}

TEST(TcpServerSink, RepliesAreReadFromAnyClient) {
  SKIP_UNDER_EMULATOR();
  ahrs::hal::TcpServerSink sink;
  ASSERT_EQ(sink.open("127.0.0.1", 0), Status::Ok) << sink.last_error().message;
  Fd a(tcp_connect(sink.local_port())), b(tcp_connect(sink.local_port()));
  ASSERT_EQ(::send(a.fd, "abc", 3, 0), 3);
  ASSERT_EQ(::send(b.fd, "de", 2, 0), 2);
  const std::string got = sink_read_n(sink, 5);
  EXPECT_EQ(got.size(), 5U) << got;
  EXPECT_NE(got.find("abc"), std::string::npos);
  EXPECT_NE(got.find("de"), std::string::npos);
  EXPECT_EQ(sink.counters().bytes_received, 5U);
}

TEST(TcpClientSink, ReconnectsWhenTheServerComesBack) {
  SKIP_UNDER_EMULATOR();
  // A port that nobody listens on, then a server on it.
  Fd probe(::socket(AF_INET, SOCK_STREAM, 0));
  const sockaddr_in any = loopback(0);
  ASSERT_EQ(::bind(probe.fd, reinterpret_cast<const sockaddr*>(&any), sizeof any), 0);
  const std::uint16_t port = port_of(probe.fd);
  probe.reset();
  ahrs::hal::TcpClientSink sink;
  ASSERT_EQ(sink.open("127.0.0.1", port), Status::Ok) << "a server not there yet is not a start-up error";
  const std::string msg = "line\n";
  Status s = Status::Ok;
  for (int i = 0; i < 100 && s == Status::Ok; ++i) {
    s = sink.write(bytes_of(msg)).status;
    ::usleep(1000);
  }
  EXPECT_EQ(s, Status::Disconnected) << "refused: the caller reopens with back-off";
  EXPECT_NE(std::string(sink.last_error().message).find(std::to_string(port)), std::string::npos)
      << sink.last_error().message;

  Fd server(::socket(AF_INET, SOCK_STREAM, 0));
  const int one = 1;
  setsockopt(server.fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  const sockaddr_in at = loopback(port);
  ASSERT_EQ(::bind(server.fd, reinterpret_cast<const sockaddr*>(&at), sizeof at), 0);
  ASSERT_EQ(::listen(server.fd, 4), 0);
  ASSERT_EQ(sink.reopen(), Status::Ok) << sink.last_error().message;
  pollfd p{server.fd, POLLIN, 0};
  ASSERT_EQ(poll(&p, 1, 2000), 1);
  Fd conn(::accept(server.fd, nullptr, nullptr));
  for (int i = 0; i < 200 && !sink.connected(); ++i) {
    (void)sink.write(bytes_of(msg));
    ::usleep(1000);
  }
  ASSERT_TRUE(sink.connected());
  ASSERT_EQ(sink.write(bytes_of(msg)).status, Status::Ok);
  EXPECT_NE(read_n(conn.fd, msg.size()).find(msg), std::string::npos);
  // The server answers: read() gets it; the server closing is a disconnect (reopen again).
  ASSERT_EQ(::send(conn.fd, "ok", 2, 0), 2);
  EXPECT_EQ(sink_read_n(sink, 2), "ok");
  conn.reset();
  std::uint8_t buf[8];
  ahrs::hal::ReadResult r{};
  for (int i = 0; i < 200 && r.status == Status::Ok; ++i) {
    r = sink.read(buf);
    ::usleep(1000);
  }
  EXPECT_EQ(r.status, Status::Disconnected);
  EXPECT_GE(sink.counters().clients_seen, 1U);
}

}  // namespace
