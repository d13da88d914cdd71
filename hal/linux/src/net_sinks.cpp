#include "ahrs/hal/linux/net_sinks.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include "util.hpp"

namespace ahrs::hal {

namespace {

constexpr int kSendFlags = MSG_DONTWAIT | MSG_NOSIGNAL;

bool same_peer(const sockaddr_storage& a, socklen_t alen, const sockaddr_storage& b,
               socklen_t blen) noexcept {
  if (a.ss_family != b.ss_family || alen != blen) return false;
  if (a.ss_family == AF_INET) {
    const auto& x = reinterpret_cast<const sockaddr_in&>(a);
    const auto& y = reinterpret_cast<const sockaddr_in&>(b);
    return x.sin_port == y.sin_port && x.sin_addr.s_addr == y.sin_addr.s_addr;
  }
  const auto& x = reinterpret_cast<const sockaddr_in6&>(a);
  const auto& y = reinterpret_cast<const sockaddr_in6&>(b);
  return x.sin6_port == y.sin6_port && std::memcmp(&x.sin6_addr, &y.sin6_addr, sizeof x.sin6_addr) == 0;
}

int new_socket(int family, int type) noexcept {
  return ::socket(family, type | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
}

}  // namespace

Status make_endpoint(std::string_view host, std::uint16_t port, NetEndpoint& out, ErrorInfo& err) noexcept {
  char h[48];
  if (host == "localhost") host = "127.0.0.1";
  if (!detail::copy_path(host, h))
    return err.set(Status::InvalidArgument, "address", "(host)", 0, "empty or too long");
  out = NetEndpoint{};
  auto* v4 = reinterpret_cast<sockaddr_in*>(&out.addr);
  auto* v6 = reinterpret_cast<sockaddr_in6*>(&out.addr);
  if (::inet_pton(AF_INET, h, &v4->sin_addr) == 1) {
    v4->sin_family = AF_INET;
    v4->sin_port = htons(port);
    out.len = sizeof(sockaddr_in);
    std::snprintf(out.text, sizeof out.text, "%s:%u", h, static_cast<unsigned>(port));
    return Status::Ok;
  }
  if (::inet_pton(AF_INET6, h, &v6->sin6_addr) == 1) {
    v6->sin6_family = AF_INET6;
    v6->sin6_port = htons(port);
    out.len = sizeof(sockaddr_in6);
    std::snprintf(out.text, sizeof out.text, "[%s]:%u", h, static_cast<unsigned>(port));
    return Status::Ok;
  }
  return err.set(Status::InvalidArgument, "address", h, 0,
                 "not a numeric IPv4 or IPv6 address (names other than localhost are not looked up)");
}

std::size_t RxBuffer::take(std::span<std::uint8_t> into) noexcept {
  const std::size_t n = into.size() < len_ ? into.size() : len_;
  if (n == 0) return 0;
  std::memcpy(into.data(), data_.data(), n);
  std::memmove(data_.data(), data_.data() + n, len_ - n);
  len_ -= n;
  return n;
}

NetSinkBase::~NetSinkBase() { detail::close_fd(fd_); }

Status NetSinkBase::fail(Status s, const char* what, int e) noexcept {
  return error_.set(s, what, ep_.text[0] != '\0' ? ep_.text : "(no address)", e);
}

std::uint16_t NetSinkBase::local_port() const noexcept {
  if (fd_ < 0) return 0;
  sockaddr_storage a{};
  socklen_t len = sizeof a;
  if (::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len) != 0) return 0;
  if (a.ss_family == AF_INET) return ntohs(reinterpret_cast<const sockaddr_in&>(a).sin_port);
  return ntohs(reinterpret_cast<const sockaddr_in6&>(a).sin6_port);
}

// ---- udp: one destination ------------------------------------------------------------------------
Status UdpSink::open(std::string_view host, std::uint16_t port) noexcept {
  detail::close_fd(fd_);
  error_.clear();
  if (const Status s = make_endpoint(host, port, ep_, error_); s != Status::Ok) return s;
  return reopen();
}

Status UdpSink::reopen() noexcept {
  detail::close_fd(fd_);
  counters_.clients = 0;
  const int fd = new_socket(ep_.addr.ss_family, SOCK_DGRAM);
  if (fd < 0) return fail(status_from_errno(errno), "udp socket for", errno);
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&ep_.addr), ep_.len) != 0) {
    const int e = errno;
    ::close(fd);
    return fail(status_from_errno(e), "udp connect", e);
  }
  fd_ = fd;
  counters_.clients = 1;
  ++counters_.clients_seen;
  return Status::Ok;
}

