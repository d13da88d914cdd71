// The AK8963 magnetometer behind an MPU-9250, on top of a MagAdapter (internal master SLV4 or
// bypass). Owns its start-up script, its state, its sensitivity adjustment and its conversion;
// knows nothing of the MPU-9250's registers (Mpu9250 sets up the periodic ST1..ST2 read).
//
// States (PX4's MPU9250_AK8963 runs the same kind of machine, reference §6.6):
//   Off        no magnetometer in use (none configured, or the chip has none: MPU-6500)
//   Init       running the start-up script, one transfer per step(): SRST -> WIA = 0x48 (read again
//              every wia_retry_ns until reset_timeout_ns after SRST: PX4 retries WIA for 1 s, the
//              kernel waits >= 30 ms) -> power-down -> fuse ROM -> ASA x3 -> power-down ->
//              continuous mode 2, 16-bit (>= 1 ms in power-down between modes, AKM §6.3 / D17)
//   Streaming  measuring at 100 Hz; decode() takes the ST1..ST2 blocks; silent() watches them
//   Backoff    the script failed (last_error() says why); begin() again after retry_at()
// step() never blocks: it returns NoData with the time of the next step in `deadline`.
#pragma once

#include <array>
#include <cstdint>

#include "ahrs/drivers/imu_sample.hpp"
#include "ahrs/drivers/mag_adapter.hpp"
#include "ahrs/hal/status.hpp"

namespace ahrs::drivers {

struct Ak8963Timing {
  std::int64_t op_timeout_ns = 50'000'000;        // one SLV4 / bypass transfer
  std::int64_t reset_timeout_ns = 1'000'000'000;  // WIA must answer within this after SRST
  std::int64_t wia_retry_ns = 10'000'000;         // WIA read again this often until then
};

class Ak8963 {
 public:
  enum class State : std::uint8_t { Off, Init, Streaming, Backoff };
  // What decode() found in an ST1..ST2 block.
  enum class Block : std::uint8_t { Old, Fresh, Overflow, NoBitm };

  Ak8963(MagAdapter* io, HealthCounters& health) noexcept : io_(io), health_(health) {}

  [[nodiscard]] bool present() const noexcept { return io_ != nullptr; }
  [[nodiscard]] MagAdapter* io() const noexcept { return io_; }
  [[nodiscard]] State state() const noexcept { return state_; }
  [[nodiscard]] bool streaming() const noexcept { return state_ == State::Streaming; }
  // Starts the script now (state Init). Needs present().
  void begin(std::int64_t now, const Ak8963Timing& t) noexcept;
  // One step of the script. Ok = streaming now; NoData = call again at `deadline`; other = failed
  // (last_error() set; the state stays Init until fail() or begin()).
  [[nodiscard]] hal::Status step(std::int64_t now, std::int64_t& deadline) noexcept;
  // The script failed: wait, begin() again at retry_at().
  void fail(std::int64_t retry_at) noexcept;
  void off() noexcept { state_ = State::Off; }
  // WIA reads repeated while the AK8963 was still in its soft reset (all runs).
  [[nodiscard]] std::uint32_t wia_retries() const noexcept { return wia_retries_; }
  [[nodiscard]] std::int64_t retry_at() const noexcept { return retry_at_; }

  // A new ST1..ST2 block (8 bytes) at `now`; writes the field (accel axes, uT) into `uT` when Fresh.
  [[nodiscard]] Block decode(const std::uint8_t* st1_to_st2, std::int64_t now) noexcept;
  // Sample flags and field for a sample that carries `block` (nullptr: no block this cycle).
  void fill(const std::uint8_t* block, std::int64_t now, ImuSample& out) noexcept;
  // The last measurement is older than `timeout_ns` (only meaningful while Streaming).
  [[nodiscard]] bool silent(std::int64_t now, std::int64_t timeout_ns) const noexcept {
    return now - last_activity_ns_ > timeout_ns;
  }
  void touch(std::int64_t now) noexcept { last_activity_ns_ = now; }
  void forget_block() noexcept { have_block_ = false; }

  [[nodiscard]] const std::array<std::uint8_t, 3>& asa() const noexcept { return asa_; }
  [[nodiscard]] const std::array<float, 3>& asa_scale() const noexcept { return asa_scale_; }
  [[nodiscard]] const hal::ErrorInfo& last_error() const noexcept { return err_; }

 private:
  enum class Phase : std::uint8_t { Begin, Poll, Wait };
  [[nodiscard]] hal::Status step_inner(std::int64_t now, std::int64_t& deadline) noexcept;
  [[nodiscard]] hal::Status begin_op(std::int64_t now, std::int64_t& deadline) noexcept;
  [[nodiscard]] hal::Status poll_op(std::int64_t now, std::int64_t& deadline) noexcept;
  [[nodiscard]] hal::Status check(std::uint8_t v, std::int64_t now, std::int64_t& deadline) noexcept;
  [[nodiscard]] bool retry_glitch(hal::Status s, std::int64_t now, std::int64_t& deadline) noexcept;
  [[nodiscard]] bool wia_again(std::int64_t now, std::int64_t& deadline) noexcept;

  MagAdapter* io_;
  HealthCounters& health_;
  hal::ErrorInfo err_{};
  Ak8963Timing timing_{};
  State state_ = State::Off;
  Phase phase_ = Phase::Begin;
  std::size_t op_ = 0;
  std::int64_t op_deadline_ = 0;
  std::int64_t reset_deadline_ = 0;
  std::int64_t retry_at_ = 0;
  int op_retries_ = 0;
  int poll_glitches_ = 0;
  bool repeat_ = false;  // Wait phase: run the same op again (WIA retry)
  std::uint32_t wia_retries_ = 0;
  std::array<std::uint8_t, 3> asa_{};
  std::array<float, 3> asa_scale_{1.0f, 1.0f, 1.0f};
  std::array<std::uint8_t, 8> last_block_{};
  bool have_block_ = false;
  std::array<float, 3> last_uT_{};
  bool have_value_ = false;
  std::int64_t last_activity_ns_ = 0;
};

}  // namespace ahrs::drivers
