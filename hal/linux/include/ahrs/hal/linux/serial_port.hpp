// ByteSink over a termios tty or pty: raw 8N1 (cfmakeraw, CS8, no parity, 1 stop bit, CLOCAL,
// CREAD, no RTS/CTS and no XON/XOFF flow control, VMIN = VTIME = 0), configurable baud from a
// fixed set, opened O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC. The settings are read back
// with tcgetattr after tcsetattr and must match.
//
//  * write(): never blocks. Ok when every byte was taken; ShortWrite with `written` when the
//    output queue is full (EAGAIN or a partial write); Disconnected on EIO / EPIPE / ENXIO /
//    ENODEV or POLLHUP (pty peer closed, USB adapter unplugged). After a disconnect the fd is
//    closed (so the kernel can free the device node) and write() keeps returning Disconnected
//    with written = 0 until reopen() succeeds.
//  * read(): never blocks. Ok with `got` bytes (0 when nothing arrived: EAGAIN); Disconnected
//    (and the fd closed, as for write()) on EIO / ENXIO / ENODEV or a hangup (a pty whose peer
//    closed reads EIO). Bytes read are counted in bytes_read.
//  * reopen(): closes and opens the same path with the same baud (works after the node
//    disappears and comes back); NotFound while it is missing.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "ahrs/hal/byte_sink.hpp"
#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

struct SerialCounters {
  std::uint64_t bytes_written = 0;
  std::uint64_t short_writes = 0;
  std::uint64_t disconnects = 0;
  std::uint64_t reopens = 0;  // successful reopen() calls
  std::uint64_t bytes_read = 0;
};

class SerialPort final : public ByteSink {
 public:
  static constexpr std::uint32_t kDefaultBaud = 115200;
  static constexpr std::size_t kMaxPathBytes = 128;

  SerialPort() noexcept = default;
  ~SerialPort() override;
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;

  [[nodiscard]] Status open(std::string_view path, std::uint32_t baud = kDefaultBaud) noexcept;
  void close() noexcept;

  [[nodiscard]] WriteResult write(std::span<const std::uint8_t> bytes) noexcept override;
  [[nodiscard]] Status reopen() noexcept override;
  [[nodiscard]] ReadResult read(std::span<std::uint8_t> into) noexcept override;
  [[nodiscard]] bool is_open() const noexcept override { return fd_ >= 0; }
  [[nodiscard]] const ErrorInfo& last_error() const noexcept override { return error_; }

  [[nodiscard]] std::string_view path() const noexcept { return path_; }
  [[nodiscard]] std::uint32_t baud() const noexcept { return baud_; }
  [[nodiscard]] const SerialCounters& counters() const noexcept { return counters_; }
  // The open file descriptor (-1 when closed), e.g. for tcgetattr in tests.
  [[nodiscard]] int native_handle() const noexcept { return fd_; }

  [[nodiscard]] static bool baud_supported(std::uint32_t baud) noexcept;
  // "9600 19200 ... 4000000", for messages and --help texts.
  [[nodiscard]] static std::string_view supported_bauds() noexcept;

 private:
  Status open_current() noexcept;
  WriteResult disconnected(std::size_t written, int e, const char* why) noexcept;

  int fd_ = -1;
  std::uint32_t baud_ = kDefaultBaud;
  char path_[kMaxPathBytes] = {};
  SerialCounters counters_{};
  ErrorInfo error_{};
};

}  // namespace ahrs::hal
