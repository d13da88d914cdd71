// MPU-9250 / MPU-9255 register map: addresses, every field used by the driver or the simulator,
// conversion constants and timing. Source for every value: ../shared/design/MPU9250_REFERENCE.md
// (section numbers below refer to it; "RM" = register map RM-MPU-9250A-00, "PS" = product spec).
// Shared by the driver (mpu9250.hpp) and the simulated chip (sim_mpu9250.hpp).
#pragma once

#include <array>
#include <cstdint>

#include "ahrs/drivers/register_field.hpp"

namespace ahrs::drivers::mpu9250 {

// Register addresses (reference §2).
enum class Register : std::uint8_t {
  SELF_TEST_X_GYRO = 0x00,
  SELF_TEST_Y_GYRO = 0x01,
  SELF_TEST_Z_GYRO = 0x02,
  SELF_TEST_X_ACCEL = 0x0D,
  SELF_TEST_Y_ACCEL = 0x0E,
  SELF_TEST_Z_ACCEL = 0x0F,
  XG_OFFSET_H = 0x13,
  XG_OFFSET_L = 0x14,
  YG_OFFSET_H = 0x15,
  YG_OFFSET_L = 0x16,
  ZG_OFFSET_H = 0x17,
  ZG_OFFSET_L = 0x18,
  SMPLRT_DIV = 0x19,
  CONFIG = 0x1A,
  GYRO_CONFIG = 0x1B,
  ACCEL_CONFIG = 0x1C,
  ACCEL_CONFIG2 = 0x1D,
  LP_ACCEL_ODR = 0x1E,
  WOM_THR = 0x1F,
  FIFO_EN = 0x23,
  I2C_MST_CTRL = 0x24,
  I2C_SLV0_ADDR = 0x25,
  I2C_SLV0_REG = 0x26,
  I2C_SLV0_CTRL = 0x27,
  I2C_SLV1_ADDR = 0x28,
  I2C_SLV1_REG = 0x29,
  I2C_SLV1_CTRL = 0x2A,
  I2C_SLV2_ADDR = 0x2B,
  I2C_SLV2_REG = 0x2C,
  I2C_SLV2_CTRL = 0x2D,
  I2C_SLV3_ADDR = 0x2E,
  I2C_SLV3_REG = 0x2F,
  I2C_SLV3_CTRL = 0x30,
  I2C_SLV4_ADDR = 0x31,
  I2C_SLV4_REG = 0x32,
  I2C_SLV4_DO = 0x33,
  I2C_SLV4_CTRL = 0x34,
  I2C_SLV4_DI = 0x35,
  I2C_MST_STATUS = 0x36,
  INT_PIN_CFG = 0x37,
  INT_ENABLE = 0x38,
  INT_STATUS = 0x3A,
  ACCEL_XOUT_H = 0x3B,
  ACCEL_XOUT_L = 0x3C,
  ACCEL_YOUT_H = 0x3D,
  ACCEL_YOUT_L = 0x3E,
  ACCEL_ZOUT_H = 0x3F,
  ACCEL_ZOUT_L = 0x40,
  TEMP_OUT_H = 0x41,
  TEMP_OUT_L = 0x42,
  GYRO_XOUT_H = 0x43,
  GYRO_XOUT_L = 0x44,
  GYRO_YOUT_H = 0x45,
  GYRO_YOUT_L = 0x46,
  GYRO_ZOUT_H = 0x47,
  GYRO_ZOUT_L = 0x48,
  EXT_SENS_DATA_00 = 0x49,
  EXT_SENS_DATA_23 = 0x60,
  I2C_SLV0_DO = 0x63,
  I2C_SLV1_DO = 0x64,
  I2C_SLV2_DO = 0x65,
  I2C_SLV3_DO = 0x66,
  I2C_MST_DELAY_CTRL = 0x67,
  SIGNAL_PATH_RESET = 0x68,
  MOT_DETECT_CTRL = 0x69,
  USER_CTRL = 0x6A,
  PWR_MGMT_1 = 0x6B,
  PWR_MGMT_2 = 0x6C,
  FIFO_COUNTH = 0x72,
  FIFO_COUNTL = 0x73,
  FIFO_R_W = 0x74,
  WHO_AM_I = 0x75,
  XA_OFFSET_H = 0x77,
  XA_OFFSET_L = 0x78,
  YA_OFFSET_H = 0x7A,
  YA_OFFSET_L = 0x7B,
  ZA_OFFSET_H = 0x7D,
  ZA_OFFSET_L = 0x7E,
};

[[nodiscard]] constexpr std::uint8_t addr(Register r) noexcept { return static_cast<std::uint8_t>(r); }
inline constexpr std::size_t kRegisterCount = 128;  // 7-bit register address space

// ---- bit fields per register (reference §2) ---------------------------------------------------
namespace CONFIG {
inline constexpr std::uint8_t FIFO_MODE = bit(6);  // 1: when full, new writes are dropped; 0: overwrite
inline constexpr Field EXT_SYNC_SET{3, 3};
inline constexpr Field DLPF_CFG{0, 3};
}  // namespace CONFIG
namespace GYRO_CONFIG {
inline constexpr std::uint8_t XGYRO_CTEN = bit(7);
inline constexpr std::uint8_t YGYRO_CTEN = bit(6);
inline constexpr std::uint8_t ZGYRO_CTEN = bit(5);
inline constexpr Field SELF_TEST{5, 3};  // the three Cten bits together
inline constexpr Field GYRO_FS_SEL{3, 2};
inline constexpr Field FCHOICE_B{0, 2};  // 00 = DLPF in use
}  // namespace GYRO_CONFIG
namespace ACCEL_CONFIG {
inline constexpr std::uint8_t AX_ST_EN = bit(7);
inline constexpr std::uint8_t AY_ST_EN = bit(6);
inline constexpr std::uint8_t AZ_ST_EN = bit(5);
inline constexpr Field SELF_TEST{5, 3};
inline constexpr Field ACCEL_FS_SEL{3, 2};
}  // namespace ACCEL_CONFIG
namespace ACCEL_CONFIG2 {
inline constexpr std::uint8_t ACCEL_FCHOICE_B = bit(3);  // 1 = bypass the accel DLPF (4 kHz)
inline constexpr Field A_DLPFCFG{0, 3};
}  // namespace ACCEL_CONFIG2
namespace FIFO_EN {
inline constexpr std::uint8_t TEMP_OUT = bit(7);
inline constexpr std::uint8_t GYRO_XOUT = bit(6);
inline constexpr std::uint8_t GYRO_YOUT = bit(5);
inline constexpr std::uint8_t GYRO_ZOUT = bit(4);
inline constexpr std::uint8_t ACCEL = bit(3);
inline constexpr std::uint8_t SLV_2 = bit(2);
inline constexpr std::uint8_t SLV_1 = bit(1);
inline constexpr std::uint8_t SLV_0 = bit(0);
}  // namespace FIFO_EN
namespace I2C_MST_CTRL {
inline constexpr std::uint8_t MULT_MST_EN = bit(7);
inline constexpr std::uint8_t WAIT_FOR_ES = bit(6);
inline constexpr std::uint8_t SLV_3_FIFO_EN = bit(5);
inline constexpr std::uint8_t I2C_MST_P_NSR = bit(4);
inline constexpr Field I2C_MST_CLK{0, 4};
inline constexpr std::uint8_t kClk400kHz = 13;  // §5.5
}  // namespace I2C_MST_CTRL
namespace I2C_SLV_ADDR {  // I2C_SLV0..4_ADDR
inline constexpr std::uint8_t RNW = bit(7);
inline constexpr Field ID{0, 7};
}  // namespace I2C_SLV_ADDR
namespace I2C_SLV_CTRL {  // I2C_SLV0..3_CTRL
inline constexpr std::uint8_t EN = bit(7);
inline constexpr std::uint8_t BYTE_SW = bit(6);
inline constexpr std::uint8_t REG_DIS = bit(5);
inline constexpr std::uint8_t GRP = bit(4);
inline constexpr Field LENG{0, 4};
}  // namespace I2C_SLV_CTRL
namespace I2C_SLV4_CTRL {
inline constexpr std::uint8_t I2C_SLV4_EN = bit(7);
inline constexpr std::uint8_t SLV4_DONE_INT_EN = bit(6);
inline constexpr std::uint8_t I2C_SLV4_REG_DIS = bit(5);
inline constexpr Field I2C_MST_DLY{0, 5};
}  // namespace I2C_SLV4_CTRL
namespace I2C_MST_STATUS {
inline constexpr std::uint8_t PASS_THROUGH = bit(7);
inline constexpr std::uint8_t I2C_SLV4_DONE = bit(6);
inline constexpr std::uint8_t I2C_LOST_ARB = bit(5);
inline constexpr std::uint8_t I2C_SLV4_NACK = bit(4);
inline constexpr std::uint8_t I2C_SLV3_NACK = bit(3);
inline constexpr std::uint8_t I2C_SLV2_NACK = bit(2);
inline constexpr std::uint8_t I2C_SLV1_NACK = bit(1);
inline constexpr std::uint8_t I2C_SLV0_NACK = bit(0);
}  // namespace I2C_MST_STATUS
namespace INT_PIN_CFG {
inline constexpr std::uint8_t ACTL = bit(7);  // 1 = active low
inline constexpr std::uint8_t OPEN = bit(6);  // 1 = open drain
inline constexpr std::uint8_t LATCH_INT_EN = bit(5);  // 1 = held until cleared, 0 = 50 us pulse
inline constexpr std::uint8_t INT_ANYRD_2CLEAR = bit(4);
inline constexpr std::uint8_t ACTL_FSYNC = bit(3);
inline constexpr std::uint8_t FSYNC_INT_MODE_EN = bit(2);
inline constexpr std::uint8_t BYPASS_EN = bit(1);
}  // namespace INT_PIN_CFG
namespace INT_ENABLE {
inline constexpr std::uint8_t WOM_EN = bit(6);
inline constexpr std::uint8_t FIFO_OFLOW_EN = bit(4);
inline constexpr std::uint8_t FSYNC_INT_EN = bit(3);
inline constexpr std::uint8_t RAW_RDY_EN = bit(0);
}  // namespace INT_ENABLE
namespace INT_STATUS {
inline constexpr std::uint8_t WOM_INT = bit(6);
inline constexpr std::uint8_t FIFO_OFLOW_INT = bit(4);
inline constexpr std::uint8_t FSYNC_INT = bit(3);
inline constexpr std::uint8_t RAW_DATA_RDY_INT = bit(0);
}  // namespace INT_STATUS
namespace I2C_MST_DELAY_CTRL {
inline constexpr std::uint8_t DELAY_ES_SHADOW = bit(7);
inline constexpr std::uint8_t I2C_SLV4_DLY_EN = bit(4);
inline constexpr std::uint8_t I2C_SLV3_DLY_EN = bit(3);
inline constexpr std::uint8_t I2C_SLV2_DLY_EN = bit(2);
inline constexpr std::uint8_t I2C_SLV1_DLY_EN = bit(1);
inline constexpr std::uint8_t I2C_SLV0_DLY_EN = bit(0);
}  // namespace I2C_MST_DELAY_CTRL
namespace SIGNAL_PATH_RESET {
inline constexpr std::uint8_t GYRO_RST = bit(2);
inline constexpr std::uint8_t ACCEL_RST = bit(1);
inline constexpr std::uint8_t TEMP_RST = bit(0);
inline constexpr std::uint8_t ALL = GYRO_RST | ACCEL_RST | TEMP_RST;
}  // namespace SIGNAL_PATH_RESET
namespace USER_CTRL {
inline constexpr std::uint8_t FIFO_EN = bit(6);
inline constexpr std::uint8_t I2C_MST_EN = bit(5);
inline constexpr std::uint8_t I2C_IF_DIS = bit(4);
inline constexpr std::uint8_t FIFO_RST = bit(2);       // self-clearing
inline constexpr std::uint8_t I2C_MST_RST = bit(1);    // self-clearing
inline constexpr std::uint8_t SIG_COND_RST = bit(0);   // self-clearing; clears the data registers
}  // namespace USER_CTRL
namespace PWR_MGMT_1 {
inline constexpr std::uint8_t H_RESET = bit(7);
inline constexpr std::uint8_t SLEEP = bit(6);
inline constexpr std::uint8_t CYCLE = bit(5);
inline constexpr std::uint8_t GYRO_STANDBY = bit(4);
inline constexpr std::uint8_t PD_PTAT = bit(3);
inline constexpr Field CLKSEL{0, 3};
inline constexpr std::uint8_t kClkAutoPll = 1;  // PLL when ready, else internal oscillator
}  // namespace PWR_MGMT_1
namespace PWR_MGMT_2 {
inline constexpr std::uint8_t DIS_XA = bit(5);
inline constexpr std::uint8_t DIS_YA = bit(4);
inline constexpr std::uint8_t DIS_ZA = bit(3);
inline constexpr std::uint8_t DIS_XG = bit(2);
inline constexpr std::uint8_t DIS_YG = bit(1);
inline constexpr std::uint8_t DIS_ZG = bit(0);
}  // namespace PWR_MGMT_2
namespace FIFO_COUNTH {
inline constexpr Field FIFO_CNT_HI{0, 5};  // FIFO_CNT[12:8]
}  // namespace FIFO_COUNTH

// ---- identity (reference §1, D2) ---------------------------------------------------------------
inline constexpr std::uint8_t kWhoAmIMpu9250 = 0x71;
inline constexpr std::uint8_t kWhoAmIMpu9255 = 0x73;
inline constexpr std::uint8_t kWhoAmIMpu6500 = 0x70;  // no magnetometer: refused
inline constexpr std::uint8_t kWhoAmIMpu6050 = 0x68;
inline constexpr std::uint8_t kWhoAmIMpu6515 = 0x74;
inline constexpr std::uint8_t kWhoAmIMpu6880 = 0x78;
inline constexpr std::uint8_t kI2cAddressAd0Low = 0x68;
inline constexpr std::uint8_t kI2cAddressAd0High = 0x69;
inline constexpr std::uint8_t kSpiReadFlag = 0x80;  // PS §7.5: byte 1 bit 7 = 1 for read
inline constexpr std::uint8_t kSpiAddressMask = 0x7F;

// Reset values that differ from 0x00 (RM Table 1; D21 offers 0x40 as the alternative).
inline constexpr std::uint8_t kPwrMgmt1ResetValue = 0x01;
inline constexpr std::uint8_t kPwrMgmt1ResetValueSleep = 0x40;

// ---- enumerated settings ---------------------------------------------------------------------
enum class GyroRange : std::uint8_t { Dps250 = 0, Dps500 = 1, Dps1000 = 2, Dps2000 = 3 };
enum class AccelRange : std::uint8_t { G2 = 0, G4 = 1, G8 = 2, G16 = 3 };
// Gyro/temp DLPF_CFG codes with FCHOICE_B = 00 (§5.1): bandwidth in the name.
enum class GyroDlpf : std::uint8_t {
  Bw250Hz = 0, Bw184Hz = 1, Bw92Hz = 2, Bw41Hz = 3, Bw20Hz = 4, Bw10Hz = 5, Bw5Hz = 6, Bw3600Hz = 7
};
// Accel A_DLPFCFG codes with ACCEL_FCHOICE_B = 0 (§5.2, RM1.6 bandwidths).
enum class AccelDlpf : std::uint8_t {
  Bw218Hz = 0, Bw218Hz_1 = 1, Bw99Hz = 2, Bw44_8Hz = 3, Bw21_2Hz = 4, Bw10_2Hz = 5, Bw5_05Hz = 6, Bw420Hz = 7
};

// ---- conversions (§4) ------------------------------------------------------------------------
// Gyro LSB per deg/s by GYRO_FS_SEL (PS Table 1).
inline constexpr std::array<float, 4> kGyroLsbPerDps{131.0f, 65.5f, 32.8f, 16.4f};
// Accel LSB per g by ACCEL_FS_SEL (PS Table 2).
inline constexpr std::array<float, 4> kAccelLsbPerG{16384.0f, 8192.0f, 4096.0f, 2048.0f};
inline constexpr std::array<float, 4> kGyroFullScaleDps{250.0f, 500.0f, 1000.0f, 2000.0f};
inline constexpr std::array<float, 4> kAccelFullScaleG{2.0f, 4.0f, 8.0f, 16.0f};
inline constexpr float kTempLsbPerDegC = 333.87f;  // PS Table 4 (D1)
inline constexpr float kTempOffsetDegC = 21.0f;    // 0 LSB at 21 degC (PS Table 4)
inline constexpr float kStandardGravity_ms2 = 9.80665f;
inline constexpr float kPi = 3.14159265358979323846f;
inline constexpr float kRadPerDeg = kPi / 180.0f;
inline constexpr std::int16_t kRawMax = 32767;
inline constexpr std::int16_t kRawMin = -32768;

// ---- timing (§5) -----------------------------------------------------------------------------
inline constexpr std::int64_t kNsPerMs = 1'000'000;
inline constexpr std::int64_t kResetTime_ns = 100 * kNsPerMs;           // H_RESET -> next access (D14)
inline constexpr std::int64_t kSignalPathResetTime_ns = 100 * kNsPerMs;  // after SIGNAL_PATH_RESET (SPI)
inline constexpr std::int64_t kWakeTime_ns = 10 * kNsPerMs;             // SLEEP=0 -> writes settle (L-h)
inline constexpr std::int64_t kGyroStartup_ns = 35 * kNsPerMs;          // gyro valid after wake (PS)
inline constexpr std::int64_t kSelfTestSettle_ns = 20 * kNsPerMs;       // AN-ST step 3
inline constexpr float kInternalRateDlpfHz = 1000.0f;  // Fs with FCHOICE_B=00, DLPF_CFG 1..6
inline constexpr float kInternalRateFastHz = 8000.0f;  // Fs with DLPF_CFG 0 or 7
inline constexpr float kInternalRateBypassHz = 32000.0f;
inline constexpr std::size_t kFifoSize = 512;  // PS §2.4 (D12)
inline constexpr std::size_t kExtSensDataSize = 24;

// True when SMPLRT_DIV applies: FCHOICE_B = 00 and 1 <= DLPF_CFG <= 6 (RM §4.4, D22).
[[nodiscard]] constexpr bool smplrt_div_applies(std::uint8_t fchoice_b, std::uint8_t dlpf_cfg) noexcept {
  return fchoice_b == 0 && dlpf_cfg >= 1 && dlpf_cfg <= 6;
}
// The gyro output rate Fs before the divider (§5.1).
[[nodiscard]] constexpr float internal_rate_hz(std::uint8_t fchoice_b, std::uint8_t dlpf_cfg) noexcept {
  if (fchoice_b != 0) return kInternalRateBypassHz;
  return (dlpf_cfg == 0 || dlpf_cfg == 7) ? kInternalRateFastHz : kInternalRateDlpfHz;
}
[[nodiscard]] constexpr float sample_rate_hz(std::uint8_t fchoice_b, std::uint8_t dlpf_cfg,
                                             std::uint8_t smplrt_div) noexcept {
  const float fs = internal_rate_hz(fchoice_b, dlpf_cfg);
  return smplrt_div_applies(fchoice_b, dlpf_cfg) ? fs / (1.0f + static_cast<float>(smplrt_div)) : fs;
}
// The output rate with the DLPF in use (FCHOICE_B = 00, DLPF_CFG 1..6): 1 kHz / (1 + SMPLRT_DIV) (§5.1).
[[nodiscard]] constexpr double output_rate_hz(std::uint8_t smplrt_div) noexcept {
  return static_cast<double>(kInternalRateDlpfHz) / (1.0 + static_cast<double>(smplrt_div));
}
// The SMPLRT_DIV whose output_rate_hz() is nearest to `hz` (0 for rates at or above 1 kHz). False
// when `hz` is below 1 kHz / 256 (the divider would exceed 255) or not a number. Rates that are not
// exactly 1000/(1+N) Hz get the nearest divider; compare output_rate_hz(div) to detect them.
[[nodiscard]] constexpr bool smplrt_div_for_rate(double hz, std::uint8_t& div) noexcept {
  double d = static_cast<double>(kInternalRateDlpfHz) / hz - 1.0;
  if (d < 0.0) d = 0.0;
  if (!(d < 255.5)) return false;
  div = static_cast<std::uint8_t>(d + 0.5);
  return true;
}

// ---- self-test (§6.7, AN-ST) ----------------------------------------------------------------
inline constexpr float kSelfTestOtpBase_lsb = 2620.0f;  // ST_OTP = 2620/2^FS * 1.01^(c-1)
inline constexpr float kSelfTestOtpGrowth = 1.01f;
inline constexpr float kSelfTestGyroMinRatio = 0.5f;
inline constexpr float kSelfTestAccelMinRatio = 0.5f;
inline constexpr float kSelfTestAccelMaxRatio = 1.5f;
inline constexpr float kSelfTestGyroMinAbs_dps = 60.0f;  // when the OTP code is 0
inline constexpr float kSelfTestAccelMinAbs_g = 0.225f;
inline constexpr float kSelfTestAccelMaxAbs_g = 0.675f;
inline constexpr float kSelfTestGyroMaxOffset_dps = 20.0f;
inline constexpr int kSelfTestSamples = 200;

}  // namespace ahrs::drivers::mpu9250
