// ByteSinks over OS sockets, one per transport of `ahrs run --output` (docs/outputs.md):
//
//   UdpSink        udp:HOST:PORT    datagrams sent to one destination (a connected socket); the
//                                   datagrams that come back from it are read (MAVLink replies).
//   UdpInSink      udpin:ADDR:PORT  a bound socket; every message goes to each peer heard from in
//                                   the last peer_timeout_ns (10 s) of the injected clock.
//   TcpServerSink  tcpin:ADDR:PORT  a listening socket; every connected client (up to kMaxClients)
//                                   gets the stream.
//   TcpClientSink  tcp:HOST:PORT    a client; after a failure the caller reopens it (the loop does,
//                                   with back-off) and it connects again.
//
// Rules shared by all of them:
//  * every socket is non-blocking (SOCK_NONBLOCK, MSG_DONTWAIT) and never raises SIGPIPE
//    (MSG_NOSIGNAL); nothing here waits for a peer, nothing allocates after open();
//  * one write() is one message: one datagram per peer, or one send() per TCP client. A receiver that
//    does not take a whole message does not get it: its bytes are counted in fanout()->bytes_dropped,
//    never waited for. A TCP client that took part of a message (its stream would be cut in the middle
//    of one) or refused kMaxRefusedInARow messages in a row is closed (clients_dropped);
//  * write() returns Ok with written = the message's size when the sink itself works (receivers that
//    missed it are counted in fanout()), Disconnected only when the sink needs reopen() (a TCP client
//    whose connection failed or closed); a UDP destination that is not listening (ECONNREFUSED from an
//    earlier datagram's ICMP) costs nothing: the datagram is sent again once, counted dropped if refused;
//  * read() returns what arrived (a TCP server: from any client, in arrival order per call; udpin:
//    from any peer, which also makes the peer a receiver), never blocks.
// Addresses are numeric (IPv4 a.b.c.d or an IPv6 literal without brackets); names are not looked up.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include <sys/socket.h>

#include "ahrs/hal/byte_sink.hpp"
#include "ahrs/hal/clock.hpp"
#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

// A numeric socket address.
struct NetEndpoint {
  sockaddr_storage addr{};
  socklen_t len = 0;
  char text[64] = {};  // "127.0.0.1:14550" / "[::1]:14550", for messages
};

// Fills `out` from a numeric host ("127.0.0.1", "::1"; "localhost" = 127.0.0.1) and a port.
// InvalidArgument (err says why) when the host is not a numeric address.
[[nodiscard]] Status make_endpoint(std::string_view host, std::uint16_t port, NetEndpoint& out,
                                   ErrorInfo& err) noexcept;

// The bytes that arrived, kept until read() takes them (fixed storage).
class RxBuffer {
 public:
  static constexpr std::size_t kBytes = 4096;
  [[nodiscard]] std::span<std::uint8_t> free_space() noexcept { return {data_.data() + len_, kBytes - len_}; }
  void added(std::size_t n) noexcept { len_ += n; }
  std::size_t take(std::span<std::uint8_t> into) noexcept;
  [[nodiscard]] std::size_t size() const noexcept { return len_; }
  void clear() noexcept { len_ = 0; }

 private:
  std::array<std::uint8_t, kBytes> data_{};
  std::size_t len_ = 0;
};

class NetSinkBase : public ByteSink {
 public:
  NetSinkBase() noexcept = default;
  ~NetSinkBase() override;
  NetSinkBase(const NetSinkBase&) = delete;
  NetSinkBase& operator=(const NetSinkBase&) = delete;

  [[nodiscard]] const FanoutCounters* fanout() const noexcept override { return &counters_; }
  [[nodiscard]] const FanoutCounters& counters() const noexcept { return counters_; }
  [[nodiscard]] bool is_open() const noexcept override { return fd_ >= 0; }
  [[nodiscard]] const ErrorInfo& last_error() const noexcept override { return error_; }
  // The port the socket is bound to (tcpin/udpin opened with port 0: the one the system chose).
  [[nodiscard]] std::uint16_t local_port() const noexcept;
  [[nodiscard]] int native_handle() const noexcept { return fd_; }
  [[nodiscard]] const NetEndpoint& endpoint() const noexcept { return ep_; }

 protected:
  Status fail(Status s, const char* what, int e) noexcept;
  int fd_ = -1;
  NetEndpoint ep_{};
  FanoutCounters counters_{};
  ErrorInfo error_{};
  RxBuffer rx_{};
};

