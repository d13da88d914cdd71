#include "ahrs/drivers/mag_adapter.hpp"

#include <cstdio>

#include "ahrs/drivers/ak8963_registers.hpp"
#include "ahrs/drivers/mpu9250_registers.hpp"

namespace ahrs::drivers {

namespace m = mpu9250;
using hal::Status;

namespace {
constexpr int kRetries = 2;  // extra attempts for an idempotent transfer
bool glitch(Status s) { return s == Status::BusError || s == Status::Nack; }
}  // namespace

Status MasterMagAdapter::write(std::uint8_t reg, std::uint8_t v) noexcept {
  Status s = bus_.write(reg, v);
  for (int i = 0; i < kRetries && glitch(s); ++i) {
    ++glitches_;
    s = bus_.write(reg, v);
  }
  return s;
}

Status MasterMagAdapter::start(std::uint8_t addr, std::uint8_t ak_reg) noexcept {
  Status s = write(m::addr(m::Register::I2C_SLV4_ADDR), addr);
  if (s == Status::Ok) s = write(m::addr(m::Register::I2C_SLV4_REG), ak_reg);
  if (s != Status::Ok) return err_.set(s, "ak8963 via SLV4", "I2C_SLV4_ADDR/REG", 0, bus_.last_error().message);
  return Status::Ok;
}

Status MasterMagAdapter::begin_write(std::uint8_t ak_reg, std::uint8_t value) noexcept {
  reading_ = false;
  reg_ = ak_reg;
  Status s = start(static_cast<std::uint8_t>(m::I2C_SLV_ADDR::ID.put(ak8963::kI2cAddress)), ak_reg);
  if (s != Status::Ok) return s;
  s = write(m::addr(m::Register::I2C_SLV4_DO), value);  // DO before EN (RM §4.17)
  if (s == Status::Ok)
    s = write(m::addr(m::Register::I2C_SLV4_CTRL),
                   static_cast<std::uint8_t>(m::I2C_SLV4_CTRL::I2C_SLV4_EN | m::I2C_SLV4_CTRL::I2C_MST_DLY.put(dly_)));
  if (s != Status::Ok) return err_.set(s, "ak8963 via SLV4", "I2C_SLV4_DO/CTRL", 0, bus_.last_error().message);
  return Status::Ok;
}

Status MasterMagAdapter::begin_read(std::uint8_t ak_reg) noexcept {
  reading_ = true;
  reg_ = ak_reg;
  Status s = start(static_cast<std::uint8_t>(m::I2C_SLV_ADDR::RNW | m::I2C_SLV_ADDR::ID.put(ak8963::kI2cAddress)),
                   ak_reg);
  if (s != Status::Ok) return s;
  s = write(m::addr(m::Register::I2C_SLV4_CTRL),
                 static_cast<std::uint8_t>(m::I2C_SLV4_CTRL::I2C_SLV4_EN | m::I2C_SLV4_CTRL::I2C_MST_DLY.put(dly_)));
  if (s != Status::Ok) return err_.set(s, "ak8963 via SLV4", "I2C_SLV4_CTRL", 0, bus_.last_error().message);
  return Status::Ok;
}

Status MasterMagAdapter::poll(std::uint8_t& value) noexcept {
  slave_nacked_ = false;
  std::uint8_t st = 0;
  // One read: DONE and NACK are both cleared by it, so both are checked here (reference §6.2).
  Status s = bus_.read(m::addr(m::Register::I2C_MST_STATUS), std::span<std::uint8_t>(&st, 1));
  if (s != Status::Ok) return err_.set(s, "ak8963 via SLV4", "I2C_MST_STATUS", 0, bus_.last_error().message);
  if (st & m::I2C_MST_STATUS::I2C_SLV4_NACK) {
    slave_nacked_ = true;
    char d[80];
    std::snprintf(d, sizeof d, "AK8963 (0x0C) did not acknowledge the %s of register 0x%02X (SLV4_NACK)",
                  reading_ ? "read" : "write", reg_);
    return err_.set(Status::Nack, "ak8963 via SLV4", "I2C_MST_STATUS", 0, d);
  }
  if (!(st & m::I2C_MST_STATUS::I2C_SLV4_DONE)) return Status::NoData;
  if (reading_) {
    s = bus_.read(m::addr(m::Register::I2C_SLV4_DI), std::span<std::uint8_t>(&value, 1));
    for (int i = 0; i < kRetries && glitch(s); ++i) {  // I2C_SLV4_DI is not read-clear
      ++glitches_;
      s = bus_.read(m::addr(m::Register::I2C_SLV4_DI), std::span<std::uint8_t>(&value, 1));
    }
    if (s != Status::Ok) return err_.set(s, "ak8963 via SLV4", "I2C_SLV4_DI", 0, bus_.last_error().message);
  }
  return Status::Ok;
}

Status BypassMagAdapter::fail(Status s, std::uint8_t ak_reg) noexcept {
  char d[100];
  std::snprintf(d, sizeof d, "register 0x%02X: %.80s", ak_reg, bus_.last_error().message);
  return err_.set(s, "ak8963 bypass", "0x0C", 0, d);
}

Status BypassMagAdapter::begin_write(std::uint8_t ak_reg, std::uint8_t value) noexcept {
  result_ = bus_.write(ak_reg, value);
  if (result_ != Status::Ok) return fail(result_, ak_reg);
  return Status::Ok;
}

Status BypassMagAdapter::begin_read(std::uint8_t ak_reg) noexcept {
  result_ = bus_.read(ak_reg, std::span<std::uint8_t>(&value_, 1));
  if (result_ != Status::Ok) return fail(result_, ak_reg);
  return Status::Ok;
}

Status BypassMagAdapter::poll(std::uint8_t& value) noexcept {
  value = value_;
  return result_;
}

Status BypassMagAdapter::read_block(std::uint8_t ak_reg, std::span<std::uint8_t> out) noexcept {
  const Status s = bus_.read(ak_reg, out, hal::Speed::SensorRead);
  if (s != Status::Ok) return fail(s, ak_reg);
  return Status::Ok;
}

}  // namespace ahrs::drivers