WriteResult UdpSink::write(std::span<const std::uint8_t> bytes) noexcept {
  if (fd_ < 0) return {Status::Disconnected, 0};
  for (int attempt = 0; attempt < 2; ++attempt) {
    const ssize_t n = ::send(fd_, bytes.data(), bytes.size(), kSendFlags);
    if (n >= 0) {
      counters_.bytes_sent += static_cast<std::uint64_t>(n);
      return {Status::Ok, bytes.size()};
    }
    // ECONNREFUSED: an earlier datagram found no listener (ICMP); this one was not sent: once more.
    if (errno != ECONNREFUSED && errno != EINTR) break;
  }
  counters_.bytes_dropped += bytes.size();  // full (EAGAIN, ENOBUFS), refused twice, no route
  return {Status::Ok, bytes.size()};
}

ReadResult UdpSink::read(std::span<std::uint8_t> into) noexcept {
  if (fd_ < 0) return {Status::Disconnected, 0};
  for (int attempt = 0; attempt < 4 && !into.empty(); ++attempt) {
    const ssize_t n = ::recv(fd_, into.data(), into.size(), MSG_DONTWAIT);
    if (n >= 0) {
      counters_.bytes_received += static_cast<std::uint64_t>(n);
      return {Status::Ok, static_cast<std::size_t>(n)};
    }
    if (errno != ECONNREFUSED && errno != EINTR) break;  // the refusal of a datagram sent: not a read error
  }
  return {};
}

// ---- udpin: the peers heard lately ----------------------------------------------------------------
Status UdpInSink::open(std::string_view host, std::uint16_t port) noexcept {
  detail::close_fd(fd_);
  error_.clear();
  if (const Status s = make_endpoint(host, port, ep_, error_); s != Status::Ok) return s;
  return reopen();
}

Status UdpInSink::reopen() noexcept {
  detail::close_fd(fd_);
  for (Peer& p : peers_) p.used = false;
  counters_.clients = 0;
  rx_.clear();
  const int fd = new_socket(ep_.addr.ss_family, SOCK_DGRAM);
  if (fd < 0) return fail(status_from_errno(errno), "udpin socket for", errno);
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&ep_.addr), ep_.len) != 0) {
    const int e = errno;
    ::close(fd);
    return fail(status_from_errno(e), "udpin bind", e);
  }
  fd_ = fd;
  return Status::Ok;
}

void UdpInSink::heard(const sockaddr_storage& a, socklen_t len, std::int64_t now) noexcept {
  Peer* free_slot = nullptr;
  for (Peer& p : peers_) {
    if (p.used && same_peer(p.addr, p.len, a, len)) {
      p.heard_ns = now;
      return;
    }
    if (!p.used && free_slot == nullptr) free_slot = &p;
  }
  if (free_slot == nullptr) {
    ++peers_refused_;
    return;
  }
  free_slot->addr = a;
  free_slot->len = len;
  free_slot->heard_ns = now;
  free_slot->used = true;
  ++counters_.clients;
  ++counters_.clients_seen;
}

void UdpInSink::expire(std::int64_t now) noexcept {
  for (Peer& p : peers_) {
    if (p.used && now - p.heard_ns > timeout_ns_) {
      p.used = false;
      --counters_.clients;
    }
  }
}

void UdpInSink::pump() noexcept {
  if (fd_ < 0) return;
  const std::int64_t now = clock_.now_ns();
  expire(now);
  for (int i = 0; i < 64; ++i) {  // bounded: a flood does not hold the loop
    std::uint8_t scratch[1500];
    std::span<std::uint8_t> dst = rx_.free_space();
    const bool keep = !dst.empty();
    if (!keep) dst = std::span<std::uint8_t>(scratch, sizeof scratch);
    sockaddr_storage from{};
    socklen_t flen = sizeof from;
    const ssize_t n =
        ::recvfrom(fd_, dst.data(), dst.size(), MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&from), &flen);
    if (n < 0) {
      if (errno == EINTR || errno == ECONNREFUSED) continue;
      return;
    }
    counters_.bytes_received += static_cast<std::uint64_t>(n);
    if (keep) rx_.added(static_cast<std::size_t>(n));
    heard(from, flen, now);
  }
}

WriteResult UdpInSink::write(std::span<const std::uint8_t> bytes) noexcept {
  if (fd_ < 0) return {Status::Disconnected, 0};
  pump();
  for (Peer& p : peers_) {
    if (!p.used) continue;
    const ssize_t n = ::sendto(fd_, bytes.data(), bytes.size(), kSendFlags,
                               reinterpret_cast<const sockaddr*>(&p.addr), p.len);
    if (n >= 0) {
      counters_.bytes_sent += static_cast<std::uint64_t>(n);
    } else {
      counters_.bytes_dropped += bytes.size();
    }
  }
  return {Status::Ok, bytes.size()};
}