class UdpSink final : public NetSinkBase {
 public:
  [[nodiscard]] Status open(std::string_view host, std::uint16_t port) noexcept;
  [[nodiscard]] WriteResult write(std::span<const std::uint8_t> bytes) noexcept override;
  [[nodiscard]] ReadResult read(std::span<std::uint8_t> into) noexcept override;
  [[nodiscard]] Status reopen() noexcept override;
};

class UdpInSink final : public NetSinkBase {
 public:
  static constexpr std::size_t kMaxPeers = 16;
  static constexpr std::int64_t kPeerTimeoutNs = 10'000'000'000;
  // `clock` times the peers (the real monotonic clock in `ahrs run`; a virtual one in tests).
  explicit UdpInSink(Clock& clock, std::int64_t peer_timeout_ns = kPeerTimeoutNs) noexcept
      : clock_(clock), timeout_ns_(peer_timeout_ns) {}
  [[nodiscard]] Status open(std::string_view host, std::uint16_t port) noexcept;
  [[nodiscard]] WriteResult write(std::span<const std::uint8_t> bytes) noexcept override;
  [[nodiscard]] ReadResult read(std::span<std::uint8_t> into) noexcept override;
  [[nodiscard]] Status reopen() noexcept override;
  // Datagrams of peers that found the table full (kMaxPeers live peers): read, not answered.
  [[nodiscard]] std::uint64_t peers_refused() const noexcept { return peers_refused_; }

 private:
  struct Peer {
    sockaddr_storage addr{};
    socklen_t len = 0;
    std::int64_t heard_ns = 0;
    bool used = false;
  };
  void pump() noexcept;
  void heard(const sockaddr_storage& a, socklen_t len, std::int64_t now) noexcept;
  void expire(std::int64_t now) noexcept;
  Clock& clock_;
  std::int64_t timeout_ns_;
  std::array<Peer, kMaxPeers> peers_{};
  std::uint64_t peers_refused_ = 0;
};

class TcpServerSink final : public NetSinkBase {
 public:
  static constexpr std::size_t kMaxClients = 16;
  static constexpr std::uint32_t kMaxRefusedInARow = 50;  // messages a client's full socket refused
  ~TcpServerSink() override;
  [[nodiscard]] Status open(std::string_view host, std::uint16_t port) noexcept;
  [[nodiscard]] WriteResult write(std::span<const std::uint8_t> bytes) noexcept override;
  [[nodiscard]] ReadResult read(std::span<std::uint8_t> into) noexcept override;
  [[nodiscard]] Status reopen() noexcept override;
  // Connections closed at once because kMaxClients were connected.
  [[nodiscard]] std::uint64_t clients_refused() const noexcept { return refused_; }
  // Takes the connections waiting in the listen queue (write() and read() do it too).
  void accept_pending() noexcept;

 private:
  struct Client {
    int fd = -1;
    std::uint32_t refused_in_a_row = 0;
  };
  void close_client(Client& c, bool slow) noexcept;
  void close_all() noexcept;
  void send_to(Client& c, std::span<const std::uint8_t> bytes) noexcept;
  std::array<Client, kMaxClients> clients_{};
  std::uint64_t refused_ = 0;
};

class TcpClientSink final : public NetSinkBase {
 public:
  // Keeps the destination and starts the first connection. Ok also when the server is not there
  // yet (write() then says Disconnected and the caller reopens with back-off); InvalidArgument for
  // a bad address.
  [[nodiscard]] Status open(std::string_view host, std::uint16_t port) noexcept;
  [[nodiscard]] WriteResult write(std::span<const std::uint8_t> bytes) noexcept override;
  [[nodiscard]] ReadResult read(std::span<std::uint8_t> into) noexcept override;
  // Closes and connects again (non-blocking: Ok while the connection is being made).
  [[nodiscard]] Status reopen() noexcept override;
  [[nodiscard]] bool connected() const noexcept { return state_ == State::Connected; }

 private:
  enum class State : std::uint8_t { Down, Connecting, Connected };
  Status start_connect() noexcept;
  bool finish_connect() noexcept;  // Connecting -> Connected when the connect completed
  WriteResult lost(const char* what, int e) noexcept;
  State state_ = State::Down;
};

}  // namespace ahrs::hal
