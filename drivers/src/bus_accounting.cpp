#include "ahrs/drivers/bus_accounting.hpp"

namespace ahrs::drivers {

TransferStats& TransferStats::operator+=(const TransferStats& o) noexcept {
  reads += o.reads;
  writes += o.writes;
  read_bytes += o.read_bytes;
  fast_reads += o.fast_reads;
  fast_read_bytes += o.fast_read_bytes;
  failed += o.failed;
  return *this;
}

hal::Status AccountingBus::read(std::uint8_t reg, std::span<std::uint8_t> out, hal::Speed speed) noexcept {
  ++stats_.reads;
  stats_.read_bytes += out.size();
  if (speed == hal::Speed::SensorRead) {
    ++stats_.fast_reads;
    stats_.fast_read_bytes += out.size();
  }
  const hal::Status s = inner_.read(reg, out, speed);
  if (s != hal::Status::Ok) ++stats_.failed;
  return s;
}

hal::Status AccountingBus::write(std::uint8_t reg, std::uint8_t value) noexcept {
  ++stats_.writes;
  const hal::Status s = inner_.write(reg, value);
  if (s != hal::Status::Ok) ++stats_.failed;
  return s;
}

WireTime wire_time_per_sample(const TransferStats& t, std::uint64_t samples, const BusClocks& c) noexcept {
  WireTime w;
  if (samples == 0) return w;
  constexpr double kI2cReadOverheadBits = 30.0;  // S, addr/W+ACK, reg+ACK, Sr, addr/R+ACK, P
  constexpr double kI2cBitsPerByte = 9.0;        // 8 data + ACK/NACK
  constexpr double kI2cWriteBits = 29.0;         // S, addr/W+ACK, reg+ACK, data+ACK, P
  constexpr double kSpiBitsPerByte = 8.0;
  const double n = static_cast<double>(samples);
  const double i2c_bits = static_cast<double>(t.reads) * kI2cReadOverheadBits +
                          static_cast<double>(t.read_bytes) * kI2cBitsPerByte +
                          static_cast<double>(t.writes) * kI2cWriteBits;
  w.i2c_us = i2c_bits / c.i2c_hz * 1e6 / n;
  const double slow_reads = static_cast<double>(t.reads - t.fast_reads);
  const double slow_bytes = static_cast<double>(t.read_bytes - t.fast_read_bytes);
  const double fast_bits = (static_cast<double>(t.fast_reads) + static_cast<double>(t.fast_read_bytes)) * kSpiBitsPerByte;
  const double slow_bits = (slow_reads + slow_bytes) * kSpiBitsPerByte + static_cast<double>(t.writes) * 2.0 * kSpiBitsPerByte;
  w.spi_us = (fast_bits / c.spi_sensor_hz + slow_bits / c.spi_config_hz) * 1e6 / n;
  w.spi_slow_us = ((fast_bits + slow_bits) / c.spi_config_hz) * 1e6 / n;
  w.i2c_max_rate_hz = w.i2c_us > 0.0 ? 1e6 / w.i2c_us : 0.0;
  w.spi_max_rate_hz = w.spi_us > 0.0 ? 1e6 / w.spi_us : 0.0;
  w.spi_slow_max_rate_hz = w.spi_slow_us > 0.0 ? 1e6 / w.spi_slow_us : 0.0;
  return w;
}

}  // namespace ahrs::drivers
