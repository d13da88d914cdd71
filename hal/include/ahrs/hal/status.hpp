// Status codes and error context shared by every HAL interface and backend.
//
// Rules (see docs/architecture.md, "HAL"):
//  * data-path calls return a Status, never throw;
//  * "no data yet" (NoData / Timeout) is never the same value as a failure;
//  * the last failure's context (device path, errno and its text) is kept in a fixed
//    buffer inside the object that failed, so reporting it needs no heap.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>

namespace ahrs::hal {

enum class Status : std::uint8_t {
  Ok = 0,
  NoData,            // nothing new yet; not an error (e.g. non-blocking read with no sample)
  Timeout,           // a wait ended at its deadline without an event; not a bus failure
  ShortWrite,        // a non-blocking write accepted only part of the bytes
  Disconnected,      // the peer or device went away (pty closed, USB unplugged)
  BusError,          // the transfer failed at the bus level (EIO, EREMOTEIO, ...)
  Nack,              // an I2C address or data byte was not acknowledged
  NotFound,          // device path does not exist (ENOENT, ENODEV, ENXIO)
  PermissionDenied,  // EACCES / EPERM
  WrongDevice,       // the path exists but is not the expected kind of device (ENOTTY, EISDIR, ...)
  InvalidArgument,   // bad parameter given by the caller (length, address, speed, ...)
  Unsupported,       // feature not built in or not available on this platform
  IoError,           // any other OS error
};

[[nodiscard]] std::string_view to_string(Status s) noexcept;

// True for the statuses that mean "try again later", not "something failed".
[[nodiscard]] constexpr bool is_transient(Status s) noexcept {
  return s == Status::NoData || s == Status::Timeout || s == Status::ShortWrite;
}

// Context of the last failure of one HAL object. Fixed size, no heap.
struct ErrorInfo {
  Status status = Status::Ok;
  int errno_value = 0;     // 0 when the failure did not come from the OS
  char message[160] = {};  // "open /dev/i2c-99: No such file or directory (errno 2)"

  void clear() noexcept {
    status = Status::Ok;
    errno_value = 0;
    message[0] = '\0';
  }
  // Records a failure: "<what> <path>: <strerror(errno)> (errno N)" when errno_value != 0,
  // "<what> <path>: <detail>" otherwise. Returns `s` so callers can `return err.set(...)`.
  Status set(Status s, std::string_view what, std::string_view path, int errno_value_in,
             std::string_view detail = {}) noexcept;
};

// Maps an errno value to the closest Status.
[[nodiscard]] Status status_from_errno(int errno_value) noexcept;

}  // namespace ahrs::hal
