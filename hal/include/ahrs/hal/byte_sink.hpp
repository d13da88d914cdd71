// A byte sink: termios tty, pty, stdout, a regular file or a socket; some also carry replies (read()).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

struct WriteResult {
  Status status = Status::Ok;  // Ok (all written), ShortWrite (written < size), Disconnected, ...
  std::size_t written = 0;     // bytes accepted by the device
};

struct ReadResult {
  Status status = Status::Ok;
  std::size_t got = 0;
};

// What the receivers of a sink that sends to several peers got (a TCP server's clients, the UDP
// peers of a listening socket, a UDP destination): a message counts once per receiver.
struct FanoutCounters {
  std::uint64_t bytes_sent = 0;       // bytes the OS took, summed over the receivers
  std::uint64_t bytes_dropped = 0;    // bytes of messages a receiver did not get (full, refused, gone)
  std::uint32_t clients = 0;          // receivers now (connected clients, peers heard lately, 1 for udp)
  std::uint64_t clients_seen = 0;     // receivers ever (accepted connections, new peers)
  std::uint64_t clients_dropped = 0;  // receivers closed because they did not read (a slow TCP client)
  std::uint64_t bytes_received = 0;   // bytes read from the receivers (read())
};

class ByteSink {
 public:
  virtual ~ByteSink() = default;
  // Non-blocking write. Never blocks the loop; reports how much was taken.
  [[nodiscard]] virtual WriteResult write(std::span<const std::uint8_t> bytes) noexcept = 0;
  // Closes and opens the device again (after a disconnect, or on SIGHUP). Ok when it is back.
  [[nodiscard]] virtual Status reopen() noexcept = 0;
  // Non-blocking read of bytes that arrived from the peer(s) (e.g. MAVLink from a ground
  // station). Never blocks. Default: nothing arrives.
  [[nodiscard]] virtual ReadResult read(std::span<std::uint8_t> /*into*/) noexcept { return {}; }
  // Flushes buffered data to the device (files), no-op for ttys.
  [[nodiscard]] virtual Status flush() noexcept { return Status::Ok; }
  // After a ShortWrite: waits until the device takes bytes again, at most timeout_ns (a signal
  // ends the wait early). Ok (writable, or the device gone: write() tells), Timeout, or a
  // failure. For callers that may block (an output on a virtual clock). Default: Ok at once.
  [[nodiscard]] virtual Status wait_writable(std::int64_t /*timeout_ns*/) noexcept { return Status::Ok; }
  // Bytes write() accepted that are not on the device yet (a file's buffer): lost if the sink is
  // closed while its device refuses them.
  [[nodiscard]] virtual std::size_t pending_bytes() const noexcept { return 0; }
  // The per-receiver counters of a sink that sends to peers (sockets); nullptr for a device or file,
  // whose counts are the loop's (WriteResult).
  [[nodiscard]] virtual const FanoutCounters* fanout() const noexcept { return nullptr; }
  [[nodiscard]] virtual bool is_open() const noexcept = 0;
  [[nodiscard]] virtual const ErrorInfo& last_error() const noexcept = 0;
};

}  // namespace ahrs::hal
