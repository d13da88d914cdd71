// A register bus: what the MPU-9250 driver needs from I2C, SPI or the simulated chip.
#pragma once

#include <cstdint>
#include <span>

#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

// Which clock a transfer may use. On SPI the MPU-9250 allows at most 1 MHz for register
// writes and configuration reads, and up to 20 MHz for reading the sensor and interrupt
// registers; an I2C backend ignores the hint.
enum class Speed : std::uint8_t { Config, SensorRead };

enum class BusKind : std::uint8_t { I2c, Spi, Simulated };

class RegisterBus {
 public:
  virtual ~RegisterBus() = default;

  // Reads out.size() bytes starting at register `reg` (one combined write-then-read on I2C,
  // one full-duplex transfer with the read flag on SPI). The chip auto-increments the address.
  [[nodiscard]] virtual Status read(std::uint8_t reg, std::span<std::uint8_t> out,
                                    Speed speed = Speed::Config) noexcept = 0;

  // Writes one register.
  [[nodiscard]] virtual Status write(std::uint8_t reg, std::uint8_t value) noexcept = 0;

  // Context of the last failure (device path, errno text).
  [[nodiscard]] virtual const ErrorInfo& last_error() const noexcept = 0;

  [[nodiscard]] virtual BusKind kind() const noexcept = 0;
};

}  // namespace ahrs::hal
