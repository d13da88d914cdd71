// Socket helpers for the tests that talk to the program's network sinks on 127.0.0.1 (host only:
// tests that use them skip under qemu-user with SKIP_UNDER_EMULATOR()).
#pragma once

#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <cstdint>

#ifdef AHRS_TEST_UNDER_EMULATOR
#define SKIP_UNDER_EMULATOR() GTEST_SKIP() << "sockets: host only (qemu-user)"
#else
#define SKIP_UNDER_EMULATOR() (void)0
#endif

namespace ahrs::test {

inline sockaddr_in loopback(std::uint16_t port) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  return a;
}

// The local port `fd` is bound to.
inline std::uint16_t port_of(int fd) {
  sockaddr_in a{};
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  return ntohs(a.sin_port);
}

// A UDP socket bound to 127.0.0.1 on a free port; `rcvbuf` > 0 sets SO_RCVBUF [bytes].
inline int udp_bound(int rcvbuf = 0) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  const sockaddr_in a = loopback(0);
  EXPECT_EQ(::bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a), 0);
  if (rcvbuf > 0) setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  return fd;
}

// A TCP socket connected to 127.0.0.1:`port`; `rcvbuf` > 0 sets SO_RCVBUF [bytes] before connecting.
inline int tcp_connect(std::uint16_t port, int rcvbuf = 0) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (rcvbuf > 0) setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  const sockaddr_in a = loopback(port);
  EXPECT_EQ(::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a), 0);
  return fd;
}

}  // namespace ahrs::test
