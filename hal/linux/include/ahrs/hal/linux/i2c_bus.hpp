// RegisterBus over Linux i2c-dev (/dev/i2c-N).
//
//  * open(): the device node is opened O_RDWR, must be a character device and must answer
//    I2C_FUNCS with plain-I2C support (I2C_FUNC_I2C, needed for I2C_RDWR); the 7-bit address
//    must be in 0x03..0x77 (0x00-0x02 and 0x78-0x7F are reserved).
//  * read(reg, out): ONE ioctl(I2C_RDWR) with two messages, {addr, write, 1 byte: reg} and
//    {addr, I2C_M_RD, out.size() bytes}, i.e. a combined write-then-read with a repeated start
//    (the MPU-9250 auto-increments the register address). 1..8192 bytes (the i2c-dev limit).
//  * write(reg, value): ONE ioctl(I2C_RDWR) with one 2-byte message {reg, value}.
//  * errors: ENXIO / EREMOTEIO (no ACK) -> Nack; EIO, ETIMEDOUT, EAGAIN (arbitration lost),
//    EBADMSG, EPROTO -> BusError; others via status_from_errno. last_error() names the path,
//    the address, the register and the errno text.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "ahrs/hal/linux/ioctl_hook.hpp"
#include "ahrs/hal/register_bus.hpp"
#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

class I2cBus final : public RegisterBus {
 public:
  static constexpr unsigned kMinAddress = 0x03;
  static constexpr unsigned kMaxAddress = 0x77;
  static constexpr std::size_t kMaxReadBytes = 8192;
  static constexpr std::size_t kMaxPathBytes = 128;

  explicit I2cBus(IoctlFn ioctl_fn = &system_ioctl) noexcept;
  ~I2cBus() override;
  I2cBus(const I2cBus&) = delete;
  I2cBus& operator=(const I2cBus&) = delete;

  // "/dev/i2c-<bus_number>".
  [[nodiscard]] Status open(int bus_number, unsigned address) noexcept;
  [[nodiscard]] Status open(std::string_view device_path, unsigned address) noexcept;
  void close() noexcept;
  [[nodiscard]] bool is_open() const noexcept { return fd_ >= 0; }

  [[nodiscard]] Status read(std::uint8_t reg, std::span<std::uint8_t> out,
                            Speed speed = Speed::Config) noexcept override;
  [[nodiscard]] Status write(std::uint8_t reg, std::uint8_t value) noexcept override;
  [[nodiscard]] const ErrorInfo& last_error() const noexcept override { return error_; }
  [[nodiscard]] BusKind kind() const noexcept override { return BusKind::I2c; }

  [[nodiscard]] std::string_view path() const noexcept { return path_; }
  [[nodiscard]] unsigned address() const noexcept { return address_; }

  // InvalidArgument (with a message in `err`) unless 0x03 <= address <= 0x77.
  [[nodiscard]] static Status validate_address(unsigned address, ErrorInfo& err) noexcept;
  // The Status an errno from an I2C_RDWR transfer maps to (see above).
  [[nodiscard]] static Status transfer_status(int errno_value) noexcept;

 private:
  Status transfer_failed(const char* op, std::uint8_t reg, std::size_t n, int e) noexcept;

  IoctlFn ioctl_;
  int fd_ = -1;
  unsigned address_ = 0;
  char path_[kMaxPathBytes] = {};
  ErrorInfo error_{};
};

}  // namespace ahrs::hal
