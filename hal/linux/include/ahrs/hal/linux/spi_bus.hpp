// RegisterBus over Linux spidev (/dev/spidevB.C).
//
//  * open(): the node must be a character device; SPI mode 3 and 8 bits per word are written
//    and read back (a mismatch is WrongDevice); speeds are validated first; the device default
//    speed (SPI_IOC_WR_MAX_SPEED_HZ) is set to config_hz.
//  * per-transfer speed (spi_ioc_transfer.speed_hz): Speed::Config transfers (every write, and
//    configuration reads) use config_hz (MPU-9250: at most 1 MHz); Speed::SensorRead reads use
//    sensor_read_hz (MPU-9250: at most 20 MHz, sensor and interrupt registers only). Speeds of
//    0 or above those limits are rejected with InvalidArgument.
//  * read(reg, out): one full-duplex transfer of 1 + N bytes, tx = {reg | 0x80, 0...}; the
//    first received byte (clocked while the address went out) is dropped. 1..512 bytes.
//  * write(reg, value): one transfer {reg & 0x7F, value} at config_hz.
//  * registers above 0x7F are rejected (bit 7 is the read flag).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "ahrs/hal/linux/ioctl_hook.hpp"
#include "ahrs/hal/register_bus.hpp"
#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

struct SpiConfig {
  std::uint32_t config_hz = 1'000'000;        // writes and Speed::Config reads [Hz], <= 1 MHz
  std::uint32_t sensor_read_hz = 10'000'000;  // Speed::SensorRead reads [Hz], <= 20 MHz (PX4: ~10)
};

class SpiBus final : public RegisterBus {
 public:
  static constexpr std::uint32_t kMaxConfigHz = 1'000'000;       // MPU-9250 register access
  static constexpr std::uint32_t kMaxSensorReadHz = 20'000'000;  // MPU-9250 sensor reads
  static constexpr std::uint8_t kReadFlag = 0x80;
  static constexpr std::uint8_t kMode = 3;  // CPOL = 1, CPHA = 1
  static constexpr std::uint8_t kBitsPerWord = 8;
  static constexpr std::size_t kMaxReadBytes = 512;
  static constexpr std::size_t kMaxPathBytes = 128;

  explicit SpiBus(IoctlFn ioctl_fn = &system_ioctl) noexcept;
  ~SpiBus() override;
  SpiBus(const SpiBus&) = delete;
  SpiBus& operator=(const SpiBus&) = delete;

  // "/dev/spidev<bus>.<chip_select>".
  [[nodiscard]] Status open(int bus, int chip_select, const SpiConfig& config = {}) noexcept;
  [[nodiscard]] Status open(std::string_view device_path, const SpiConfig& config = {}) noexcept;
  void close() noexcept;
  [[nodiscard]] bool is_open() const noexcept { return fd_ >= 0; }

  [[nodiscard]] Status read(std::uint8_t reg, std::span<std::uint8_t> out,
                            Speed speed = Speed::Config) noexcept override;
  [[nodiscard]] Status write(std::uint8_t reg, std::uint8_t value) noexcept override;
  [[nodiscard]] const ErrorInfo& last_error() const noexcept override { return error_; }
  [[nodiscard]] BusKind kind() const noexcept override { return BusKind::Spi; }

  [[nodiscard]] std::string_view path() const noexcept { return path_; }
  [[nodiscard]] const SpiConfig& config() const noexcept { return config_; }

  // InvalidArgument (with a message in `err`) when a speed is 0 or above the MPU-9250 limit.
  [[nodiscard]] static Status validate(const SpiConfig& config, ErrorInfo& err) noexcept;

 private:
  Status transfer(std::size_t len, std::uint32_t speed_hz, const char* op, std::uint8_t reg) noexcept;

  IoctlFn ioctl_;
  int fd_ = -1;
  SpiConfig config_{};
  char path_[kMaxPathBytes] = {};
  std::uint8_t tx_[1 + kMaxReadBytes] = {};
  std::uint8_t rx_[1 + kMaxReadBytes] = {};
  ErrorInfo error_{};
};

}  // namespace ahrs::hal
