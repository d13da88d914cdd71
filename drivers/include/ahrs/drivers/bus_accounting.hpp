// A RegisterBus decorator that counts transfers and bytes, and the wire time they cost.
//
// Wire model (bits actually clocked, no software gaps):
//   I2C read of n bytes : S + addr/W + ACK + reg + ACK + Sr + addr/R + ACK + n x (8 + ACK) + P
//                         = 30 + 9 n bit times;   I2C write of one register: 29 bit times.
//   SPI read of n bytes : (1 + n) x 8 bits at the transfer's speed (Speed::SensorRead = fast clock,
//                         Speed::Config = slow clock);  SPI write: 16 bits at the slow clock.
// These reproduce ../shared/design/ANCHORS.md's physical limits (14 B: 390 us I2C, 120 us SPI 1 MHz).
#pragma once

#include <cstdint>
#include <span>

#include "ahrs/hal/register_bus.hpp"

namespace ahrs::drivers {

struct TransferStats {
  std::uint64_t reads = 0, writes = 0;
  std::uint64_t read_bytes = 0;            // payload bytes read
  std::uint64_t fast_reads = 0;            // reads with Speed::SensorRead
  std::uint64_t fast_read_bytes = 0;
  std::uint64_t failed = 0;

  TransferStats& operator+=(const TransferStats& o) noexcept;
};

class AccountingBus final : public hal::RegisterBus {
 public:
  explicit AccountingBus(hal::RegisterBus& inner) noexcept : inner_(inner) {}
  [[nodiscard]] hal::Status read(std::uint8_t reg, std::span<std::uint8_t> out,
                                 hal::Speed speed = hal::Speed::Config) noexcept override;
  [[nodiscard]] hal::Status write(std::uint8_t reg, std::uint8_t value) noexcept override;
  [[nodiscard]] const hal::ErrorInfo& last_error() const noexcept override { return inner_.last_error(); }
  [[nodiscard]] hal::BusKind kind() const noexcept override { return inner_.kind(); }

  [[nodiscard]] const TransferStats& stats() const noexcept { return stats_; }
  void reset_stats() noexcept { stats_ = {}; }

 private:
  hal::RegisterBus& inner_;
  TransferStats stats_{};
};

struct BusClocks {
  double i2c_hz = 400e3;
  double spi_config_hz = 1e6;   // PS: 1 MHz for writes and configuration reads
  // The driver's default sensor-read clock (ahrs run --spi-read-hz; PS: at most 20 MHz, PX4 and
  // ArduPilot read at 10-11 MHz).
  double spi_sensor_hz = 10e6;
};

struct WireTime {
  double i2c_us = 0.0;            // per sample
  double spi_us = 0.0;            // per sample, fast sensor reads
  double spi_slow_us = 0.0;       // per sample, everything at the slow clock
  double i2c_max_rate_hz = 0.0;   // 1 / i2c_us
  double spi_max_rate_hz = 0.0;
  double spi_slow_max_rate_hz = 0.0;
};

// Wire time of the transfers in `total`, divided over `samples` samples.
[[nodiscard]] WireTime wire_time_per_sample(const TransferStats& total, std::uint64_t samples,
                                            const BusClocks& clocks = {}) noexcept;

}  // namespace ahrs::drivers
