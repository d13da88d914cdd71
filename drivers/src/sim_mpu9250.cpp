#include "ahrs/drivers/sim_mpu9250.hpp"

#include <algorithm>
#include <cmath>

namespace ahrs::drivers {

namespace m = mpu9250;
namespace ak = ak8963;
using hal::Status;
using m::Register;

namespace {
constexpr std::uint8_t A(Register r) { return m::addr(r); }
constexpr std::uint8_t AK(ak::Register r) { return ak::addr(r); }
constexpr std::uint8_t kAkInfoValue = 0x9A;           // INFO content is not documented (AKM 8.3.2)
constexpr std::int64_t kAkPowerDownMin_ns = 100'000;  // Twat: >= 100 us in power-down (AKM 6.3)
constexpr std::uint16_t kAccelTrimReservedBit = 0x0001;  // XA_OFFSET_L bit 0 (RM 4.39)
constexpr float kNsPerS = 1e9f;
// Temperature sensor (reference §4, PS Table 4, D1): 333.87 LSB/degC, 0 LSB at 21 degC. Written here
// from the reference, apart from the driver's constants.
constexpr float kTempSensitivityLsbPerDegC = 333.87f;
constexpr float kTempZeroLsbDegC = 21.0f;
constexpr float kDegToRad = 0.017453292519943295f;
// An 8-byte SLV0 read at 400 kHz takes ~250 us (reference §6.5): after I2C_MST_EN is cleared, a
// transfer may still be in flight for this long (generous).
constexpr std::int64_t kAuxTransferMax_ns = 1'000'000;
// Bit-timing loss per SensorRead read above the trace limit: this times (hz - max) / max.
constexpr double kSpiSlipPerRelativeExcess = 0.05;

std::int16_t saturate16(float v, std::int32_t lo, std::int32_t hi) {
  const float r = std::nearbyint(v);
  if (!(r > static_cast<float>(lo))) return static_cast<std::int16_t>(lo);  // also NaN -> lo
  if (r >= static_cast<float>(hi)) return static_cast<std::int16_t>(hi);
  return static_cast<std::int16_t>(r);
}
void put_be(std::uint8_t* p, std::int16_t v) {
  const auto u = static_cast<std::uint16_t>(v);
  p[0] = static_cast<std::uint8_t>(u >> 8);
  p[1] = static_cast<std::uint8_t>(u & 0xFFu);
}
void put_le(std::uint8_t* p, std::int16_t v) {
  const auto u = static_cast<std::uint16_t>(v);
  p[0] = static_cast<std::uint8_t>(u & 0xFFu);
  p[1] = static_cast<std::uint8_t>(u >> 8);
}
std::int16_t get_be(const std::uint8_t* p) {
  return static_cast<std::int16_t>(static_cast<std::uint16_t>((p[0] << 8) | p[1]));
}
bool is_read_only(std::uint8_t a) {
  return a == A(Register::WHO_AM_I) || a == A(Register::INT_STATUS) || a == A(Register::I2C_SLV4_DI) ||
         a == A(Register::I2C_MST_STATUS) || a == A(Register::FIFO_COUNTH) ||
         a == A(Register::FIFO_COUNTL) ||
         (a >= A(Register::ACCEL_XOUT_H) && a <= A(Register::EXT_SENS_DATA_23));
}
// Registers the PS allows to be read at 20 MHz on SPI: sensor + interrupt registers (and FIFO).
bool fast_readable(std::uint8_t a) {
  return (a >= A(Register::INT_STATUS) && a <= A(Register::EXT_SENS_DATA_23)) ||
         (a >= A(Register::FIFO_COUNTH) && a <= A(Register::FIFO_R_W));
}
}  // namespace

SimMpu9250::SimMpu9250(SampleSource& source, hal::Clock& clock, const SimConfig& cfg) noexcept
    : source_(source), clock_(clock), cfg_(cfg), i2c_view_(*this, hal::BusKind::I2c),
      spi_view_(*this, hal::BusKind::Spi), ak_view_(*this) {
  rng_ = cfg_.spi_error_seed != 0 ? cfg_.spi_error_seed : 1u;
  reset_registers();
  ak_reset();
  reset_until_ns_ = clock_.now_ns() + cfg_.reset_time_ns;  // power-up time
}

std::int64_t SimMpu9250::now_ns() noexcept { return std::max(clock_.now_ns(), cur_t_ns_); }
bool SimMpu9250::in_reset() noexcept { return now_ns() < reset_until_ns_; }

float SimMpu9250::configured_rate_hz() const noexcept {
  return m::sample_rate_hz(m::GYRO_CONFIG::FCHOICE_B.get(regs_[A(Register::GYRO_CONFIG)]),
                           m::CONFIG::DLPF_CFG.get(regs_[A(Register::CONFIG)]), regs_[A(Register::SMPLRT_DIV)]);
}

ak::Mode SimMpu9250::ak_mode() const noexcept {
  return static_cast<ak::Mode>(ak::CNTL1::MODE.get(ak_[AK(ak::Register::CNTL1)]));
}

void SimMpu9250::reset_registers() noexcept {
  regs_.fill(0);
  regs_[A(Register::PWR_MGMT_1)] = cfg_.pwr_mgmt_1_reset;
  regs_[A(Register::WHO_AM_I)] = cfg_.who_am_i;
  // OTP self-test codes: c = round(ln(R/2620)/ln(1.01)) + 1 (reference §6.7).
  auto code = [](float r) {
    const float c = std::nearbyint(std::log(r / m::kSelfTestOtpBase_lsb) / std::log(m::kSelfTestOtpGrowth)) + 1.0f;
    return static_cast<std::uint8_t>(std::clamp(c, 1.0f, 255.0f));
  };
  for (std::uint8_t i = 0; i < 3; ++i) {
    regs_[A(Register::SELF_TEST_X_GYRO) + i] = code(cfg_.gyro_self_test_response_lsb[i]);
    regs_[A(Register::SELF_TEST_X_ACCEL) + i] = code(cfg_.accel_self_test_response_lsb[i]);
    const auto w = static_cast<std::uint16_t>(cfg_.accel_factory_trim[i]);
    const std::uint8_t h = static_cast<std::uint8_t>(A(Register::XA_OFFSET_H) + 3 * i);
    regs_[h] = static_cast<std::uint8_t>(w >> 8);
    regs_[h + 1] = static_cast<std::uint8_t>(w & 0xFFu & ~kAccelTrimReservedBit);  // bit 0 reserved
  }
  rendered_ = false;
  faults_.stuck_until_reset = false;  // a reset clears a latched-up data path
  fifo_head_ = fifo_count_ = 0;
  fifo_count_latched_ = 0;
  fifo_last_byte_ = 0;
  slv4_pending_ = false;
  win_off_.fill(0);
  win_len_.fill(0);
}

void SimMpu9250::inject_power_on_reset(bool include_mag) noexcept {
  reset_registers();
  ext_hofl_pending_ = false;  // EXT_SENS_DATA is cleared with the registers
  reset_until_ns_ = now_ns() + cfg_.reset_time_ns;
  ++counters_.resets;
  if (include_mag) {
    ak_reset();
    aux_hung_ = false;  // its power-on reset lets the bus go
  }
}

void SimMpu9250::inject_mag_power(bool on) noexcept {
  mag_off_ = !on;
  if (on) {
    ak_reset();
    aux_hung_ = false;
  }
}

// A transfer of the internal master may be running: a slave is enabled and the master runs, or
// was stopped less than kAuxTransferMax_ns ago (reference §6.1 aux-bus safety).
bool SimMpu9250::aux_busy() noexcept {
  bool slaves = slv4_pending_;
  for (std::uint8_t n = 0; n < 4; ++n)
    slaves |= (regs_[A(Register::I2C_SLV0_CTRL) + 3 * n] & m::I2C_SLV_CTRL::EN) != 0;
  const bool on = (regs_[A(Register::USER_CTRL)] & m::USER_CTRL::I2C_MST_EN) != 0;
  return slaves && (on || now_ns() - mst_stopped_ns_ < kAuxTransferMax_ns);
}

// SPI above the trace's clock limit: from a random bit on, the host latches each bit one bit late
// (the bit before it; at the first data bit, the last bit of the address byte).
void SimMpu9250::spi_timing_errors(std::uint8_t header, std::span<std::uint8_t> out) noexcept {
  if (cfg_.spi_max_hz == 0 || cfg_.host_spi_read_hz <= cfg_.spi_max_hz) return;
  auto next = [this] {
    rng_ ^= rng_ << 13;
    rng_ ^= rng_ >> 17;
    rng_ ^= rng_ << 5;
    return rng_;
  };
  const double excess = static_cast<double>(cfg_.host_spi_read_hz - cfg_.spi_max_hz) / cfg_.spi_max_hz;
  const double p = std::min(1.0, kSpiSlipPerRelativeExcess * excess);
  if (static_cast<double>(next()) / 4294967296.0 >= p) return;
  const std::size_t bits = out.size() * 8;
  const std::size_t from = next() % bits;
  bool prev = (from == 0) ? (header & 1u) != 0 : ((out[(from - 1) / 8] >> (7 - (from - 1) % 8)) & 1u) != 0;
  for (std::size_t i = from; i < bits; ++i) {
    std::uint8_t& b = out[i / 8];
    const std::uint8_t mask = static_cast<std::uint8_t>(0x80u >> (i % 8));
    const bool cur = (b & mask) != 0;
    b = static_cast<std::uint8_t>(prev ? (b | mask) : (b & ~mask));
    prev = cur;
  }
  ++counters_.spi_corrupted_reads;
}

// ---- data path ---------------------------------------------------------------------------------
void SimMpu9250::render_data() noexcept {
  // stuck: frozen at the last value
  if (!have_sample_ || ((faults_.stuck_data || faults_.stuck_until_reset) && rendered_)) return;
  if (regs_[A(Register::PWR_MGMT_1)] & m::PWR_MGMT_1::SLEEP) return;
  const std::uint8_t gc = regs_[A(Register::GYRO_CONFIG)], ac = regs_[A(Register::ACCEL_CONFIG)];
  const std::uint8_t gfs = m::GYRO_CONFIG::GYRO_FS_SEL.get(gc), afs = m::ACCEL_CONFIG::ACCEL_FS_SEL.get(ac);
  const float glsb = m::kGyroLsbPerDps[gfs], alsb = m::kAccelLsbPerG[afs];
  const float fs_div = static_cast<float>(1u << gfs), afs_div = static_cast<float>(1u << afs);
  const std::uint8_t pm2 = regs_[A(Register::PWR_MGMT_2)];
  std::uint8_t* d = &regs_[A(Register::ACCEL_XOUT_H)];
  const std::array<float, 3> tbias = gyro_temp_bias_rads();
  for (std::uint8_t i = 0; i < 3; ++i) {
    // accel: truth + (trim - factory trim) in 2048 LSB/g + self-test response (scaled by 2^-FS)
    const std::uint8_t h = static_cast<std::uint8_t>(A(Register::XA_OFFSET_H) + 3 * i);
    const auto trim = static_cast<std::int16_t>(static_cast<std::uint16_t>((regs_[h] << 8) | (regs_[h + 1] & ~kAccelTrimReservedBit)));
    const auto factory = static_cast<std::int16_t>(static_cast<std::uint16_t>(cfg_.accel_factory_trim[i]) & static_cast<std::uint16_t>(~kAccelTrimReservedBit));
    float a = cur_.acc_ms2[i] / m::kStandardGravity_ms2 * alsb +
              static_cast<float>(trim - factory) * alsb / m::kAccelLsbPerG[3];
    if (ac & (m::ACCEL_CONFIG::AX_ST_EN >> i)) a += cfg_.accel_self_test_response_lsb[i] * cfg_.self_test_actual_scale / afs_div;
    const bool a_off = pm2 & (m::PWR_MGMT_2::DIS_XA >> i);
    put_be(d + 2 * i, a_off ? std::int16_t{0} : saturate16(a, m::kRawMin, m::kRawMax));
    // gyro: truth + OFFS * 4 / 2^FS (additive, D3) + self-test response
    const std::uint8_t go = static_cast<std::uint8_t>(A(Register::XG_OFFSET_H) + 2 * i);
    const auto offs = get_be(&regs_[go]);
    float g = (cur_.gyr_rads[i] + tbias[i]) / m::kRadPerDeg * glsb + static_cast<float>(offs) * 4.0f / fs_div;
    if (gc & (m::GYRO_CONFIG::XGYRO_CTEN >> i)) g += cfg_.gyro_self_test_response_lsb[i] * cfg_.self_test_actual_scale / fs_div;
    const bool g_off = pm2 & (m::PWR_MGMT_2::DIS_XG >> i);
    put_be(d + 8 + 2 * i, g_off ? std::int16_t{0} : saturate16(g, m::kRawMin, m::kRawMax));
  }
  rendered_ = true;
  put_be(d + 6, saturate16((die_temperature_degC() - kTempZeroLsbDegC) * kTempSensitivityLsbPerDegC,
                           m::kRawMin, m::kRawMax));
}

float SimMpu9250::die_temperature_degC() const noexcept {
  if (!(cfg_.temp_ramp_s > 0.0)) return cfg_.temperature_degC;
  const double t = static_cast<double>(cur_.t_ns - first_src_t_ns_) * 1e-9;
  const double f = std::clamp(t / cfg_.temp_ramp_s, 0.0, 1.0);
  return static_cast<float>(static_cast<double>(cfg_.temperature_degC) +
                            f * static_cast<double>(cfg_.temperature_end_degC - cfg_.temperature_degC));
}

std::array<float, 3> SimMpu9250::gyro_temp_bias_rads() const noexcept {
  const float dt = die_temperature_degC() - cfg_.gyro_tempco_ref_degC;
  return {cfg_.gyro_tempco_dps[0] * dt * kDegToRad, cfg_.gyro_tempco_dps[1] * dt * kDegToRad,
          cfg_.gyro_tempco_dps[2] * dt * kDegToRad};
}

Status SimMpu9250::advance(std::int64_t& t_ns) noexcept {
  TruthSample s;
  const Status st = source_.next(s);
  if (st == Status::NoData) {
    exhausted_ = true;
    return st;
  }
  if (st != Status::Ok) return st;
  if (!have_sample_) {
    time_offset_ns_ = clock_.now_ns() - s.t_ns;
    first_src_t_ns_ = s.t_ns;
  }
  cur_ = s;
  cur_t_ns_ = std::max(cur_t_ns_, s.t_ns + time_offset_ns_);
  have_sample_ = true;
  ++tick_;
  ++counters_.samples;
  t_ns = cur_t_ns_;
  catch_up();
  ak_process(cur_t_ns_);  // the AK8963 is its own die: it measures through an MPU reset
  if (in_reset()) return Status::Ok;  // the chip is not running yet
  const bool asleep = regs_[A(Register::PWR_MGMT_1)] & m::PWR_MGMT_1::SLEEP;
  if (asleep) return Status::Ok;
  render_data();
  if (regs_[A(Register::USER_CTRL)] & m::USER_CTRL::I2C_MST_EN) run_slaves();
  fifo_write_frame();
  regs_[A(Register::INT_STATUS)] |= m::INT_STATUS::RAW_DATA_RDY_INT;
  return Status::Ok;
}

void SimMpu9250::catch_up() noexcept {
  if (slv4_pending_ && now_ns() >= slv4_due_ns_ && !in_reset() &&
      (regs_[A(Register::USER_CTRL)] & m::USER_CTRL::I2C_MST_EN))
    run_slv4();
}

// ---- internal I2C master -----------------------------------------------------------------------
void SimMpu9250::compute_windows() noexcept {
  std::uint8_t off = 0;
  for (std::uint8_t n = 0; n < 4; ++n) {
    const std::uint8_t ctrl = regs_[A(Register::I2C_SLV0_CTRL) + 3 * n];
    std::uint8_t len = m::I2C_SLV_CTRL::LENG.get(ctrl);
    if (!(ctrl & m::I2C_SLV_CTRL::EN)) len = 0;
    if (off + len > m::kExtSensDataSize) len = static_cast<std::uint8_t>(m::kExtSensDataSize - off);
    win_off_[n] = off;
    win_len_[n] = len;
    off = static_cast<std::uint8_t>(off + len);
  }
}

void SimMpu9250::run_slaves() noexcept {
  compute_windows();
  const std::uint8_t dly = m::I2C_SLV4_CTRL::I2C_MST_DLY.get(regs_[A(Register::I2C_SLV4_CTRL)]);
  const std::uint8_t dly_en = regs_[A(Register::I2C_MST_DELAY_CTRL)];
  ak_process(cur_t_ns_);
  for (std::uint8_t n = 0; n < 4; ++n) {
    const std::uint8_t len = win_len_[n];
    if (len == 0) continue;
    if ((dly_en & (m::I2C_MST_DELAY_CTRL::I2C_SLV0_DLY_EN << n)) && (tick_ % (1u + dly)) != 0) continue;
    const std::uint8_t addr_reg = regs_[A(Register::I2C_SLV0_ADDR) + 3 * n];
    const std::uint8_t ctrl = regs_[A(Register::I2C_SLV0_CTRL) + 3 * n];
    const std::uint8_t reg = regs_[A(Register::I2C_SLV0_REG) + 3 * n];
    const bool ok_addr = m::I2C_SLV_ADDR::ID.get(addr_reg) == ak::kI2cAddress && ak_reachable();
    if (!ok_addr) {  // NACK: the old bytes stay (reference §6.5: undocumented, modelled as stale)
      regs_[A(Register::I2C_MST_STATUS)] |= static_cast<std::uint8_t>(m::I2C_MST_STATUS::I2C_SLV0_NACK << n);
      continue;
    }
    if (addr_reg & m::I2C_SLV_ADDR::RNW) {
      std::array<std::uint8_t, 16> buf{};
      (void)ak_read(reg, std::span<std::uint8_t>(buf.data(), len));
      if (ctrl & m::I2C_SLV_CTRL::BYTE_SW) {
        const unsigned start_parity = (ctrl & m::I2C_SLV_CTRL::GRP) ? 1u : 0u;
        for (std::uint8_t i = 0; i + 1 < len;) {
          if (((reg + i) & 1u) == start_parity) {
            std::swap(buf[i], buf[i + 1u]);
            i = static_cast<std::uint8_t>(i + 2);
          } else {
            ++i;
          }
        }
      }
      std::copy_n(buf.begin(), len, regs_.begin() + A(Register::EXT_SENS_DATA_00) + win_off_[n]);
      ext_hofl_pending_ = ak_read_hofl_;
    } else {
      (void)ak_write(reg, regs_[A(Register::I2C_SLV0_DO) + n]);  // repeats every scheduled tick
    }
  }
}

void SimMpu9250::run_slv4() noexcept {
  slv4_pending_ = false;
  ++counters_.slv4_transfers;
  const std::uint8_t addr_reg = regs_[A(Register::I2C_SLV4_ADDR)];
  const std::uint8_t reg = regs_[A(Register::I2C_SLV4_REG)];
  regs_[A(Register::I2C_SLV4_CTRL)] &= static_cast<std::uint8_t>(~m::I2C_SLV4_CTRL::I2C_SLV4_EN);
  std::uint8_t& st = regs_[A(Register::I2C_MST_STATUS)];
  ak_process(now_ns());
  if (m::I2C_SLV_ADDR::ID.get(addr_reg) != ak::kI2cAddress || !ak_reachable()) {
    st |= m::I2C_MST_STATUS::I2C_SLV4_NACK | m::I2C_MST_STATUS::I2C_SLV4_DONE;
    return;
  }
  if (addr_reg & m::I2C_SLV_ADDR::RNW) {
    std::uint8_t v = 0;
    (void)ak_read(reg, std::span<std::uint8_t>(&v, 1));
    regs_[A(Register::I2C_SLV4_DI)] = v;
  } else {
    (void)ak_write(reg, regs_[A(Register::I2C_SLV4_DO)]);
  }
  st |= m::I2C_MST_STATUS::I2C_SLV4_DONE;
}

// ---- FIFO --------------------------------------------------------------------------------------
void SimMpu9250::fifo_push(std::uint8_t b) noexcept {
  if (fifo_count_ == m::kFifoSize) {
    regs_[A(Register::INT_STATUS)] |= m::INT_STATUS::FIFO_OFLOW_INT;
    if (regs_[A(Register::CONFIG)] & m::CONFIG::FIFO_MODE) return;  // stop mode: drop new data
    fifo_head_ = (fifo_head_ + 1) % m::kFifoSize;                   // overwrite the oldest
    --fifo_count_;
  }
  fifo_[(fifo_head_ + fifo_count_) % m::kFifoSize] = b;
  ++fifo_count_;
}

std::uint8_t SimMpu9250::fifo_pop() noexcept {
  if (fifo_count_ == 0) return fifo_last_byte_;  // read when empty repeats the last byte (§6.4)
  fifo_last_byte_ = fifo_[fifo_head_];
  fifo_head_ = (fifo_head_ + 1) % m::kFifoSize;
  --fifo_count_;
  return fifo_last_byte_;
}

void SimMpu9250::fifo_write_frame() noexcept {
  if (!(regs_[A(Register::USER_CTRL)] & m::USER_CTRL::FIFO_EN)) return;
  const std::uint8_t en = regs_[A(Register::FIFO_EN)];
  const std::size_t before = fifo_count_;
  const bool was_full_flag = regs_[A(Register::INT_STATUS)] & m::INT_STATUS::FIFO_OFLOW_INT;
  std::array<std::uint8_t, 14 + m::kExtSensDataSize> frame{};
  std::size_t len = 0;
  auto push_range = [&](std::uint8_t first, std::uint8_t n) {
    for (std::uint8_t i = 0; i < n && len < frame.size(); ++i) frame[len++] = regs_[first + i];
  };
  if (en & m::FIFO_EN::ACCEL) push_range(A(Register::ACCEL_XOUT_H), 6);
  if (en & m::FIFO_EN::TEMP_OUT) push_range(A(Register::TEMP_OUT_H), 2);
  if (en & m::FIFO_EN::GYRO_XOUT) push_range(A(Register::GYRO_XOUT_H), 2);
  if (en & m::FIFO_EN::GYRO_YOUT) push_range(A(Register::GYRO_YOUT_H), 2);
  if (en & m::FIFO_EN::GYRO_ZOUT) push_range(A(Register::GYRO_ZOUT_H), 2);
  compute_windows();
  const bool slv[4] = {(en & m::FIFO_EN::SLV_0) != 0, (en & m::FIFO_EN::SLV_1) != 0, (en & m::FIFO_EN::SLV_2) != 0,
                       (regs_[A(Register::I2C_MST_CTRL)] & m::I2C_MST_CTRL::SLV_3_FIFO_EN) != 0};
  for (std::uint8_t n = 0; n < 4; ++n)
    if (slv[n]) push_range(static_cast<std::uint8_t>(A(Register::EXT_SENS_DATA_00) + win_off_[n]), win_len_[n]);
  if (len > 0 && cfg_.fifo_corrupt_above_frames != 0 && fifo_count_ / len > cfg_.fifo_corrupt_above_frames) {
    // Too much queued: the frame's bytes come one late (a whole frame, shifted by a byte).
    for (std::size_t i = len - 1; i > 0; --i) frame[i] = frame[i - 1];
    frame[0] = fifo_last_pushed_;
    ++counters_.fifo_corrupt_frames;
  }
  for (std::size_t i = 0; i < len; ++i) fifo_push(frame[i]);
  if (len > 0) fifo_last_pushed_ = frame[len - 1];
  const bool now_flag = regs_[A(Register::INT_STATUS)] & m::INT_STATUS::FIFO_OFLOW_INT;
  if (now_flag && (!was_full_flag || before == m::kFifoSize)) ++counters_.fifo_overflows;
}

// ---- host register access ----------------------------------------------------------------------
void SimMpu9250::mpu_read(std::uint8_t reg, std::span<std::uint8_t> out) noexcept {
  bool read_int_status = false, read_mst_status = false;
  std::uint8_t a = static_cast<std::uint8_t>(reg & m::kSpiAddressMask);
  for (auto& b : out) {
    if (ext_hofl_pending_ && a >= A(Register::EXT_SENS_DATA_00) && a <= A(Register::EXT_SENS_DATA_23)) {
      ext_hofl_pending_ = false;
      ++counters_.ak_overflows_delivered;
    }
    if (a == A(Register::INT_STATUS)) {
      b = regs_[a];
      if (faults_.fifo_overflow_bit_stuck) b |= m::INT_STATUS::FIFO_OFLOW_INT;
      read_int_status = true;
    } else if (a == A(Register::I2C_MST_STATUS)) {
      b = regs_[a];
      read_mst_status = true;
    } else if (a == A(Register::FIFO_COUNTH)) {
      fifo_count_latched_ = static_cast<std::uint16_t>(fifo_count_);
      b = m::FIFO_COUNTH::FIFO_CNT_HI.put(static_cast<std::uint8_t>(fifo_count_latched_ >> 8));
    } else if (a == A(Register::FIFO_COUNTL)) {
      b = static_cast<std::uint8_t>(fifo_count_latched_ & 0xFFu);
    } else if (a == A(Register::FIFO_R_W)) {
      b = fifo_pop();
    } else {
      b = regs_[a];
    }
    if (a != A(Register::FIFO_R_W)) a = static_cast<std::uint8_t>((a + 1) & m::kSpiAddressMask);
  }
  if (read_int_status || (regs_[A(Register::INT_PIN_CFG)] & m::INT_PIN_CFG::INT_ANYRD_2CLEAR))
    regs_[A(Register::INT_STATUS)] = 0;
  if (read_mst_status) regs_[A(Register::I2C_MST_STATUS)] = 0;
}

void SimMpu9250::mpu_write(std::uint8_t reg, std::uint8_t v) noexcept {
  const std::uint8_t a = static_cast<std::uint8_t>(reg & m::kSpiAddressMask);
  if (is_read_only(a)) return;
  switch (static_cast<Register>(a)) {
    case Register::PWR_MGMT_1:
      if (v & m::PWR_MGMT_1::H_RESET) {  // registers to defaults; the AK8963 (own die) is untouched
        if (aux_busy() && !aux_hung_) {  // ... and keeps holding the aux bus mid-transfer (§6.1)
          aux_hung_ = true;
          ++counters_.aux_hangs;
        }
        reset_registers();
        reset_until_ns_ = now_ns() + cfg_.reset_time_ns;
        ++counters_.resets;
        return;
      }
      regs_[a] = v;
      render_data();
      return;
    case Register::USER_CTRL: {
      if (v & m::USER_CTRL::FIFO_RST) fifo_head_ = fifo_count_ = 0;
      if ((regs_[a] & m::USER_CTRL::I2C_MST_EN) && !(v & m::USER_CTRL::I2C_MST_EN))
        mst_stopped_ns_ = now_ns();
      if (v & m::USER_CTRL::I2C_MST_RST) {
        // Idle: the reset clocks the bus free. Mid-transfer it hangs the slave itself (§6.1).
        const bool busy = aux_busy();
        if (busy && !aux_hung_) ++counters_.aux_hangs;
        aux_hung_ = busy;
        slv4_pending_ = false;
        win_off_.fill(0);
        win_len_.fill(0);
      }
      if (v & m::USER_CTRL::SIG_COND_RST) {
        std::fill(regs_.begin() + A(Register::ACCEL_XOUT_H), regs_.begin() + A(Register::GYRO_ZOUT_L) + 1, 0);
        fifo_head_ = fifo_count_ = 0;
      }
      const std::uint8_t self_clearing = m::USER_CTRL::FIFO_RST | m::USER_CTRL::I2C_MST_RST | m::USER_CTRL::SIG_COND_RST;
      // I2C_IF_DIS is sticky (D6): once the part is in SPI mode it stays there until reset.
      regs_[a] = static_cast<std::uint8_t>((v & ~self_clearing) | (regs_[a] & m::USER_CTRL::I2C_IF_DIS));
      return;
    }
    case Register::SIGNAL_PATH_RESET:
      regs_[a] = 0;  // self-clearing; data registers are not cleared (RM §4.31)
      return;
    case Register::I2C_SLV4_CTRL:
      regs_[a] = v;
      if (v & m::I2C_SLV4_CTRL::I2C_SLV4_EN) {
        // At the next sample tick (worst case: one period from now), or every 1 + I2C_MST_DLY
        // ticks with I2C_SLV4_DLY_EN (reference §6.5).
        slv4_pending_ = true;
        const float rate = configured_rate_hz();
        const bool delayed = regs_[A(Register::I2C_MST_DELAY_CTRL)] & m::I2C_MST_DELAY_CTRL::I2C_SLV4_DLY_EN;
        const float ticks = delayed ? 1.0f + static_cast<float>(m::I2C_SLV4_CTRL::I2C_MST_DLY.get(v)) : 1.0f;
        slv4_due_ns_ = now_ns() + static_cast<std::int64_t>(ticks * kNsPerS / rate);
      }
      return;
    case Register::FIFO_R_W:
      return;
    default:
      regs_[a] = v;
      if (a == A(Register::GYRO_CONFIG) || a == A(Register::ACCEL_CONFIG) || a == A(Register::PWR_MGMT_2) ||
          (a >= A(Register::XG_OFFSET_H) && a <= A(Register::ZG_OFFSET_L)) ||
          (a >= A(Register::XA_OFFSET_H) && a <= A(Register::ZA_OFFSET_L)))
        render_data();  // simplification: the next sample shows the change at once
      return;
  }
}

Status SimMpu9250::host_gate(HostView& v, std::uint8_t reg, std::size_t len, bool is_read) noexcept {
  ++counters_.host_transfers;
  catch_up();
  const char* what = v.kind_ == hal::BusKind::Spi ? "sim-spi" : "sim-i2c";
  if (v.kind_ == hal::BusKind::Spi && reg > m::kSpiAddressMask)
    return v.err_.set(Status::InvalidArgument, what, "frame", 0, "register address above 0x7F");
  if (faults_.nack_all && v.kind_ == hal::BusKind::I2c)
    return v.err_.set(Status::Nack, what, "0x68", 0, "address not acknowledged (injected)");
  if (faults_.fail_every_nth != 0 && counters_.host_transfers % faults_.fail_every_nth == 0) {
    ++counters_.injected_failures;
    return v.err_.set(faults_.fail_status, what, "transfer", 0, "injected failure (every Nth transfer)");
  }
  if (faults_.fail_register >= 0 && faults_.fail_register >= reg &&
      faults_.fail_register < static_cast<int>(reg + len)) {
    ++counters_.injected_failures;
    return v.err_.set(faults_.fail_status, what, "transfer", 0, "injected failure on the chosen register");
  }
  if (v.kind_ == hal::BusKind::I2c && (regs_[A(Register::USER_CTRL)] & m::USER_CTRL::I2C_IF_DIS))
    return v.err_.set(Status::Nack, what, "0x68", 0, "I2C interface disabled (USER_CTRL.I2C_IF_DIS)");
  if (in_reset()) {
    ++counters_.accesses_during_reset;
    if (v.kind_ == hal::BusKind::I2c)
      return v.err_.set(Status::Nack, what, "0x68", 0, "chip in reset / start-up, not acknowledged");
    return Status::NoData;  // SPI: the caller sees zeros
  }
  if (v.kind_ == hal::BusKind::Spi && is_read) {
    bool sensor = false;
    for (std::size_t i = 0; i < len; ++i)
      sensor |= (reg + i >= A(Register::ACCEL_XOUT_H) && reg + i <= A(Register::EXT_SENS_DATA_23));
    if (sensor && !(regs_[A(Register::USER_CTRL)] & m::USER_CTRL::I2C_IF_DIS)) ++counters_.spi_without_i2c_if_dis;
  }
  return Status::Ok;
}

Status SimMpu9250::HostView::read(std::uint8_t reg, std::span<std::uint8_t> out, hal::Speed speed) noexcept {
  if (out.empty()) return err_.set(Status::InvalidArgument, "sim", "read", 0, "zero-length read");
  const Status g = sim_.host_gate(*this, reg, out.size(), true);
  if (g == Status::NoData) {  // SPI during reset: MISO stays low
    std::fill(out.begin(), out.end(), std::uint8_t{0});
    return Status::Ok;
  }
  if (g != Status::Ok) return g;
  if (kind_ == hal::BusKind::Spi) {
    if (speed == hal::Speed::SensorRead) {
      const bool fifo_burst = reg == A(Register::FIFO_R_W);
      for (std::size_t i = 0; i < out.size() && !fifo_burst; ++i)
        if (!fast_readable(static_cast<std::uint8_t>(reg + i))) {
          ++sim_.counters_.spi_fast_config_reads;
          break;
        }
    }
    // One full-duplex frame: byte 1 = read flag | address, then out.size() bytes clocked in.
    const std::uint8_t header = static_cast<std::uint8_t>(m::kSpiReadFlag | reg);
    sim_.mpu_read(static_cast<std::uint8_t>(header & m::kSpiAddressMask), out);
    if (speed == hal::Speed::SensorRead) sim_.spi_timing_errors(header, out);
  } else {
    sim_.mpu_read(reg, out);
  }
  return Status::Ok;
}

Status SimMpu9250::HostView::write(std::uint8_t reg, std::uint8_t value) noexcept {
  const Status g = sim_.host_gate(*this, reg, 1, false);
  if (g == Status::NoData) return Status::Ok;  // SPI write during reset is lost
  if (g != Status::Ok) return g;
  sim_.mpu_write(reg, value);
  return Status::Ok;
}

// ---- AK8963 bypass view ------------------------------------------------------------------------
Status SimMpu9250::AkView::read(std::uint8_t reg, std::span<std::uint8_t> out, hal::Speed) noexcept {
  ++sim_.counters_.host_transfers;
  sim_.catch_up();
  const std::uint8_t pin = sim_.regs_[A(Register::INT_PIN_CFG)], uc = sim_.regs_[A(Register::USER_CTRL)];
  if (sim_.faults_.fail_every_nth != 0 && sim_.counters_.host_transfers % sim_.faults_.fail_every_nth == 0) {
    ++sim_.counters_.injected_failures;
    return err_.set(sim_.faults_.fail_status, "sim-ak8963", "0x0C", 0, "injected failure (every Nth transfer)");
  }
  if (sim_.faults_.nack_all || !(pin & m::INT_PIN_CFG::BYPASS_EN) || (uc & m::USER_CTRL::I2C_MST_EN) ||
      (uc & m::USER_CTRL::I2C_IF_DIS) || sim_.in_reset())
    return err_.set(Status::Nack, "sim-ak8963", "0x0C", 0,
                    "not acknowledged: bypass needs INT_PIN_CFG.BYPASS_EN=1 and USER_CTRL.I2C_MST_EN=0");
  if (!sim_.ak_reachable()) return err_.set(Status::Nack, "sim-ak8963", "0x0C", 0, "AK8963 not acknowledged");
  sim_.ak_process(sim_.now_ns());
  (void)sim_.ak_read(reg, out);
  if (sim_.ak_read_hofl_) ++sim_.counters_.ak_overflows_delivered;
  return Status::Ok;
}

Status SimMpu9250::AkView::write(std::uint8_t reg, std::uint8_t value) noexcept {
  ++sim_.counters_.host_transfers;
  sim_.catch_up();
  const std::uint8_t pin = sim_.regs_[A(Register::INT_PIN_CFG)], uc = sim_.regs_[A(Register::USER_CTRL)];
  if (sim_.faults_.nack_all || !(pin & m::INT_PIN_CFG::BYPASS_EN) || (uc & m::USER_CTRL::I2C_MST_EN) ||
      (uc & m::USER_CTRL::I2C_IF_DIS) || sim_.in_reset() || !sim_.ak_reachable())
    return err_.set(Status::Nack, "sim-ak8963", "0x0C", 0, "not acknowledged (bypass closed or AK8963 absent)");
  sim_.ak_process(sim_.now_ns());
  (void)sim_.ak_write(reg, value);
  return Status::Ok;
}

// ---- AK8963 model ------------------------------------------------------------------------------
void SimMpu9250::ak_reset() noexcept {
  ak_.fill(0);
  ak_[AK(ak::Register::WIA)] = cfg_.ak_wia;
  ak_[AK(ak::Register::INFO)] = kAkInfoValue;
  ak_locked_ = false;
  ak_i2c_disabled_ = false;
  ak_single_pending_ = false;
  ak_powerdown_since_ns_ = now_ns();
  ak_ready_ns_ = now_ns() + cfg_.ak_reset_time_ns;
}

void SimMpu9250::ak_process(std::int64_t t_ns) noexcept {
  const ak::Mode mode = ak_mode();
  if (mode == ak::Mode::Continuous1 || mode == ak::Mode::Continuous2) {
    const std::int64_t period = mode == ak::Mode::Continuous2 ? ak::kContinuous2Period_ns : ak::kContinuous1Period_ns;
    int guard = 0;
    while (ak_next_meas_ns_ <= t_ns && guard < 4) {
      ak_measure(false);
      ak_next_meas_ns_ += period;
      ++guard;
    }
    if (ak_next_meas_ns_ <= t_ns)  // long gap: measurements in between are lost anyway
      ak_next_meas_ns_ = t_ns + period - (t_ns - ak_next_meas_ns_) % period;
  } else if ((mode == ak::Mode::Single || mode == ak::Mode::SelfTest) && ak_single_pending_ &&
             ak_next_meas_ns_ <= t_ns) {
    ak_single_pending_ = false;
    ak_measure(mode == ak::Mode::SelfTest);
    ak_[AK(ak::Register::CNTL1)] &= static_cast<std::uint8_t>(~ak::CNTL1::MODE.mask());  // back to power-down
    ak_powerdown_since_ns_ = ak_next_meas_ns_;
  }
}

void SimMpu9250::ak_measure(bool self_test) noexcept {
  ++counters_.ak_measurements;
  std::uint8_t& st1 = ak_[AK(ak::Register::ST1)];
  if (ak_locked_) {  // data protected until ST2 is read: this measurement is skipped
    st1 |= ak::ST1::DOR;
    return;
  }
  if (st1 & ak::ST1::DRDY) st1 |= ak::ST1::DOR;
  const bool bit16 = ak_[AK(ak::Register::CNTL1)] & ak::CNTL1::BIT;
  const float lsb = bit16 ? ak::kUtPerLsb16 : ak::kUtPerLsb14;
  const std::int32_t lim = bit16 ? ak::kMaxCode16 : ak::kMaxCode14;
  std::array<std::int16_t, 3> code{};
  bool hofl = faults_.mag_overflow;
  if (self_test) {
    code = cfg_.ak_self_test_counts;
  } else {
    const auto& ma = cur_.mag_uT;  // accel axes
    // Accel-axes field m = (h_y, h_x, -h_z)  <=>  AK8963 axes h = (m_y, m_x, -m_z)  (§4).
    std::array<float, 3> h = cfg_.mutation_wrong_mag_remap ? ma : std::array<float, 3>{ma[1], ma[0], -ma[2]};
    float sum = 0.0f;
    for (std::size_t i = 0; i < 3; ++i) {
      const float asa = (static_cast<float>(cfg_.asa[i]) + ak::kAsaOffset) / ak::kAsaDivisor;
      code[i] = saturate16(h[i] / (lsb * asa), -lim, lim);
      sum += std::fabs(h[i]);
    }
    if (sum >= ak::kOverflowSum_uT) hofl = true;
    mag_truth_ = ma;
  }
  if (hofl) ++counters_.ak_overflows;
  std::uint8_t* p = &ak_[AK(ak::Register::HXL)];
  std::array<std::uint8_t, 6> before{};
  std::copy_n(p, before.size(), before.begin());
  for (std::size_t i = 0; i < 3; ++i) {
    if (cfg_.mutation_mag_big_endian) put_be(p + 2 * i, code[i]);
    else put_le(p + 2 * i, code[i]);
  }
  if (hofl && std::equal(before.begin(), before.end(), p)) ++counters_.ak_overflows_repeated;
  ak_[AK(ak::Register::ST2)] =
      static_cast<std::uint8_t>((bit16 ? ak::ST2::BITM : 0u) | (hofl ? ak::ST2::HOFL : 0u));
  st1 |= ak::ST1::DRDY;
}

bool SimMpu9250::ak_read(std::uint8_t reg, std::span<std::uint8_t> out) noexcept {
  std::uint8_t a = reg;
  const bool fuse = ak_mode() == ak::Mode::FuseRom;
  bool drdy_seen = false;
  ak_read_hofl_ = false;
  for (auto& b : out) {
    if (a >= AK(ak::Register::ASAX) && a <= AK(ak::Register::ASAZ)) {
      b = fuse ? cfg_.asa[a - AK(ak::Register::ASAX)] : std::uint8_t{0};  // "not correct" outside fuse mode
    } else if (a < ak::kRegisterCount) {
      b = ak_[a];
    } else {
      b = 0;
    }
    if (a == AK(ak::Register::ST1) && (b & ak::ST1::DRDY)) drdy_seen = true;
    if (a >= AK(ak::Register::HXL) && a <= AK(ak::Register::HZH)) {
      if (!ak_locked_) {
        ak_locked_ = true;
        ak_[AK(ak::Register::ST1)] &= static_cast<std::uint8_t>(~ak::ST1::DOR);
      }
      ak_[AK(ak::Register::ST1)] &= static_cast<std::uint8_t>(~ak::ST1::DRDY);
    } else if (a == AK(ak::Register::ST2)) {
      ak_read_hofl_ = drdy_seen && (b & ak::ST2::HOFL);
      ak_locked_ = false;
      ak_[AK(ak::Register::ST1)] &= static_cast<std::uint8_t>(~ak::ST1::DRDY);
    }
    // Auto-increment wraps inside 0x00..0x0C and 0x10..0x12 (§3).
    if (a == ak::kWindow1Last) a = ak::kWindow1First;
    else if (a == ak::kWindow2Last) a = ak::kWindow2First;
    else a = static_cast<std::uint8_t>(a + 1);
  }
  return true;
}

bool SimMpu9250::ak_write(std::uint8_t reg, std::uint8_t v) noexcept {
  const std::int64_t t = now_ns();
  switch (static_cast<ak::Register>(reg)) {
    case ak::Register::CNTL1: {
      const auto old_mode = ak_mode();
      const auto new_mode = static_cast<ak::Mode>(ak::CNTL1::MODE.get(v));
      if (old_mode != ak::Mode::PowerDown && new_mode != ak::Mode::PowerDown && new_mode != old_mode)
        ++counters_.ak_mode_violations;  // must pass through power-down (D17)
      if (old_mode == ak::Mode::PowerDown && new_mode != ak::Mode::PowerDown &&
          t - ak_powerdown_since_ns_ < kAkPowerDownMin_ns)
        ++counters_.ak_mode_violations;  // less than 100 us in power-down
      ak_[AK(ak::Register::CNTL1)] = static_cast<std::uint8_t>(v & (ak::CNTL1::BIT | ak::CNTL1::MODE.mask()));
      switch (new_mode) {
        case ak::Mode::PowerDown:
          if (old_mode != ak::Mode::PowerDown) ak_powerdown_since_ns_ = t;
          ak_single_pending_ = false;
          break;
        case ak::Mode::Continuous1:
        case ak::Mode::Continuous2:
          ak_mode_start_ns_ = t;
          ak_next_meas_ns_ = t + ak::kMeasurementTime_ns;
          break;
        case ak::Mode::Single:
        case ak::Mode::SelfTest:
          ak_single_pending_ = true;
          ak_next_meas_ns_ = t + ak::kMeasurementTime_ns;
          break;
        default:
          break;
      }
      return true;
    }
    case ak::Register::CNTL2:
      if (v & ak::CNTL2::SRST) ak_reset();
      return true;
    case ak::Register::ASTC:
      ak_[reg] = static_cast<std::uint8_t>(v & ak::ASTC::SELF);
      return true;
    case ak::Register::I2CDIS:
      if (v == ak::kI2cDisableCode) ak_i2c_disabled_ = true;
      return true;
    default:
      return true;  // read-only registers ignore writes
  }
}

// ---- data-ready ----------------------------------------------------------------------------------
Status SimDataReady::wait(std::int64_t timeout_ns, hal::DataReadyEvent& ev) noexcept {
  ev = {};
  std::uint32_t missed = 0;
  std::int64_t quiet_since = -1;  // first sample time without a pin event in this wait
  for (;;) {
    // LATCH_INT_EN = 1: the pin stays asserted until INT_STATUS is cleared, so a new sample makes
    // no new edge while the previous status is still pending (RM 4.19).
    const bool pin_held = (sim_.peek(Register::INT_PIN_CFG) & m::INT_PIN_CFG::LATCH_INT_EN) &&
                          (sim_.peek(Register::INT_STATUS) & m::INT_STATUS::RAW_DATA_RDY_INT);
    std::int64_t t = 0;
    const Status st = sim_.advance(t);
    if (st == Status::NoData) return err_.set(Status::Disconnected, "sim", "data-ready", 0, "end of the sample source");
    if (st != Status::Ok) return err_.set(st, "sim", "sample source", 0, "the source failed");
    ++ticks_;
    if (clock_ != nullptr && t < clock_->now_ns()) {  // the caller was busy: this edge passed unseen
      ++missed;
      ++passed_unseen_;
      continue;
    }
    if (!(sim_.peek(Register::INT_ENABLE) & m::INT_ENABLE::RAW_RDY_EN) ||
        (sim_.peek(Register::PWR_MGMT_1) & m::PWR_MGMT_1::SLEEP) || pin_held) {
      // The pin does not move: the wait lasts timeout_ns of chip time (at least one sample).
      if (quiet_since < 0) quiet_since = t;
      if (t - quiet_since < timeout_ns) continue;
      if (clock_ != nullptr) clock_->set(t);
      missed_in_timeouts_ += missed;
      return Status::Timeout;
    }
    if (faults_.miss_every_nth != 0 && ticks_ % faults_.miss_every_nth == 0) {
      ++missed;
      ++injected_missed_;
      // A lost edge is no event either: the wait ends once the edges lost span more than
      // timeout_ns of chip time (with every edge lost, drdy-miss:1, it used to run through the whole
      // source in one wait); an edge that comes after a lost one is delivered, whatever the timeout.
      if (quiet_since < 0) quiet_since = t;
      if (t - quiet_since <= timeout_ns) continue;
      if (clock_ != nullptr) clock_->set(t);
      missed_in_timeouts_ += missed;
      return Status::Timeout;
    }
    ev.timestamp_ns = t;
    ev.missed = missed;
    if (faults_.late_every_nth != 0 && ticks_ % faults_.late_every_nth == 0) {
      ev.late = true;
      ++injected_late_;
      if (clock_ != nullptr) clock_->set(t + faults_.late_ns);
    } else if (clock_ != nullptr) {
      clock_->set(t);
    }
    ++events_;
    return Status::Ok;
  }
}

}  // namespace ahrs::drivers
