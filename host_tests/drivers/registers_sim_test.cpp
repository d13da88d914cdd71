// Register maps and the simulated chip on its own (behaviour from MPU9250_REFERENCE.md).
#include <gtest/gtest.h>

#include <array>
#include <cmath>

#include "rig.hpp"

namespace ahrs::drivers {
namespace {
namespace m = mpu9250;
namespace ak = ak8963;
using hal::Status;
using m::Register;

TEST(RegisterMap, FieldsAndRules) {
  EXPECT_EQ(m::GYRO_CONFIG::GYRO_FS_SEL.put(3), 0x18);
  EXPECT_EQ(m::GYRO_CONFIG::GYRO_FS_SEL.get(0x1B), 3);
  EXPECT_EQ(m::CONFIG::DLPF_CFG.mask(), 0x07);
  EXPECT_EQ(m::I2C_SLV4_CTRL::I2C_MST_DLY.mask(), 0x1F);
  EXPECT_EQ(ak::CNTL1::MODE.put(static_cast<std::uint8_t>(ak::Mode::Continuous2)) | ak::CNTL1::BIT, 0x16);
  EXPECT_EQ(m::addr(Register::WHO_AM_I), 0x75);
  EXPECT_EQ(m::addr(Register::EXT_SENS_DATA_23), 0x60);
  EXPECT_EQ(ak::addr(ak::Register::ASAZ), 0x12);
  // SMPLRT_DIV applies only with FCHOICE_B = 00 and DLPF_CFG 1..6 (RM 4.4, D22).
  EXPECT_FLOAT_EQ(m::sample_rate_hz(0, 3, 4), 200.0f);
  EXPECT_FLOAT_EQ(m::sample_rate_hz(0, 0, 4), 8000.0f);
  EXPECT_FLOAT_EQ(m::sample_rate_hz(0, 7, 4), 8000.0f);
  EXPECT_FLOAT_EQ(m::sample_rate_hz(1, 3, 4), 32000.0f);
}

struct SimOnly {
  hal::VirtualClock clock{0};
  SyntheticMotion src{};
  SimMpu9250 sim;
  explicit SimOnly(const SimConfig& c = {}) : sim(src, clock, c) { clock.advance(200'000'000); }
  std::uint8_t r(hal::RegisterBus& b, Register reg) {
    std::uint8_t v = 0xEE;
    EXPECT_EQ(b.read(m::addr(reg), std::span<std::uint8_t>(&v, 1)), Status::Ok);
    return v;
  }
  void w(hal::RegisterBus& b, Register reg, std::uint8_t v) { EXPECT_EQ(b.write(m::addr(reg), v), Status::Ok); }
  void tick() {
    std::int64_t t = 0;
    ASSERT_EQ(sim.advance(t), Status::Ok);
    clock.set(t);
  }
};

TEST(Sim, ResetValuesAndHardReset) {
  SimOnly s;
  EXPECT_EQ(s.r(s.sim.i2c(), Register::PWR_MGMT_1), m::kPwrMgmt1ResetValue);
  EXPECT_EQ(s.r(s.sim.i2c(), Register::WHO_AM_I), m::kWhoAmIMpu9250);
  EXPECT_EQ(s.r(s.sim.i2c(), Register::GYRO_CONFIG), 0);
  s.w(s.sim.i2c(), Register::GYRO_CONFIG, 0x18);
  s.w(s.sim.i2c(), Register::PWR_MGMT_1, m::PWR_MGMT_1::H_RESET);
  std::uint8_t v = 0;
  // Within the reset time: I2C does not acknowledge, SPI reads zeros.
  EXPECT_EQ(s.sim.i2c().read(m::addr(Register::WHO_AM_I), std::span<std::uint8_t>(&v, 1)), Status::Nack);
  EXPECT_EQ(s.r(s.sim.spi(), Register::WHO_AM_I), 0x00);
  s.clock.advance(s.sim.config().reset_time_ns);
  EXPECT_EQ(s.r(s.sim.i2c(), Register::GYRO_CONFIG), 0);
  EXPECT_EQ(s.r(s.sim.i2c(), Register::PWR_MGMT_1), m::kPwrMgmt1ResetValue);
  // Accel factory trim survives (reloaded), bit 0 reserved.
  const auto trim = s.sim.config().accel_factory_trim[0];
  EXPECT_EQ(s.r(s.sim.i2c(), Register::XA_OFFSET_H), static_cast<std::uint8_t>(static_cast<std::uint16_t>(trim) >> 8));
}

TEST(Sim, SpiViewAndI2cInterfaceDisable) {
  SimOnly s;
  std::array<std::uint8_t, 2> b{};
  EXPECT_EQ(s.sim.spi().read(0x80 | 0x75, b), Status::InvalidArgument);  // the flag belongs to the frame
  s.w(s.sim.spi(), Register::USER_CTRL, m::USER_CTRL::I2C_IF_DIS);
  std::uint8_t v = 0;
  EXPECT_EQ(s.sim.i2c().read(m::addr(Register::WHO_AM_I), std::span<std::uint8_t>(&v, 1)), Status::Nack);
  EXPECT_EQ(s.r(s.sim.spi(), Register::WHO_AM_I), m::kWhoAmIMpu9250);
  // Sticky (D6): writing USER_CTRL = 0 does not bring I2C back.
  s.w(s.sim.spi(), Register::USER_CTRL, 0);
  EXPECT_EQ(s.sim.i2c().read(m::addr(Register::WHO_AM_I), std::span<std::uint8_t>(&v, 1)), Status::Nack);
}

TEST(Sim, BypassOnlyWithSwitchAndMasterOff) {
  SimOnly s;
  std::uint8_t v = 0;
  EXPECT_EQ(s.sim.ak8963().read(0x00, std::span<std::uint8_t>(&v, 1)), Status::Nack);
  s.w(s.sim.i2c(), Register::INT_PIN_CFG, m::INT_PIN_CFG::BYPASS_EN);
  ASSERT_EQ(s.sim.ak8963().read(0x00, std::span<std::uint8_t>(&v, 1)), Status::Ok);
  EXPECT_EQ(v, ak::kWia);
  s.w(s.sim.i2c(), Register::USER_CTRL, m::USER_CTRL::I2C_MST_EN);
  EXPECT_EQ(s.sim.ak8963().read(0x00, std::span<std::uint8_t>(&v, 1)), Status::Nack);
}

TEST(Sim, Ak8963WrapWindowsFuseRomAndLatching) {
  SimOnly s;
  s.w(s.sim.i2c(), Register::INT_PIN_CFG, m::INT_PIN_CFG::BYPASS_EN);
  auto& ak = s.sim.ak8963();
  std::array<std::uint8_t, 4> b{};
  ASSERT_EQ(ak.write(ak::addr(ak::Register::ASTC), ak::ASTC::SELF), Status::Ok);
  ASSERT_EQ(ak.read(ak::addr(ak::Register::ASTC), b), Status::Ok);  // 0x0C, 0x00, 0x01, 0x02
  EXPECT_EQ(b[0], ak::ASTC::SELF);
  EXPECT_EQ(b[1], ak::kWia);
  // ASA only correct in fuse-ROM mode; 3-byte window wraps 0x12 -> 0x10.
  ASSERT_EQ(ak.read(ak::addr(ak::Register::ASAX), b), Status::Ok);
  EXPECT_EQ(b[0], 0);
  ASSERT_EQ(ak.write(ak::addr(ak::Register::CNTL1), 0x1F), Status::Ok);
  ASSERT_EQ(ak.read(ak::addr(ak::Register::ASAX), b), Status::Ok);
  EXPECT_EQ(b[0], s.sim.config().asa[0]);
  EXPECT_EQ(b[3], s.sim.config().asa[0]);
  ASSERT_EQ(ak.write(ak::addr(ak::Register::CNTL1), 0x00), Status::Ok);
  s.clock.advance(1'000'000);
  ASSERT_EQ(ak.write(ak::addr(ak::Register::CNTL1), 0x16), Status::Ok);  // continuous 2, 16 bit
  EXPECT_EQ(s.sim.counters().ak_mode_violations, 0u);
  for (int i = 0; i < 4; ++i) s.tick();  // 20 ms of source time at 200 Hz
  std::array<std::uint8_t, 8> st{};
  ASSERT_EQ(ak.read(ak::addr(ak::Register::ST1), std::span<std::uint8_t>(st.data(), 7)), Status::Ok);  // no ST2!
  EXPECT_TRUE(st[0] & ak::ST1::DRDY);
  const auto frozen = st;
  for (int i = 0; i < 6; ++i) s.tick();
  ASSERT_EQ(ak.read(ak::addr(ak::Register::ST1), std::span<std::uint8_t>(st.data(), 7)), Status::Ok);
  EXPECT_TRUE(st[0] & ak::ST1::DOR);  // measurements were skipped while locked
  EXPECT_TRUE(std::equal(st.begin() + 1, st.begin() + 7, frozen.begin() + 1));  // data protected
  ASSERT_EQ(ak.read(ak::addr(ak::Register::ST2), std::span<std::uint8_t>(st.data(), 1)), Status::Ok);
  EXPECT_TRUE(st[0] & ak::ST2::BITM);
  // Direct mode change without power-down is flagged.
  ASSERT_EQ(ak.write(ak::addr(ak::Register::CNTL1), 0x12), Status::Ok);
  EXPECT_EQ(s.sim.counters().ak_mode_violations, 1u);
}

TEST(Sim, IntStatusReadClearsAndAnyReadOption) {
  SimOnly s;
  s.w(s.sim.i2c(), Register::PWR_MGMT_1, 0x01);
  s.tick();
  EXPECT_EQ(s.r(s.sim.i2c(), Register::INT_STATUS) & m::INT_STATUS::RAW_DATA_RDY_INT, 1);
  EXPECT_EQ(s.r(s.sim.i2c(), Register::INT_STATUS), 0);
  s.w(s.sim.i2c(), Register::INT_PIN_CFG, m::INT_PIN_CFG::INT_ANYRD_2CLEAR);
  s.tick();
  (void)s.r(s.sim.i2c(), Register::WHO_AM_I);
  EXPECT_EQ(s.r(s.sim.i2c(), Register::INT_STATUS), 0);
}

TEST(Sim, QuantisationSaturationAndBigEndian) {
  SyntheticMotionParams p;
  p.moving = false;
  p.noise = false;
  hal::VirtualClock clock{0};
  SyntheticMotion src(p);
  SimMpu9250 sim(src, clock);
  clock.advance(200'000'000);
  ASSERT_EQ(sim.i2c().write(m::addr(Register::ACCEL_CONFIG), m::ACCEL_CONFIG::ACCEL_FS_SEL.put(0)), Status::Ok);
  std::int64_t t = 0;
  ASSERT_EQ(sim.advance(t), Status::Ok);
  std::array<std::uint8_t, 6> b{};
  ASSERT_EQ(sim.i2c().read(m::addr(Register::ACCEL_XOUT_H), b), Status::Ok);
  const auto az = static_cast<std::int16_t>(static_cast<std::uint16_t>((b[4] << 8) | b[5]));
  EXPECT_NEAR(az, 16384, 1);  // +1 g on Z lying flat, +-2 g range
  // Saturation: a 20 m/s^2 x-force at +-2 g clips at 32767.
  struct Big final : SampleSource {
    hal::ErrorInfo e{};
    hal::Status next(TruthSample& o) noexcept override {
      o = {};
      o.acc_ms2 = {30.0f, 0.0f, 0.0f};
      o.gyr_rads = {-10.0f, 0.0f, 0.0f};
      return hal::Status::Ok;
    }
    const hal::ErrorInfo& last_error() const noexcept override { return e; }
  } big;
  SimMpu9250 sim2(big, clock);
  clock.advance(200'000'000);
  ASSERT_EQ(sim2.advance(t), Status::Ok);
  std::array<std::uint8_t, 14> d{};
  ASSERT_EQ(sim2.i2c().read(m::addr(Register::ACCEL_XOUT_H), d), Status::Ok);
  EXPECT_EQ(d[0], 0x7F);
  EXPECT_EQ(d[1], 0xFF);
  EXPECT_EQ(d[8], 0x80);  // gyro x -573 dps at +-250: -32768
  EXPECT_EQ(d[9], 0x00);
}

// TEMP_OUT from the reference's formula (§4, PS Table 4, D1): raw = (T - 21) * 333.87, big-endian;
// its example: 45 deg C reads 8013. A ramp over temp_ramp_s of source time, held after; the gyro's
// zero-rate drift tempco * (T - 25) in the gyro registers (131 LSB per deg/s at +-250).
TEST(Sim, DieTemperatureRegisterRampAndGyroTempco) {
  SyntheticMotionParams p;
  p.moving = false;
  p.noise = false;
  p.gyro_bias_dps = {0.0f, 0.0f, 0.0f};
  p.rate_hz = 100.0;
  p.duration_s = 30.0;
  hal::VirtualClock clock{0};
  SyntheticMotion src(p);
  SimConfig c;
  c.temperature_degC = 45.0f;
  c.temperature_end_degC = 15.0f;
  c.temp_ramp_s = 20.0;
  c.gyro_tempco_dps = {0.5f, -1.0f, 0.25f};
  SimMpu9250 sim(src, clock, c);
  clock.advance(200'000'000);
  auto read_all = [&](std::array<std::int16_t, 7>& v) {
    std::array<std::uint8_t, 14> d{};
    ASSERT_EQ(sim.i2c().read(m::addr(Register::ACCEL_XOUT_H), d), Status::Ok);
    for (std::size_t i = 0; i < 7; ++i)
      v[i] = static_cast<std::int16_t>(static_cast<std::uint16_t>((d[2 * i] << 8) | d[2 * i + 1]));
  };
  std::int64_t t = 0;
  std::array<std::int16_t, 7> v{};
  auto expect_at = [&](double temp) {
    read_all(v);
    EXPECT_NEAR(v[3], (temp - 21.0) * 333.87, 0.51) << temp;  // TEMP_OUT
    EXPECT_NEAR(sim.die_temperature_degC(), temp, 1e-4);
    const double dt = temp - 25.0;
    EXPECT_NEAR(v[4], 0.5 * dt * 131.0, 0.51) << temp;  // GYRO_XOUT, FS 0
    EXPECT_NEAR(v[5], -1.0 * dt * 131.0, 0.51) << temp;
    EXPECT_NEAR(v[6], 0.25 * dt * 131.0, 0.51) << temp;
  };
  ASSERT_EQ(sim.advance(t), Status::Ok);  // t = 0: the start of the ramp
  expect_at(45.0);
  EXPECT_EQ(v[3], 8013);                                                 // the reference's example
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(sim.advance(t), Status::Ok);  // t = 10 s: half way
  expect_at(30.0);
  for (int i = 0; i < 1500; ++i) ASSERT_EQ(sim.advance(t), Status::Ok);  // t = 25 s: held at the end
  expect_at(15.0);
  // one value (no ramp): the default config reads 30 deg C
  SyntheticMotion src2(p);
  SimMpu9250 flat(src2, clock);
  clock.advance(200'000'000);  // past its power-up reset
  ASSERT_EQ(flat.advance(t), Status::Ok);
  std::array<std::uint8_t, 2> r{};
  ASSERT_EQ(flat.i2c().read(m::addr(Register::TEMP_OUT_H), r), Status::Ok);
  EXPECT_EQ(static_cast<std::int16_t>(static_cast<std::uint16_t>((r[0] << 8) | r[1])),
            static_cast<std::int16_t>(std::lround((30.0 - 21.0) * 333.87)));
}

TEST(Sim, InternalMasterSlv0CopiesWithDelayAndSlv4) {
  SimOnly s;
  auto& b = s.sim.i2c();
  s.w(b, Register::USER_CTRL, m::USER_CTRL::I2C_MST_EN);
  // SLV4 single read of WIA: done at the next sample tick only.
  s.w(b, Register::I2C_SLV4_ADDR, m::I2C_SLV_ADDR::RNW | ak::kI2cAddress);
  s.w(b, Register::I2C_SLV4_REG, ak::addr(ak::Register::WIA));
  s.w(b, Register::I2C_SLV4_CTRL, m::I2C_SLV4_CTRL::I2C_SLV4_EN);
  EXPECT_EQ(s.r(b, Register::I2C_MST_STATUS) & m::I2C_MST_STATUS::I2C_SLV4_DONE, 0);
  s.clock.advance(1'000'000);  // 1 kHz reset rate: one period
  const std::uint8_t st = s.r(b, Register::I2C_MST_STATUS);
  EXPECT_TRUE(st & m::I2C_MST_STATUS::I2C_SLV4_DONE);
  EXPECT_EQ(s.r(b, Register::I2C_MST_STATUS), 0);  // read-clear
  EXPECT_EQ(s.r(b, Register::I2C_SLV4_DI), ak::kWia);
  // SLV0: read WIA..INFO (2 bytes) every 1 + 2 ticks, with BYTE_SW + GRP=0 swapping (0x00,0x01).
  s.w(b, Register::I2C_SLV0_ADDR, m::I2C_SLV_ADDR::RNW | ak::kI2cAddress);
  s.w(b, Register::I2C_SLV0_REG, 0x00);
  s.w(b, Register::I2C_SLV0_CTRL, m::I2C_SLV_CTRL::EN | m::I2C_SLV_CTRL::BYTE_SW | 2);
  s.w(b, Register::I2C_SLV4_CTRL, m::I2C_SLV4_CTRL::I2C_MST_DLY.put(2));
  s.w(b, Register::I2C_MST_DELAY_CTRL, m::I2C_MST_DELAY_CTRL::I2C_SLV0_DLY_EN);
  int copies = 0;
  for (int i = 0; i < 9; ++i) {
    s.w(b, Register::I2C_SLV0_DO, 0);  // harmless write; EXT_SENS is read-only
    s.tick();
    std::array<std::uint8_t, 2> e{};
    ASSERT_EQ(b.read(m::addr(Register::EXT_SENS_DATA_00), e), Status::Ok);
    if (e[1] == ak::kWia) ++copies;
  }
  EXPECT_GE(copies, 7);  // first copy within 1 + DLY ticks, then the bytes stay
  EXPECT_GE(s.sim.counters().samples, 9u);
  // Wrong slave address -> NACK bit, bytes kept.
  s.w(b, Register::I2C_SLV0_ADDR, m::I2C_SLV_ADDR::RNW | 0x0D);
  s.w(b, Register::I2C_MST_DELAY_CTRL, 0);
  s.tick();
  EXPECT_TRUE(s.r(b, Register::I2C_MST_STATUS) & m::I2C_MST_STATUS::I2C_SLV0_NACK);
}

// Reference §6.5: SLV4 runs at the next sample tick, and with I2C_SLV4_DLY_EN only every
// 1 + I2C_MST_DLY ticks. At 10 Hz (SMPLRT_DIV 99) a transfer may take up to 100 ms (300 ms delayed).
TEST(Sim, Slv4TransferFollowsTheSampleRateAndItsDelay) {
  SimOnly s;
  auto& b = s.sim.i2c();
  s.w(b, Register::CONFIG, m::CONFIG::DLPF_CFG.put(3));
  s.w(b, Register::SMPLRT_DIV, 99);
  ASSERT_FLOAT_EQ(s.sim.configured_rate_hz(), 10.0f);
  s.w(b, Register::USER_CTRL, m::USER_CTRL::I2C_MST_EN);
  s.w(b, Register::I2C_SLV4_ADDR, m::I2C_SLV_ADDR::RNW | ak::kI2cAddress);
  s.w(b, Register::I2C_SLV4_REG, ak::addr(ak::Register::WIA));
  auto done_after = [&](std::uint8_t ctrl) {
    s.w(b, Register::I2C_SLV4_CTRL, ctrl);
    std::int64_t waited = 0;
    while (!(s.r(b, Register::I2C_MST_STATUS) & m::I2C_MST_STATUS::I2C_SLV4_DONE) && waited < 2'000'000'000) {
      s.clock.advance(1'000'000);
      waited += 1'000'000;
    }
    return waited;
  };
  EXPECT_EQ(done_after(m::I2C_SLV4_CTRL::I2C_SLV4_EN), 100'000'000);
  EXPECT_EQ(s.r(b, Register::I2C_SLV4_DI), ak::kWia);
  // Delayed: DLY 2 with SLV4_DLY_EN -> every third tick.
  s.w(b, Register::I2C_MST_DELAY_CTRL, m::I2C_MST_DELAY_CTRL::I2C_SLV4_DLY_EN);
  EXPECT_EQ(done_after(m::I2C_SLV4_CTRL::I2C_SLV4_EN | m::I2C_SLV4_CTRL::I2C_MST_DLY.put(2)), 300'000'000);
  // The DLY field without SLV4_DLY_EN does not delay SLV4.
  s.w(b, Register::I2C_MST_DELAY_CTRL, 0);
  EXPECT_EQ(done_after(m::I2C_SLV4_CTRL::I2C_SLV4_EN | m::I2C_SLV4_CTRL::I2C_MST_DLY.put(2)), 100'000'000);
}

TEST(Sim, FifoFramesOverflowModesAndReset) {
  for (bool stop_mode : {true, false}) {
    SimOnly s;
    auto& b = s.sim.i2c();
    s.w(b, Register::CONFIG, stop_mode ? m::CONFIG::FIFO_MODE : 0);
    s.w(b, Register::FIFO_EN, m::FIFO_EN::ACCEL | m::FIFO_EN::GYRO_XOUT | m::FIFO_EN::GYRO_YOUT | m::FIFO_EN::GYRO_ZOUT);
    s.tick();
    EXPECT_EQ(s.sim.fifo_count(), 0u);  // USER_CTRL.FIFO_EN gates writes
    s.w(b, Register::USER_CTRL, m::USER_CTRL::FIFO_EN);
    s.tick();
    EXPECT_EQ(s.sim.fifo_count(), 12u);
    std::array<std::uint8_t, 2> c{};
    ASSERT_EQ(b.read(m::addr(Register::FIFO_COUNTH), c), Status::Ok);
    EXPECT_EQ(c[0] << 8 | c[1], 12);
    std::array<std::uint8_t, 12> f{}, d{};
    ASSERT_EQ(b.read(m::addr(Register::FIFO_R_W), f), Status::Ok);
    ASSERT_EQ(b.read(m::addr(Register::ACCEL_XOUT_H), std::span<std::uint8_t>(d.data(), 6)), Status::Ok);
    EXPECT_TRUE(std::equal(d.begin(), d.begin() + 6, f.begin()));
    for (int i = 0; i < 50; ++i) s.tick();  // 600 bytes > 512
    EXPECT_EQ(s.sim.fifo_count(), m::kFifoSize);
    EXPECT_TRUE(s.r(b, Register::INT_STATUS) & m::INT_STATUS::FIFO_OFLOW_INT);
    s.w(b, Register::USER_CTRL, m::USER_CTRL::FIFO_EN | m::USER_CTRL::FIFO_RST);
    EXPECT_EQ(s.sim.fifo_count(), 0u);
    EXPECT_EQ(s.r(b, Register::USER_CTRL), m::USER_CTRL::FIFO_EN);  // FIFO_RST self-clears
  }
}

TEST(Synthetic, RestBeforeTheMotionShowsOnlyTheBiasThenMoves) {
  SyntheticMotionParams p;
  p.noise = false;
  p.rest_s = 2.0;
  SyntheticMotion src(p);
  TruthSample s{};
  const float b0 = p.gyro_bias_dps[0] * 0.017453292f;
  for (int k = 0; k < 400; ++k) {  // 2 s at 200 Hz: at rest
    ASSERT_EQ(src.next(s), Status::Ok);
    EXPECT_FALSE(s.moving) << k;
    EXPECT_NEAR(s.gyr_rads[0], b0, 1e-6f) << k;
    EXPECT_NEAR(std::sqrt(s.acc_ms2[0] * s.acc_ms2[0] + s.acc_ms2[1] * s.acc_ms2[1] + s.acc_ms2[2] * s.acc_ms2[2]),
                9.80665f, 1e-3f);
  }
  const auto q_rest = s.ref_q;
  bool turned = false;
  for (int k = 0; k < 200; ++k) {
    ASSERT_EQ(src.next(s), Status::Ok);
    EXPECT_TRUE(s.moving) << k;
    if (std::fabs(s.ref_q[0] - q_rest[0]) > 1e-3f) turned = true;
  }
  EXPECT_TRUE(turned) << "the motion did not start after rest_s";
}

}  // namespace
}  // namespace ahrs::drivers