ReadResult UdpInSink::read(std::span<std::uint8_t> into) noexcept {
  if (fd_ < 0) return {Status::Disconnected, 0};
  pump();
  return {Status::Ok, rx_.take(into)};
}

// ---- tcpin: a server ------------------------------------------------------------------------------
TcpServerSink::~TcpServerSink() { close_all(); }

void TcpServerSink::close_all() noexcept {
  for (Client& c : clients_) detail::close_fd(c.fd);
  counters_.clients = 0;
  detail::close_fd(fd_);
}

Status TcpServerSink::open(std::string_view host, std::uint16_t port) noexcept {
  close_all();
  error_.clear();
  if (const Status s = make_endpoint(host, port, ep_, error_); s != Status::Ok) return s;
  return reopen();
}

Status TcpServerSink::reopen() noexcept {
  close_all();
  rx_.clear();
  const int fd = new_socket(ep_.addr.ss_family, SOCK_STREAM);
  if (fd < 0) return fail(status_from_errno(errno), "tcpin socket for", errno);
  const int one = 1;
  (void)::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&ep_.addr), ep_.len) != 0 || ::listen(fd, 16) != 0) {
    const int e = errno;
    ::close(fd);
    return fail(status_from_errno(e), "tcpin listen on", e);
  }
  fd_ = fd;
  return Status::Ok;
}

