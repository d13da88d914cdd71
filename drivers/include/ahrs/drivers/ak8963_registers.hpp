// AK8963 magnetometer register map (the die inside the MPU-9250), conversion constants and timing.
// Source: ../shared/design/MPU9250_REFERENCE.md §3, §4, §5.3, §6.6 (AKM datasheet MS1356-E-02).
#pragma once

#include <cstdint>

#include "ahrs/drivers/register_field.hpp"

namespace ahrs::drivers::ak8963 {

enum class Register : std::uint8_t {
  WIA = 0x00,
  INFO = 0x01,
  ST1 = 0x02,
  HXL = 0x03,
  HXH = 0x04,
  HYL = 0x05,
  HYH = 0x06,
  HZL = 0x07,
  HZH = 0x08,
  ST2 = 0x09,
  CNTL1 = 0x0A,
  CNTL2 = 0x0B,
  ASTC = 0x0C,
  TS1 = 0x0D,
  TS2 = 0x0E,
  I2CDIS = 0x0F,
  ASAX = 0x10,
  ASAY = 0x11,
  ASAZ = 0x12,
  RSV = 0x13,
};
[[nodiscard]] constexpr std::uint8_t addr(Register r) noexcept { return static_cast<std::uint8_t>(r); }
inline constexpr std::uint8_t kRegisterCount = 0x14;

namespace ST1 {
inline constexpr std::uint8_t DOR = bit(1);
inline constexpr std::uint8_t DRDY = bit(0);
}  // namespace ST1
namespace ST2 {
inline constexpr std::uint8_t BITM = bit(4);
inline constexpr std::uint8_t HOFL = bit(3);
}  // namespace ST2
namespace CNTL1 {
inline constexpr std::uint8_t BIT = bit(4);  // 1 = 16-bit output
inline constexpr Field MODE{0, 4};
}  // namespace CNTL1
namespace CNTL2 {
inline constexpr std::uint8_t SRST = bit(0);
}  // namespace CNTL2
namespace ASTC {
inline constexpr std::uint8_t SELF = bit(6);
}  // namespace ASTC

enum class Mode : std::uint8_t {
  PowerDown = 0x0,
  Single = 0x1,
  Continuous1 = 0x2,  // 8 Hz
  ExternalTrigger = 0x4,
  Continuous2 = 0x6,  // 100 Hz
  SelfTest = 0x8,
  FuseRom = 0xF,
};

inline constexpr std::uint8_t kWia = 0x48;
inline constexpr std::uint8_t kI2cAddress = 0x0C;
inline constexpr std::uint8_t kI2cDisableCode = 0x1B;  // written to I2CDIS kills the I2C port

// Auto-increment windows (§3): 0x00..0x0C wraps to 0x00; 0x10..0x12 wraps to 0x10.
inline constexpr std::uint8_t kWindow1First = 0x00;
inline constexpr std::uint8_t kWindow1Last = 0x0C;
inline constexpr std::uint8_t kWindow2First = 0x10;
inline constexpr std::uint8_t kWindow2Last = 0x12;

// Conversions (§4, D10).
inline constexpr float kUtPerLsb16 = 0.15f;
inline constexpr float kUtPerLsb14 = 0.6f;
inline constexpr std::int16_t kMaxCode16 = 32760;
inline constexpr std::int16_t kMaxCode14 = 8190;
inline constexpr float kOverflowSum_uT = 4912.0f;  // HOFL if |X|+|Y|+|Z| >= 4912 uT (§6.6)
// ASA: H_adj = H * (ASA + 128) / 256.
inline constexpr float kAsaOffset = 128.0f;
inline constexpr float kAsaDivisor = 256.0f;

// Timing (§5.3, §6.6).
inline constexpr std::int64_t kContinuous2Period_ns = 10'000'000;  // 100 Hz
inline constexpr std::int64_t kContinuous1Period_ns = 125'000'000;  // 8 Hz
inline constexpr std::int64_t kMeasurementTime_ns = 7'200'000;      // 7.2 ms typical
inline constexpr std::int64_t kModeChangeWait_ns = 1'000'000;       // >= 100 us; D17 says >= 1 ms
inline constexpr std::int64_t kSoftResetWait_ns = 1'000'000;        // SRST duration undocumented

// Self-test limits after ASA (§6.7), 16-bit.
inline constexpr float kSelfTestXYMax16 = 200.0f;
inline constexpr float kSelfTestZMin16 = -3200.0f;
inline constexpr float kSelfTestZMax16 = -800.0f;

}  // namespace ahrs::drivers::ak8963
