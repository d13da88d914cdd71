// A serial byte sink: termios tty, pty, stdout or a regular file.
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

class ByteSink {
 public:
  virtual ~ByteSink() = default;
  // Non-blocking write. Never blocks the loop; reports how much was taken.
  [[nodiscard]] virtual WriteResult write(std::span<const std::uint8_t> bytes) noexcept = 0;
  // Closes and opens the device again (after a disconnect, or on SIGHUP). Ok when it is back.
  [[nodiscard]] virtual Status reopen() noexcept = 0;
  // Flushes buffered data to the device (files), no-op for ttys.
  [[nodiscard]] virtual Status flush() noexcept { return Status::Ok; }
  [[nodiscard]] virtual bool is_open() const noexcept = 0;
  [[nodiscard]] virtual const ErrorInfo& last_error() const noexcept = 0;
};

}  // namespace ahrs::hal