void TcpServerSink::accept_pending() noexcept {
  if (fd_ < 0) return;
  for (int i = 0; i < 16; ++i) {
    const int c = ::accept4(fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (c < 0) {
      if (errno == EINTR || errno == ECONNABORTED) continue;
      return;  // EAGAIN: none waiting (or EMFILE: tried again at the next message)
    }
    Client* slot = nullptr;
    for (Client& cl : clients_)
      if (cl.fd < 0) {
        slot = &cl;
        break;
      }
    if (slot == nullptr) {
      ::close(c);
      ++refused_;
      continue;
    }
    const int one = 1;
    (void)::setsockopt(c, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);  // a message goes when it is made
    slot->fd = c;
    slot->refused_in_a_row = 0;
    ++counters_.clients;
    ++counters_.clients_seen;
  }
}

void TcpServerSink::close_client(Client& c, bool slow) noexcept {
  detail::close_fd(c.fd);
  c.refused_in_a_row = 0;
  --counters_.clients;
  if (slow) ++counters_.clients_dropped;
}

void TcpServerSink::send_to(Client& c, std::span<const std::uint8_t> bytes) noexcept {
  ssize_t n;
  do {
    n = ::send(c.fd, bytes.data(), bytes.size(), kSendFlags);
  } while (n < 0 && errno == EINTR);
  if (n == static_cast<ssize_t>(bytes.size())) {
    counters_.bytes_sent += bytes.size();
    c.refused_in_a_row = 0;
    return;
  }
  if (n > 0) {  // part of a message: the rest cannot follow without cutting the stream
    counters_.bytes_sent += static_cast<std::uint64_t>(n);
    counters_.bytes_dropped += bytes.size() - static_cast<std::size_t>(n);
    close_client(c, true);
    return;
  }
  counters_.bytes_dropped += bytes.size();
  if (n < 0 && errno != EAGAIN) {
    close_client(c, false);  // gone (EPIPE, ECONNRESET)
  } else if (++c.refused_in_a_row >= kMaxRefusedInARow) {
    close_client(c, true);
  }
}

WriteResult TcpServerSink::write(std::span<const std::uint8_t> bytes) noexcept {
  if (fd_ < 0) return {Status::Disconnected, 0};
  accept_pending();
  for (Client& c : clients_)
    if (c.fd >= 0) send_to(c, bytes);
  return {Status::Ok, bytes.size()};
}

ReadResult TcpServerSink::read(std::span<std::uint8_t> into) noexcept {
  if (fd_ < 0) return {Status::Disconnected, 0};
  accept_pending();
  for (Client& c : clients_) {
    if (c.fd < 0) continue;
    std::span<std::uint8_t> dst = rx_.free_space();
    if (dst.empty()) break;
    const ssize_t n = ::recv(c.fd, dst.data(), dst.size(), MSG_DONTWAIT);
    if (n > 0) {
      rx_.added(static_cast<std::size_t>(n));
      counters_.bytes_received += static_cast<std::uint64_t>(n);
    } else if (n == 0 || (errno != EAGAIN && errno != EINTR)) {
      close_client(c, false);  // the client closed its side
    }
  }
  return {Status::Ok, rx_.take(into)};
}

// ---- tcp: a client --------------------------------------------------------------------------------
Status TcpClientSink::open(std::string_view host, std::uint16_t port) noexcept {
  detail::close_fd(fd_);
  error_.clear();
  if (const Status s = make_endpoint(host, port, ep_, error_); s != Status::Ok) return s;
  (void)start_connect();  // a server that is not there yet: write() says so, the caller reopens
  return Status::Ok;
}

Status TcpClientSink::reopen() noexcept { return start_connect(); }

Status TcpClientSink::start_connect() noexcept {
  detail::close_fd(fd_);
  state_ = State::Down;
  counters_.clients = 0;
  rx_.clear();
  const int fd = new_socket(ep_.addr.ss_family, SOCK_STREAM);
  if (fd < 0) return fail(status_from_errno(errno), "tcp socket for", errno);
  const int one = 1;
  (void)::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  int r;
  do {
    r = ::connect(fd, reinterpret_cast<const sockaddr*>(&ep_.addr), ep_.len);
  } while (r != 0 && errno == EINTR);
  if (r != 0 && errno != EINPROGRESS) {
    const int e = errno;
    ::close(fd);
    return fail(Status::Disconnected, "tcp connect", e);
  }
  fd_ = fd;
  state_ = r == 0 ? State::Connected : State::Connecting;
  if (state_ == State::Connected) {
    counters_.clients = 1;
    ++counters_.clients_seen;
  }
  return Status::Ok;
}

bool TcpClientSink::finish_connect() noexcept {
  pollfd p{fd_, POLLOUT, 0};
  if (::poll(&p, 1, 0) <= 0) return false;  // still connecting
  int e = 0;
  socklen_t len = sizeof e;
  if (::getsockopt(fd_, SOL_SOCKET, SO_ERROR, &e, &len) != 0) e = errno;
  if (e != 0) {
    (void)lost("tcp connect", e);
    return false;
  }
  state_ = State::Connected;
  counters_.clients = 1;
  ++counters_.clients_seen;
  return true;
}

WriteResult TcpClientSink::lost(const char* what, int e) noexcept {
  detail::close_fd(fd_);
  state_ = State::Down;
  counters_.clients = 0;
  if (e != 0) {
    fail(Status::Disconnected, what, e);
  } else {
    error_.set(Status::Disconnected, what, ep_.text, 0, "the connection ended");
  }
  return {Status::Disconnected, 0};
}

WriteResult TcpClientSink::write(std::span<const std::uint8_t> bytes) noexcept {
  if (state_ == State::Connecting && !finish_connect()) {
    if (state_ == State::Down) {
      counters_.bytes_dropped += bytes.size();
      return {Status::Disconnected, 0};
    }
    counters_.bytes_dropped += bytes.size();  // not connected yet: not waited for
    return {Status::Ok, bytes.size()};
  }
  if (state_ != State::Connected) {
    if (error_.status == Status::Ok) fail(Status::Disconnected, "tcp write", ENOTCONN);
    counters_.bytes_dropped += bytes.size();
    return {Status::Disconnected, 0};
  }
  ssize_t n;
  do {
    n = ::send(fd_, bytes.data(), bytes.size(), kSendFlags);
  } while (n < 0 && errno == EINTR);
  if (n == static_cast<ssize_t>(bytes.size())) {
    counters_.bytes_sent += bytes.size();
    return {Status::Ok, bytes.size()};
  }
  if (n < 0 && errno == EAGAIN) {
    counters_.bytes_dropped += bytes.size();  // the server does not read: not waited for
    return {Status::Ok, bytes.size()};
  }
  const int e = n < 0 ? errno : EPIPE;
  if (n > 0) counters_.bytes_sent += static_cast<std::uint64_t>(n);
  counters_.bytes_dropped += bytes.size() - static_cast<std::size_t>(n > 0 ? n : 0);
  // Part of a message (the stream is cut: connect again) or the connection failed.
  return lost(n > 0 ? "tcp write (part of a message taken: reconnecting)" : "tcp write", n > 0 ? 0 : e);
}

ReadResult TcpClientSink::read(std::span<std::uint8_t> into) noexcept {
  if (state_ == State::Connecting) (void)finish_connect();
  if (state_ != State::Connected) return {Status::Disconnected, 0};
  if (into.empty()) return {};
  ssize_t n;
  do {
    n = ::recv(fd_, into.data(), into.size(), MSG_DONTWAIT);
  } while (n < 0 && errno == EINTR);
  if (n > 0) {
    counters_.bytes_received += static_cast<std::uint64_t>(n);
    return {Status::Ok, static_cast<std::size_t>(n)};
  }
  if (n < 0 && errno == EAGAIN) return {};
  (void)lost("tcp read (the server closed the connection)", n < 0 ? errno : 0);
  return {Status::Disconnected, 0};
}

}  // namespace ahrs::hal
