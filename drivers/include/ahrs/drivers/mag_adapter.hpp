// How the MPU-9250 driver reaches the AK8963: a small adapter, so the magnetometer logic never
// talks to a bus directly.
//   MasterMagAdapter: through the MPU-9250's internal I2C master, single transfers on SLV4
//                     (works on I2C and SPI hosts). Periodic reads use SLV0 (set up by Mpu9250).
//   BypassMagAdapter: direct to the AK8963 at 0x0C on the host I2C bus (INT_PIN_CFG.BYPASS_EN = 1,
//                     USER_CTRL.I2C_MST_EN = 0; I2C hosts only). Periodic reads are host reads.
// One-shot transfers are asynchronous: begin_*(), then poll() until it stops returning NoData.
#pragma once

#include <cstdint>
#include <span>

#include "ahrs/hal/register_bus.hpp"
#include "ahrs/hal/status.hpp"

namespace ahrs::drivers {

enum class MagPath : std::uint8_t { InternalMaster, Bypass };

class MagAdapter {
 public:
  virtual ~MagAdapter() = default;
  [[nodiscard]] virtual MagPath path() const noexcept = 0;
  // Starts one AK8963 register write / single-byte read.
  [[nodiscard]] virtual hal::Status begin_write(std::uint8_t ak_reg, std::uint8_t value) noexcept = 0;
  [[nodiscard]] virtual hal::Status begin_read(std::uint8_t ak_reg) noexcept = 0;
  // Ok: the transfer finished (`value` = byte read); NoData: not yet; Nack / BusError: failed.
  [[nodiscard]] virtual hal::Status poll(std::uint8_t& value) noexcept = 0;
  // Bypass only: reads `out.size()` bytes from `ak_reg` directly (the periodic ST1..ST2 read).
  [[nodiscard]] virtual hal::Status read_block(std::uint8_t ak_reg, std::span<std::uint8_t> out) noexcept = 0;
  // The I2C_MST_DLY value the master must keep in I2C_SLV4_CTRL (master only; ignored by bypass).
  virtual void set_master_delay(std::uint8_t dly) noexcept { (void)dly; }
  [[nodiscard]] virtual const hal::ErrorInfo& last_error() const noexcept = 0;
  // Host-bus transfers that failed and were repeated inside the adapter (idempotent ones only).
  [[nodiscard]] virtual std::uint32_t glitches() const noexcept { return 0; }
  // True when the last poll() failed because the AK8963 itself did not acknowledge (SLV4_NACK).
  [[nodiscard]] virtual bool slave_nacked() const noexcept { return false; }
};

class MasterMagAdapter final : public MagAdapter {
 public:
  explicit MasterMagAdapter(hal::RegisterBus& mpu_bus) noexcept : bus_(mpu_bus) {}
  [[nodiscard]] MagPath path() const noexcept override { return MagPath::InternalMaster; }
  [[nodiscard]] hal::Status begin_write(std::uint8_t ak_reg, std::uint8_t value) noexcept override;
  [[nodiscard]] hal::Status begin_read(std::uint8_t ak_reg) noexcept override;
  [[nodiscard]] hal::Status poll(std::uint8_t& value) noexcept override;
  [[nodiscard]] hal::Status read_block(std::uint8_t, std::span<std::uint8_t>) noexcept override {
    return err_.set(hal::Status::Unsupported, "ak8963", "master", 0, "block reads go through SLV0");
  }
  void set_master_delay(std::uint8_t dly) noexcept override { dly_ = dly; }
  [[nodiscard]] const hal::ErrorInfo& last_error() const noexcept override { return err_; }
  [[nodiscard]] std::uint32_t glitches() const noexcept override { return glitches_; }
  [[nodiscard]] bool slave_nacked() const noexcept override { return slave_nacked_; }

 private:
  hal::Status start(std::uint8_t addr, std::uint8_t ak_reg) noexcept;
  hal::Status write(std::uint8_t reg, std::uint8_t v) noexcept;  // with retries (idempotent)
  hal::RegisterBus& bus_;
  std::uint32_t glitches_ = 0;
  bool slave_nacked_ = false;
  hal::ErrorInfo err_{};
  std::uint8_t dly_ = 0;
  bool reading_ = false;
  std::uint8_t reg_ = 0;
};

class BypassMagAdapter final : public MagAdapter {
 public:
  explicit BypassMagAdapter(hal::RegisterBus& ak_bus) noexcept : bus_(ak_bus) {}
  [[nodiscard]] MagPath path() const noexcept override { return MagPath::Bypass; }
  [[nodiscard]] hal::Status begin_write(std::uint8_t ak_reg, std::uint8_t value) noexcept override;
  [[nodiscard]] hal::Status begin_read(std::uint8_t ak_reg) noexcept override;
  [[nodiscard]] hal::Status poll(std::uint8_t& value) noexcept override;
  [[nodiscard]] hal::Status read_block(std::uint8_t ak_reg, std::span<std::uint8_t> out) noexcept override;
  [[nodiscard]] const hal::ErrorInfo& last_error() const noexcept override { return err_; }

 private:
  hal::Status fail(hal::Status s, std::uint8_t ak_reg) noexcept;
  hal::RegisterBus& bus_;
  hal::ErrorInfo err_{};
  hal::Status result_ = hal::Status::Ok;
  std::uint8_t value_ = 0;
};

}  // namespace ahrs::drivers
