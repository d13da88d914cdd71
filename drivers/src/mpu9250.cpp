#include "ahrs/drivers/mpu9250.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "ahrs/drivers/ak8963_registers.hpp"

namespace ahrs::drivers {

namespace m = mpu9250;
namespace ak = ak8963;
using hal::Status;
using m::Register;

namespace {
constexpr std::size_t kImuBytes = 14;  // ACCEL_XOUT_H .. GYRO_ZOUT_L
constexpr std::size_t kMagBytes = 8;   // ST1 .. ST2
constexpr std::int64_t kPollPeriod_ns = 1'000'000;
constexpr std::int64_t kRecoveryRetry_ns = 1'000'000'000;
constexpr std::int64_t kProbeRetry_ns = 10'000'000;        // WHO_AM_I retry period after reset
constexpr std::int64_t kAkSelfTestTimeout_ns = 100'000'000;  // ST1.DRDY in self-test mode (9 ms max)
constexpr int kStartGuardSteps = 100000;                     // start(): state-machine steps at most
constexpr double kNsPerS = 1e9;
constexpr int kConfigRetries = 2;  // extra attempts for a failed configuration transfer
constexpr std::uint32_t kFailedCyclesBeforeVerify = 2;  // consecutive failed data cycles -> full read-back
// I2C_MST_EN cleared -> H_RESET: the transfer in flight ends first (ArduPilot waits 10 ms).
constexpr std::int64_t kMasterStopWait_ns = 10'000'000;
// FIFO frame temperature vs TEMP_OUT (ArduPilot's check, reference §6.4): within the first bound of
// the last register value it passes; otherwise TEMP_OUT is read and the second bound decides.
constexpr int kFifoTempNear_lsb = 400;
constexpr int kFifoTempFar_lsb = 800;
// Corrupt reads in a row after which ST2.BITM is no longer expected (the AK8963 may really have
// lost its 16-bit mode: its own watchdog then handles it, the IMU must not stop).
constexpr std::uint32_t kCorruptRunMax = 3;
bool is_bus_glitch(Status s) { return s == Status::BusError || s == Status::Nack; }
// Bytes a bus reads when nothing drives it (pull-ups: 0xFF; a stuck line / SPI during reset: 0x00).
constexpr std::uint8_t kBusIdleLow = 0x00;
constexpr std::uint8_t kBusIdleHigh = 0xFF;

std::int16_t be16(const std::uint8_t* p) {
  return static_cast<std::int16_t>(static_cast<std::uint16_t>((p[0] << 8) | p[1]));
}
std::int16_t le16(const std::uint8_t* p) {
  return static_cast<std::int16_t>(static_cast<std::uint16_t>((p[1] << 8) | p[0]));
}
const char* who_am_i_meaning(std::uint8_t v) {
  switch (v) {
    case m::kWhoAmIMpu6500: return "MPU-6500 (accel+gyro only, no AK8963 magnetometer)";
    case m::kWhoAmIMpu6050: return "MPU-6050 / MPU-9150 family (different register map)";
    case m::kWhoAmIMpu6515: return "MPU-6515 (no magnetometer)";
    case m::kWhoAmIMpu6880: return "MPU-6880 (no magnetometer)";
    case kBusIdleLow:
    case kBusIdleHigh: return "no device answering (bus stuck low/high)";
    default: return "unknown device";
  }
}
const char* reg_name(std::uint8_t r) {
  switch (static_cast<Register>(r)) {
    case Register::SMPLRT_DIV: return "SMPLRT_DIV";
    case Register::CONFIG: return "CONFIG";
    case Register::GYRO_CONFIG: return "GYRO_CONFIG";
    case Register::ACCEL_CONFIG: return "ACCEL_CONFIG";
    case Register::ACCEL_CONFIG2: return "ACCEL_CONFIG2";
    case Register::FIFO_EN: return "FIFO_EN";
    case Register::I2C_MST_CTRL: return "I2C_MST_CTRL";
    case Register::I2C_SLV0_ADDR: return "I2C_SLV0_ADDR";
    case Register::I2C_SLV0_REG: return "I2C_SLV0_REG";
    case Register::I2C_SLV0_CTRL: return "I2C_SLV0_CTRL";
    case Register::I2C_SLV4_CTRL: return "I2C_SLV4_CTRL";
    case Register::I2C_MST_STATUS: return "I2C_MST_STATUS";
    case Register::INT_PIN_CFG: return "INT_PIN_CFG";
    case Register::INT_ENABLE: return "INT_ENABLE";
    case Register::INT_STATUS: return "INT_STATUS";
    case Register::ACCEL_XOUT_H: return "ACCEL_XOUT_H";
    case Register::I2C_MST_DELAY_CTRL: return "I2C_MST_DELAY_CTRL";
    case Register::SIGNAL_PATH_RESET: return "SIGNAL_PATH_RESET";
    case Register::USER_CTRL: return "USER_CTRL";
    case Register::PWR_MGMT_1: return "PWR_MGMT_1";
    case Register::PWR_MGMT_2: return "PWR_MGMT_2";
    case Register::FIFO_COUNTH: return "FIFO_COUNTH";
    case Register::FIFO_R_W: return "FIFO_R_W";
    case Register::WHO_AM_I: return "WHO_AM_I";
    default: return "register";
  }
}

constexpr std::uint8_t mode(ak::Mode md, bool bit16) {
  return static_cast<std::uint8_t>(ak::CNTL1::MODE.put(static_cast<std::uint8_t>(md)) | (bit16 ? ak::CNTL1::BIT : 0u));
}
}  // namespace

Mpu9250::Mpu9250(hal::RegisterBus& bus, hal::Clock& clock, const Mpu9250Config& cfg, MagAdapter* mag) noexcept
    : bus_(bus), clock_(clock), cfg_(cfg), mag_(mag), ak_(mag, health_) {}

float Mpu9250::sample_rate_hz() const noexcept {
  return m::sample_rate_hz(cfg_.gyro_fchoice_b, static_cast<std::uint8_t>(cfg_.gyro_dlpf), cfg_.smplrt_div);
}

std::int64_t Mpu9250::sample_period_ns() const noexcept {
  return static_cast<std::int64_t>(std::llround(kNsPerS / static_cast<double>(sample_rate_hz())));
}

std::int64_t Mpu9250::mag_op_timeout_ns() const noexcept {
  return std::max(cfg_.mag_op_timeout_ns, kSlv4TimeoutPeriods * sample_period_ns());
}

std::int64_t Mpu9250::mag_silence_timeout_ns() const noexcept {
  // SLV0 (or the bypass read) runs every 1 + I2C_MST_DLY samples, at most at mag_read_rate_hz.
  const std::int64_t read_period = std::max(static_cast<std::int64_t>(1 + mag_dly_) * sample_period_ns(),
      static_cast<std::int64_t>(std::llround(kNsPerS / static_cast<double>(cfg_.mag_read_rate_hz))));
  return std::max(cfg_.mag_silence_timeout_ns, kMagSilencePeriods * read_period);
}

// ---- validation --------------------------------------------------------------------------------
Status Mpu9250::validate(const Mpu9250Config& c, hal::BusKind bus, const MagAdapter* mag, hal::ErrorInfo& err) noexcept {
  char d[160];
  auto bad = [&](const char* field) { return err.set(Status::InvalidArgument, "mpu9250 config", field, 0, d); };
  if (static_cast<unsigned>(c.gyro_range) > 3) {
    std::snprintf(d, sizeof d, "%u is not a GYRO_FS_SEL code (0..3 = 250/500/1000/2000 dps)", static_cast<unsigned>(c.gyro_range));
    return bad("gyro_range");
  }
  if (static_cast<unsigned>(c.accel_range) > 3) {
    std::snprintf(d, sizeof d, "%u is not an ACCEL_FS_SEL code (0..3 = 2/4/8/16 g)", static_cast<unsigned>(c.accel_range));
    return bad("accel_range");
  }
  if (static_cast<unsigned>(c.gyro_dlpf) > m::CONFIG::DLPF_CFG.max_value()) {
    std::snprintf(d, sizeof d, "%u is not a DLPF_CFG code (0..7)", static_cast<unsigned>(c.gyro_dlpf));
    return bad("gyro_dlpf");
  }
  if (static_cast<unsigned>(c.accel_dlpf) > m::ACCEL_CONFIG2::A_DLPFCFG.max_value()) {
    std::snprintf(d, sizeof d, "%u is not an A_DLPFCFG code (0..7)", static_cast<unsigned>(c.accel_dlpf));
    return bad("accel_dlpf");
  }
  if (c.gyro_fchoice_b > m::GYRO_CONFIG::FCHOICE_B.max_value()) {
    std::snprintf(d, sizeof d, "%u is not an FCHOICE_B value (0..3; 0 = DLPF in use)", c.gyro_fchoice_b);
    return bad("gyro_fchoice_b");
  }
  const auto dlpf = static_cast<std::uint8_t>(c.gyro_dlpf);
  if (c.smplrt_div != 0 && !m::smplrt_div_applies(c.gyro_fchoice_b, dlpf)) {
    std::snprintf(d, sizeof d,
                  "%u is ignored at FCHOICE_B=%u DLPF_CFG=%u (%.0f Hz); it applies only with FCHOICE_B=0, "
                  "DLPF_CFG 1..6 (RM 4.4)",
                  c.smplrt_div, c.gyro_fchoice_b, dlpf,
                  static_cast<double>(m::internal_rate_hz(c.gyro_fchoice_b, dlpf)));
    return bad("smplrt_div");
  }
  if (!(c.mag_read_rate_hz > 0.0f) || !std::isfinite(c.mag_read_rate_hz)) {
    std::snprintf(d, sizeof d, "%g Hz must be a positive number", static_cast<double>(c.mag_read_rate_hz));
    return bad("mag_read_rate_hz");
  }
  if (mag != nullptr && mag->path() == MagPath::Bypass && bus == hal::BusKind::Spi) {
    std::snprintf(d, sizeof d, "the AK8963 bypass path needs an I2C host; on SPI use the internal master");
    return bad("mag path");
  }
  if (c.reset_wait_ns <= 0 || c.signal_path_reset_wait_ns < 0 || c.wake_wait_ns < 0 || c.probe_timeout_ns <= 0 ||
      c.mag_op_timeout_ns <= 0 || c.mag_silence_timeout_ns <= 0) {
    std::snprintf(d, sizeof d, "waits and timeouts must be positive");
    return bad("timing");
  }
  return Status::Ok;
}

// ---- bus helpers -------------------------------------------------------------------------------
Status Mpu9250::wr(Register r, std::uint8_t v) noexcept {
  Status s = bus_.write(m::addr(r), v);
  // Configuration writes are idempotent: retry a glitch (each failure is counted).
  for (int retry = 0; s != Status::Ok && is_bus_glitch(s) && retry < kConfigRetries; ++retry) {
    ++health_.bus_errors;
    s = bus_.write(m::addr(r), v);
  }
  if (s != Status::Ok) {
    char d[150];
    std::snprintf(d, sizeof d, "write 0x%02X to %s (0x%02X): %.90s", v, reg_name(m::addr(r)), m::addr(r),
                  bus_.last_error().message);
    err_.set(s, "mpu9250", "", 0, d);
  }
  return s;
}

Status Mpu9250::rd(Register r, std::span<std::uint8_t> out, hal::Speed speed) noexcept {
  Status s = bus_.read(m::addr(r), out, speed);
  // Outside the running data path (start-up, recovery) a read without side effects is retried.
  const bool retry_ok = state_ != State::Running && r != Register::FIFO_R_W && r != Register::INT_STATUS &&
                        r != Register::I2C_MST_STATUS && r != Register::WHO_AM_I;
  for (int retry = 0; retry_ok && s != Status::Ok && is_bus_glitch(s) && retry < kConfigRetries; ++retry) {
    ++health_.bus_errors;
    s = bus_.read(m::addr(r), out, speed);
  }
  if (s != Status::Ok) {
    char d[150];
    std::snprintf(d, sizeof d, "read %zu bytes from %s (0x%02X): %.90s", out.size(), reg_name(m::addr(r)), m::addr(r),
                  bus_.last_error().message);
    err_.set(s, "mpu9250", "", 0, d);
  }
  return s;
}

Status Mpu9250::check_who_am_i(std::uint8_t v) noexcept {
  if (v == m::kWhoAmIMpu9250 || v == m::kWhoAmIMpu9255) {
    who_am_i_ = v;
    six_axis_ = false;
    return Status::Ok;
  }
  if (v == m::kWhoAmIMpu6500) {  // sold as MPU-9250 without the AK8963: ArduPilot runs it 6-axis
    who_am_i_ = v;
    six_axis_ = true;
    return Status::Ok;
  }
  char d[150];
  std::snprintf(
      d, sizeof d,
      "read 0x%02X = %s; this driver needs 0x71 (MPU-9250), 0x73 (MPU-9255) or 0x70 (MPU-6500, 6-axis)", v,
      who_am_i_meaning(v));
  return err_.set(Status::WrongDevice, "mpu9250", "WHO_AM_I (0x75)", 0, d);
}

// ---- configuration table -----------------------------------------------------------------------
void Mpu9250::add(Register r, std::uint8_t value, std::uint8_t set, std::uint8_t clear, Phase ph) noexcept {
  if (n_entries_ < table_.size()) table_[n_entries_++] = Entry{m::addr(r), value, set, clear, ph};
}

void Mpu9250::build_table() noexcept {
  n_entries_ = 0;
  health_idx_ = 0;
  const bool spi = bus_.kind() == hal::BusKind::Spi;
  const bool use_mag = mag_ != nullptr && !six_axis_;
  const bool master = use_mag && mag_->path() == MagPath::InternalMaster;
  const bool bypass = use_mag && mag_->path() == MagPath::Bypass;
  auto exact = [&](Register r, std::uint8_t v, Phase ph) { add(r, v, v, static_cast<std::uint8_t>(~v), ph); };

  const std::uint8_t pm1 = m::PWR_MGMT_1::CLKSEL.put(m::PWR_MGMT_1::kClkAutoPll);
  add(Register::PWR_MGMT_1, pm1, pm1,
      m::PWR_MGMT_1::SLEEP | m::PWR_MGMT_1::CYCLE | m::PWR_MGMT_1::GYRO_STANDBY | m::PWR_MGMT_1::PD_PTAT, Phase::Base);
  exact(Register::PWR_MGMT_2, 0, Phase::Base);
  exact(Register::SMPLRT_DIV, cfg_.smplrt_div, Phase::Base);
  const std::uint8_t config = static_cast<std::uint8_t>(m::CONFIG::DLPF_CFG.put(static_cast<std::uint8_t>(cfg_.gyro_dlpf)) |
                                                        (cfg_.fifo ? m::CONFIG::FIFO_MODE : 0u));
  exact(Register::CONFIG, config, Phase::Base);
  exact(Register::GYRO_CONFIG,
        static_cast<std::uint8_t>(m::GYRO_CONFIG::GYRO_FS_SEL.put(static_cast<std::uint8_t>(cfg_.gyro_range)) |
                                  m::GYRO_CONFIG::FCHOICE_B.put(cfg_.gyro_fchoice_b)),
        Phase::Base);
  exact(Register::ACCEL_CONFIG, m::ACCEL_CONFIG::ACCEL_FS_SEL.put(static_cast<std::uint8_t>(cfg_.accel_range)), Phase::Base);
  const std::uint8_t ac2 = static_cast<std::uint8_t>(m::ACCEL_CONFIG2::A_DLPFCFG.put(static_cast<std::uint8_t>(cfg_.accel_dlpf)) |
                                                     (cfg_.accel_dlpf_bypass ? m::ACCEL_CONFIG2::ACCEL_FCHOICE_B : 0u));
  // bits 7:4 are reserved (D12): not checked
  add(Register::ACCEL_CONFIG2, ac2, ac2,
      static_cast<std::uint8_t>(~ac2 & (m::ACCEL_CONFIG2::ACCEL_FCHOICE_B | m::ACCEL_CONFIG2::A_DLPFCFG.mask())), Phase::Base);
  const std::uint8_t pin = static_cast<std::uint8_t>(
      (cfg_.int_active_low ? m::INT_PIN_CFG::ACTL : 0u) | (cfg_.int_open_drain ? m::INT_PIN_CFG::OPEN : 0u) |
      (cfg_.int_latched ? m::INT_PIN_CFG::LATCH_INT_EN : 0u) |
      (cfg_.int_any_read_clears ? m::INT_PIN_CFG::INT_ANYRD_2CLEAR : 0u) | (bypass ? m::INT_PIN_CFG::BYPASS_EN : 0u));
  exact(Register::INT_PIN_CFG, pin, Phase::Base);
  exact(Register::INT_ENABLE, cfg_.data_ready_interrupt ? m::INT_ENABLE::RAW_RDY_EN : std::uint8_t{0}, Phase::Base);
  if (master) {
    exact(Register::I2C_MST_CTRL,
          static_cast<std::uint8_t>(m::I2C_MST_CTRL::WAIT_FOR_ES | m::I2C_MST_CTRL::I2C_MST_P_NSR |
                                    m::I2C_MST_CTRL::I2C_MST_CLK.put(m::I2C_MST_CTRL::kClk400kHz)),
          Phase::Base);
  }
  const std::uint8_t uc = static_cast<std::uint8_t>((spi ? m::USER_CTRL::I2C_IF_DIS : 0u) |
                                                    (master ? m::USER_CTRL::I2C_MST_EN : 0u) |
                                                    (cfg_.fifo ? m::USER_CTRL::FIFO_EN : 0u));
  user_ctrl_base_ = static_cast<std::uint8_t>(uc & ~m::USER_CTRL::FIFO_EN);
  // I2C_IF_DIS may read back 0 on some parts (D6): written, never checked.
  add(Register::USER_CTRL, user_ctrl_base_, static_cast<std::uint8_t>(uc & ~m::USER_CTRL::I2C_IF_DIS),
      static_cast<std::uint8_t>(~uc & (m::USER_CTRL::FIFO_EN | m::USER_CTRL::I2C_MST_EN)), Phase::Base);

  // Magnetometer streaming: SLV0 reads ST1..ST2 (8 bytes) every 1 + I2C_MST_DLY samples.
  const float ratio = sample_rate_hz() / cfg_.mag_read_rate_hz;
  const float dly_f = std::clamp(std::floor(ratio) - 1.0f, 0.0f, static_cast<float>(m::I2C_SLV4_CTRL::I2C_MST_DLY.max_value()));
  mag_dly_ = master ? static_cast<std::uint8_t>(dly_f) : 0;
  silence_ns_ = mag_silence_timeout_ns();
  if (master) {
    exact(Register::I2C_SLV0_ADDR,
          static_cast<std::uint8_t>(m::I2C_SLV_ADDR::RNW | m::I2C_SLV_ADDR::ID.put(ak::kI2cAddress)), Phase::MagStream);
    exact(Register::I2C_SLV0_REG, ak::addr(ak::Register::ST1), Phase::MagStream);
    exact(Register::I2C_SLV0_CTRL,
          static_cast<std::uint8_t>(m::I2C_SLV_CTRL::EN | m::I2C_SLV_CTRL::LENG.put(static_cast<std::uint8_t>(kMagBytes))),
          Phase::MagStream);
    const std::uint8_t d = m::I2C_SLV4_CTRL::I2C_MST_DLY.put(mag_dly_);
    add(Register::I2C_SLV4_CTRL, d, d, static_cast<std::uint8_t>(m::I2C_SLV4_CTRL::I2C_MST_DLY.mask() & ~d), Phase::MagStream);
    exact(Register::I2C_MST_DELAY_CTRL,
          static_cast<std::uint8_t>(m::I2C_MST_DELAY_CTRL::DELAY_ES_SHADOW |
                                    (mag_dly_ > 0 ? m::I2C_MST_DELAY_CTRL::I2C_SLV0_DLY_EN : 0u)),
          Phase::MagStream);
  }
  fifo_sources_ = 0;
  if (cfg_.fifo) {
    fifo_sources_ = static_cast<std::uint8_t>(m::FIFO_EN::ACCEL | m::FIFO_EN::TEMP_OUT | m::FIFO_EN::GYRO_XOUT |
                                              m::FIFO_EN::GYRO_YOUT | m::FIFO_EN::GYRO_ZOUT |
                                              (master ? m::FIFO_EN::SLV_0 : 0u));
    exact(Register::FIFO_EN, fifo_sources_, Phase::Fifo);
  }
}

Status Mpu9250::write_phase(Phase ph) noexcept {
  for (std::size_t i = 0; i < n_entries_; ++i) {
    if (table_[i].phase != ph || table_[i].reg == m::addr(Register::FIFO_EN)) continue;
    const Status s = wr(static_cast<Register>(table_[i].reg), table_[i].value);
    if (s != Status::Ok) return s;
  }
  return Status::Ok;
}

Status Mpu9250::fifo_reset() noexcept {  // reference §6.4 reset procedure
  Status s = wr(Register::FIFO_EN, 0);
  if (s == Status::Ok) s = wr(Register::USER_CTRL, static_cast<std::uint8_t>(user_ctrl_base_ | m::USER_CTRL::FIFO_RST));
  if (s == Status::Ok) s = wr(Register::USER_CTRL, static_cast<std::uint8_t>(user_ctrl_base_ | m::USER_CTRL::FIFO_EN));
  if (s == Status::Ok) s = wr(Register::FIFO_EN, fifo_sources_);
  backlog_ = 0;
  return s;
}

// ---- start-up state machine --------------------------------------------------------------------
Status Mpu9250::start() noexcept {
  err_.clear();
  if (const Status v = validate(cfg_, bus_.kind(), mag_, err_); v != Status::Ok) {
    state_ = State::Failed;
    return v;
  }
  state_ = State::Reset;
  recovering_ = false;
  for (int guard = 0; guard < kStartGuardSteps; ++guard) {
    const Status s = step();
    if (s == Status::Ok) return s;
    if (s != Status::NoData) {
      state_ = State::Failed;
      return s;
    }
    if (clock_.now_ns() < deadline_) {
      const Status z = clock_.sleep_until(deadline_);
      if (z != Status::Ok) return err_.set(z, "mpu9250", "start", 0, "clock sleep failed");
    }
  }
  state_ = State::Failed;
  return err_.set(Status::Timeout, "mpu9250", "start", 0, "start-up state machine did not finish");
}

bool Mpu9250::request_reset(const char* why) noexcept {
  if (state_ != State::Running) return false;
  char d[150];
  std::snprintf(d, sizeof d, "%s: resetting the chip", why != nullptr ? why : "reset requested");
  err_.set(Status::IoError, "mpu9250", "reset request", 0, d);
  begin_recovery();
  return true;
}

void Mpu9250::begin_recovery() noexcept {
  ++health_.resets;
  recovering_ = true;
  state_ = State::Reset;
  have_imu_ = false;
  ak_.forget_block();
  backlog_ = 0;
  st2_bitm_seen_ = false;
}

Ak8963Timing Mpu9250::ak_timing() const noexcept {
  Ak8963Timing t;
  t.op_timeout_ns = mag_op_timeout_ns();
  t.reset_timeout_ns = cfg_.mag_reset_timeout_ns;
  return t;
}

Status Mpu9250::step() noexcept {
  const std::int64_t now = clock_.now_ns();
  deadline_ = now;
  switch (state_) {
    case State::Idle:
    case State::Failed:
    case State::Running:
      return state_ == State::Running ? Status::Ok : err_.set(Status::InvalidArgument, "mpu9250", "read", 0, "not started");
    case State::Reset:
      return state_stop_master(now);
    case State::StopMaster:
      return state_reset(now);
    case State::WaitReset:
      if (now < probe_deadline_ - cfg_.probe_timeout_ns) {
        deadline_ = probe_deadline_ - cfg_.probe_timeout_ns;
        return Status::NoData;
      }
      state_ = State::Probe;
      [[fallthrough]];
    case State::Probe:
      return state_probe(now);
    case State::WaitSignalPath:
      state_ = State::Wake;
      return Status::NoData;  // deadline was set when entering
    case State::Wake:
      if (const Status w = wr(Register::PWR_MGMT_1, m::PWR_MGMT_1::CLKSEL.put(m::PWR_MGMT_1::kClkAutoPll)); w != Status::Ok)
        return w;
      deadline_ = now + cfg_.wake_wait_ns;
      state_ = State::WaitWake;
      return Status::NoData;
    case State::WaitWake:
      state_ = State::Configure;
      return Status::NoData;
    case State::Configure:
      return state_configure(now);
    case State::MagInit:
      return state_mag_init(now);
    case State::MagStream:
      return state_mag_stream(now);
    case State::FifoSetup:
      if (const Status w = fifo_reset(); w != Status::Ok) return w;
      state_ = State::Verify;
      return Status::NoData;
    case State::Verify:
      return state_verify();
  }
  return Status::InvalidArgument;
}

// Aux-bus safety before H_RESET (reference §6.1): H_RESET does not reset the AK8963, so a reset
// that cuts an internal-master transfer short can leave it holding the auxiliary bus. ArduPilot
// clears I2C_MST_EN and waits 10 ms first. Done when USER_CTRL says the master runs (failures are
// expected when the chip is itself in reset; the probe decides).
Status Mpu9250::state_stop_master(std::int64_t now) noexcept {
  const bool spi = bus_.kind() == hal::BusKind::Spi;
  std::uint8_t uc = 0;
  const bool master_on =
      bus_.read(m::addr(Register::USER_CTRL), std::span<std::uint8_t>(&uc, 1)) == Status::Ok &&
      uc != kBusIdleHigh && (uc & m::USER_CTRL::I2C_MST_EN) != 0;
  (void)bus_.write(m::addr(Register::USER_CTRL), spi ? m::USER_CTRL::I2C_IF_DIS : std::uint8_t{0});
  mag_ok_ = false;
  have_imu_ = false;
  state_ = State::StopMaster;
  if (master_on) {
    master_stopped_ = true;
    deadline_ = now + kMasterStopWait_ns;
  }
  return Status::NoData;
}

Status Mpu9250::state_reset(std::int64_t now) noexcept {
  const bool spi = bus_.kind() == hal::BusKind::Spi;
  if (master_stopped_) {
    // The master is idle now: reset it, which also frees a slave left mid-transfer (PX4 pulses
    // I2C_MST_RST in its reset sequence; during a transfer it would hang the slave itself).
    (void)bus_.write(
        m::addr(Register::USER_CTRL),
        static_cast<std::uint8_t>((spi ? m::USER_CTRL::I2C_IF_DIS : 0u) | m::USER_CTRL::I2C_MST_RST));
    master_stopped_ = false;
  }
  (void)bus_.write(m::addr(Register::PWR_MGMT_1), m::PWR_MGMT_1::H_RESET);
  deadline_ = now + cfg_.reset_wait_ns;
  probe_deadline_ = deadline_ + cfg_.probe_timeout_ns;
  state_ = State::WaitReset;
  return Status::NoData;
}

Status Mpu9250::state_probe(std::int64_t now) noexcept {
  const bool spi = bus_.kind() == hal::BusKind::Spi;
  std::uint8_t v = 0;
  const Status s = rd(Register::WHO_AM_I, std::span<std::uint8_t>(&v, 1));
  if (s != Status::Ok || v == kBusIdleLow || v == kBusIdleHigh) {
    if (now < probe_deadline_) {
      if (s != Status::Ok) ++health_.bus_errors;  // retried: counted here (else by the caller)
      deadline_ = now + kProbeRetry_ns;
      return Status::NoData;
    }
    if (s != Status::Ok) return s;  // err_ says which transfer failed and why
    return check_who_am_i(v);
  }
  if (const Status w = check_who_am_i(v); w != Status::Ok) return w;
  if (spi) {  // right after start-up, so the part cannot fall into I2C mode (PS §7.1)
    if (const Status w = wr(Register::USER_CTRL, m::USER_CTRL::I2C_IF_DIS); w != Status::Ok) return w;
  }
  if (const Status w = wr(Register::SIGNAL_PATH_RESET, m::SIGNAL_PATH_RESET::ALL); w != Status::Ok) return w;
  deadline_ = now + cfg_.signal_path_reset_wait_ns;
  state_ = State::WaitSignalPath;
  return Status::NoData;
}

Status Mpu9250::state_configure(std::int64_t now) noexcept {
  build_table();
  if (const Status w = write_phase(Phase::Base); w != Status::Ok) return w;
  const bool use_mag = mag_ != nullptr && !six_axis_;
  // SLV4 runs once per sample tick: the AK8963 set-up runs at 1 kHz (SMPLRT_DIV 0), not at a
  // low configured rate (4 Hz: 9 operations x 250 ms); MagStream restores the divider.
  if (use_mag && mag_->path() == MagPath::InternalMaster && cfg_.smplrt_div != 0)
    if (const Status w = wr(Register::SMPLRT_DIV, 0); w != Status::Ok) return w;
  if (use_mag) {
    mag_->set_master_delay(0);
    ak_.begin(now, ak_timing());
    state_ = State::MagInit;
  } else {
    ak_.off();
    state_ = cfg_.fifo ? State::FifoSetup : State::Verify;
  }
  return Status::NoData;
}

Status Mpu9250::state_mag_init(std::int64_t now) noexcept {
  const Status s = ak_.step(now, deadline_);
  if (s == Status::NoData) return s;
  if (s != Status::Ok) {
    err_ = ak_.last_error();
    if (!recovering_) return s;  // start(): a missing magnetometer is an error
    // Recovery: a dead magnetometer does not stop the IMU. Stream without it (6-axis, samples
    // flagged kSampleMagInvalid) and set the AK8963 alone up again later (mag_service()).
    if (s == Status::Nack)
      ++health_.mag_nacks;
    else
      ++health_.bus_errors;
    ak_.fail(now + cfg_.mag_retry_ns);
  }
  state_ = State::MagStream;
  return Status::NoData;
}

Status Mpu9250::state_mag_stream(std::int64_t now) noexcept {
  if (mag_->path() == MagPath::InternalMaster && cfg_.smplrt_div != 0)
    if (const Status w = wr(Register::SMPLRT_DIV, cfg_.smplrt_div); w != Status::Ok) return w;
  if (const Status w = write_phase(Phase::MagStream); w != Status::Ok) return w;
  mag_->set_master_delay(mag_dly_);
  mag_ok_ = true;
  ak_.forget_block();
  ak_.touch(now);
  next_bypass_read_ns_ = now;
  state_ = cfg_.fifo ? State::FifoSetup : State::Verify;
  return Status::NoData;
}

Status Mpu9250::state_verify() noexcept {
  for (std::size_t i = 0; i < n_entries_; ++i) {
    const Entry& e = table_[i];
    std::uint8_t v = 0;
    if (const Status s = rd(static_cast<Register>(e.reg), std::span<std::uint8_t>(&v, 1)); s != Status::Ok)
      return s;
    if ((v & e.set) != e.set || (v & e.clear) != 0) {
      ++health_.bad_register;
      char d[150];
      std::snprintf(d, sizeof d,
                    "%s (0x%02X) reads 0x%02X after writing 0x%02X (bits 0x%02X must be set, 0x%02X clear)",
                    reg_name(e.reg), e.reg, v, e.value, e.set, e.clear);
      return err_.set(Status::IoError, "mpu9250", "configuration read-back", 0, d);
    }
  }
  std::uint8_t st = 0;
  if (const Status s = rd(Register::INT_STATUS, std::span<std::uint8_t>(&st, 1)); s != Status::Ok) return s;
  state_ = State::Running;
  if (recovering_) pending_flags_ |= kSampleReconfigured;
  recovering_ = false;
  return Status::Ok;
}

// The AK8963 alone, while the IMU streams (PX4 resets only the AK8963): a silent magnetometer is
// set up again from its soft reset, one transfer per cycle; a failed set-up is retried after
// mag_retry_ns. Meanwhile the samples are flagged kSampleMagInvalid (6-axis).
void Mpu9250::mag_service(std::int64_t now) noexcept {
  if (!mag_ok_) return;
  switch (ak_.state()) {
    case Ak8963::State::Off:
      return;
    case Ak8963::State::Streaming:
      if (!ak_.silent(now, silence_ns_)) return;
      ++health_.mag_resets;
      err_.set(Status::IoError, "mpu9250", "AK8963", 0,
               "no new measurement within the silence timeout; setting the AK8963 up again (IMU streaming, "
               "6-axis)");
      ak_.begin(now, ak_timing());
      ak_deadline_ = now;
      return;
    case Ak8963::State::Backoff:
      if (now < ak_.retry_at()) return;
      ++health_.mag_resets;
      ak_.begin(now, ak_timing());
      ak_deadline_ = now;
      return;
    case Ak8963::State::Init:
      break;
  }
  if (now < ak_deadline_) return;
  const Status s = ak_.step(now, ak_deadline_);
  if (s == Status::NoData || s == Status::Ok) return;
  err_ = ak_.last_error();
  if (s == Status::Nack)
    ++health_.mag_nacks;
  else
    ++health_.bus_errors;
  ak_.fail(now + cfg_.mag_retry_ns);
}
// ---- data path ---------------------------------------------------------------------------------
void Mpu9250::health_step() noexcept {
  const bool master = mag_ok_ && mag_->path() == MagPath::InternalMaster;
  const std::size_t slots = n_entries_ + (master ? 1u : 0u);
  if (slots == 0) return;
  const std::size_t idx = health_idx_++ % slots;
  std::uint8_t v = 0;
  if (idx == n_entries_) {  // the internal master's NACK bits
    // Read-clear: not while the AK8963 is set up through SLV4, whose DONE bit it would take.
    if (ak_.state() == Ak8963::State::Init) return;
    if (rd(Register::I2C_MST_STATUS, std::span<std::uint8_t>(&v, 1)) != Status::Ok) {
      ++health_.bus_errors;
      return;
    }
    if (v & m::I2C_MST_STATUS::I2C_SLV0_NACK) ++health_.mag_nacks;
    return;
  }
  const Entry& e = table_[idx];
  if (rd(static_cast<Register>(e.reg), std::span<std::uint8_t>(&v, 1)) != Status::Ok) {
    ++health_.bus_errors;
    return;
  }
  if ((v & e.set) != e.set || (v & e.clear) != 0) {
    ++health_.bad_register;
    char d[150];
    std::snprintf(d, sizeof d, "%s (0x%02X) reads 0x%02X, configured 0x%02X: chip reset or brown-out; reconfiguring",
                  reg_name(e.reg), e.reg, v, e.value);
    err_.set(Status::IoError, "mpu9250", "health read-back", 0, d);
    begin_recovery();
  }
}

void Mpu9250::convert(const std::uint8_t* imu, const std::uint8_t* mag8, std::int64_t t_ns, ImuSample& out) noexcept {
  out.t_ns = t_ns;
  const float alsb = m::kAccelLsbPerG[static_cast<std::size_t>(cfg_.accel_range)];
  const float glsb = m::kGyroLsbPerDps[static_cast<std::size_t>(cfg_.gyro_range)];
  std::array<float, 3> a{}, g{};
  for (std::size_t i = 0; i < 3; ++i) {
    const std::int16_t ra = be16(imu + 2 * i), rg = be16(imu + 8 + 2 * i);
    if (ra == m::kRawMax || ra == m::kRawMin) out.flags |= kSampleAccSaturated;
    if (rg == m::kRawMax || rg == m::kRawMin) out.flags |= kSampleGyrSaturated;
    a[i] = static_cast<float>(ra) / alsb * m::kStandardGravity_ms2;
    g[i] = static_cast<float>(rg) / glsb * m::kRadPerDeg;
  }
  out.acc_ms2 = a;
  out.gyr_rads = g;
  out.temp_degC = static_cast<float>(be16(imu + 6)) / m::kTempLsbPerDegC + m::kTempOffsetDegC;
  if (mag_ok_ && ak_.streaming()) {
    ak_.fill(mag8, clock_.now_ns(), out);
  } else {
    out.flags |= kSampleMagInvalid;  // no magnetometer, or it is being set up again: 6-axis
  }
}

// Not running: the start-up / recovery state machine, one step per call.
Status Mpu9250::read_not_running(std::int64_t now) noexcept {
  if (state_ == State::Failed) {  // a recovery attempt failed: retry after a pause
    if (now < deadline_) return Status::NoData;
    state_ = State::Reset;
  }
  if (now < deadline_) return Status::NoData;
  const Status s = step();
  if (s == Status::NoData || s == Status::Ok) return Status::NoData;
  if (s == Status::BusError || s == Status::Nack) ++health_.bus_errors;
  state_ = State::Failed;  // recovering_ stays true: retry later
  deadline_ = now + kRecoveryRetry_ns;
  return s;
}

// A failed data transfer. Two failed data cycles in a row: the chip may be resetting (it NACKs
// during its reset), so the whole table is read back before data is delivered again.
Status Mpu9250::data_failed(Status s) noexcept {
  ++health_.bus_errors;
  if (++failed_cycles_ >= kFailedCyclesBeforeVerify) verify_all_ = true;
  return s;
}

// This cycle's sensor bytes: one burst from INT_STATUS (register mode) or one FIFO frame. Ok with
// `imu` (and `mag8` for the internal master) pointing into `buf`; NoData when the FIFO is empty.
Status Mpu9250::read_data(std::span<std::uint8_t> buf, std::int64_t& t, const std::uint8_t*& imu,
                          const std::uint8_t*& mag8) noexcept {
  const bool master = mag_ok_ && mag_->path() == MagPath::InternalMaster;
  if (!cfg_.fifo) {
    const std::size_t n = 1 + kImuBytes + (master ? kMagBytes : 0u);
    if (const Status s = rd(Register::INT_STATUS, buf.first(n), hal::Speed::SensorRead); s != Status::Ok)
      return data_failed(s);
    imu = buf.data() + 1;
    if (master) mag8 = buf.data() + 1 + kImuBytes;
    return Status::Ok;
  }
  if (cfg_.int_latched && !cfg_.int_any_read_clears && cfg_.data_ready_interrupt) {
    // A latched pin stays asserted until INT_STATUS is read; the FIFO path does not read it.
    std::uint8_t st = 0;
    if (const Status s = rd(Register::INT_STATUS, std::span<std::uint8_t>(&st, 1), hal::Speed::SensorRead);
        s != Status::Ok)
      return data_failed(s);
  }
  bool have = false;
  const bool slv0 = (fifo_sources_ & m::FIFO_EN::SLV_0) != 0;
  const std::size_t frame = kImuBytes + (slv0 ? kMagBytes : 0u);
  if (const Status s = read_fifo_frame(buf.first(frame), have); s != Status::Ok) return data_failed(s);
  if (!have) {
    health_step();
    return Status::NoData;
  }
  imu = buf.data();
  if (slv0) mag8 = buf.data() + kImuBytes;
  if (slv0 && !st2_plausible(buf[frame - 1])) return fifo_corrupt("ST2 (the frame's last byte)");
  if (!fifo_temp_plausible(be16(imu + 6)))
    return fifo_corrupt("its temperature vs TEMP_OUT (ArduPilot's check)");
  corrupt_run_ = 0;
  const float rate = sample_rate_hz();
  t -= static_cast<std::int64_t>(backlog_) * static_cast<std::int64_t>(kNsPerS / static_cast<double>(rate));
  return Status::Ok;
}

// ST2 as the last byte of a read: its reserved bits read 0, and BITM mirrors CNTL1.BIT (1 while
// streaming in 16-bit mode, AKM §8.3.5). A read that lost bit timing on SPI shifts every bit from
// some point to the end one place late, so the last byte of the read shows it.
bool Mpu9250::st2_plausible(std::uint8_t st2) noexcept {
  const auto known = static_cast<std::uint8_t>(ak::ST2::BITM | ak::ST2::HOFL);
  if (!ak_.streaming()) {  // being set up: ST2 holds whatever the script left
    st2_bitm_seen_ = false;
    return true;
  }
  const bool ok = (st2 & ~known) == 0 && ((st2 & ak::ST2::BITM) != 0 || !st2_bitm_seen_);
  if (ok && (st2 & ak::ST2::BITM) != 0) st2_bitm_seen_ = true;
  if (!ok && ++corrupt_run_ >= kCorruptRunMax) st2_bitm_seen_ = false;
  return ok;
}

bool Mpu9250::fifo_temp_plausible(std::int16_t t) noexcept {
  if (std::abs(t - temp_ref_) < kFifoTempNear_lsb) return true;
  std::array<std::uint8_t, 2> r{};
  if (rd(Register::TEMP_OUT_H, r, hal::Speed::SensorRead) != Status::Ok) return true;  // no evidence
  temp_ref_ = be16(r.data());
  return std::abs(t - temp_ref_) < kFifoTempFar_lsb;
}

// A read that failed the integrity checks: counted, not delivered.
Status Mpu9250::corrupt_read(const char* what) noexcept {
  ++health_.corrupt_reads;
  char d[120];
  std::snprintf(d, sizeof d, "sensor read failed the integrity check on %s: dropped", what);
  err_.set(Status::IoError, "mpu9250", "sensor read", 0, d);
  return Status::NoData;
}

// A FIFO frame that failed them: the alignment is in doubt, so the FIFO is reset (ArduPilot).
Status Mpu9250::fifo_corrupt(const char* what) noexcept {
  (void)corrupt_read(what);
  ++health_.fifo_misaligned;
  pending_flags_ |= kSampleFifoOverflow;
  if (const Status s = fifo_reset(); s != Status::Ok) return data_failed(s);
  return Status::NoData;
}

// After failed transfers the chip may have reset meanwhile (it does not answer during its reset
// time): the whole configuration is checked before data is delivered again. False: it had reset.
bool Mpu9250::verify_all_now() noexcept {
  verify_all_ = false;
  for (std::size_t i = 0; i < n_entries_ && state_ == State::Running; ++i) {
    health_idx_ = i;
    health_step();
  }
  return state_ == State::Running;
}

// The bypass path's periodic ST1..ST2 read when due: the block, or nullptr.
const std::uint8_t* Mpu9250::bypass_read(std::int64_t now, std::span<std::uint8_t> block) noexcept {
  if (!mag_ok_ || mag_->path() != MagPath::Bypass || now < next_bypass_read_ns_) return nullptr;
  next_bypass_read_ns_ =
      now + static_cast<std::int64_t>(kNsPerS / static_cast<double>(cfg_.mag_read_rate_hz));
  if (mag_->read_block(ak::addr(ak::Register::ST1), block) == Status::Ok) return block.data();
  ++health_.bus_errors;
  err_.set(Status::BusError, "mpu9250", "AK8963 bypass read", 0, mag_->last_error().message);
  return nullptr;
}

Status Mpu9250::read(std::int64_t t_ns, ImuSample& out, std::uint32_t missed_events) noexcept {
  out = ImuSample{};
  out.t_ns = t_ns;
  if (missed_events != 0) {
    health_.data_ready_missed += missed_events;
    pending_flags_ |= kSampleDataReadyMissed;
  }
  const std::int64_t now = clock_.now_ns();
  if (state_ == State::Idle || (state_ == State::Failed && !recovering_))
    return err_.set(Status::InvalidArgument, "mpu9250", "read", 0, "read() before a successful start()");
  if (state_ != State::Running) return read_not_running(now);

  // A caller that stalled (no read for half the silence timeout) gives no evidence about the
  // AK8963: restart its watchdog instead of setting up a healthy chip again.
  if (now - last_read_ns_ > silence_ns_ / 2) ak_.touch(now);
  last_read_ns_ = now;
  std::array<std::uint8_t, 1 + kImuBytes + kMagBytes> buf{};
  const std::uint8_t* imu = nullptr;
  const std::uint8_t* mag8 = nullptr;
  std::int64_t t = t_ns;
  if (const Status s = read_data(buf, t, imu, mag8); s != Status::Ok) return s;
  failed_cycles_ = 0;
  if (verify_all_ && !verify_all_now()) return Status::NoData;
  // A chip that reset reads all-zero sensor registers (asleep, registers at reset values).
  if (std::all_of(imu, imu + kImuBytes, [](std::uint8_t b) { return b == 0; })) {
    ++health_.bad_register;
    err_.set(Status::IoError, "mpu9250", "sensor registers", 0, "all zero: chip reset or asleep; reconfiguring");
    begin_recovery();
    return Status::NoData;
  }
  if (!cfg_.fifo && mag8 != nullptr) {  // (a reset chip, all zero, is found first)
    if (!st2_plausible(mag8[kMagBytes - 1])) return corrupt_read("ST2 (the burst's last byte)");
    corrupt_run_ = 0;
  }
  if (!cfg_.fifo) {
    if (have_imu_ && std::memcmp(imu, last_imu_.data(), kImuBytes) == 0) {
      ++health_.duplicates;
      out.flags |= kSampleDuplicate;
    }
    std::memcpy(last_imu_.data(), imu, kImuBytes);
    have_imu_ = true;
  }
  std::array<std::uint8_t, kMagBytes> bypass_block{};
  if (const std::uint8_t* b = bypass_read(now, bypass_block); b != nullptr) mag8 = b;
  convert(imu, mag8, t, out);
  out.flags |= pending_flags_;
  pending_flags_ = 0;
  health_step();
  if (state_ != State::Running) return Status::NoData;  // the read-back found a reset chip
  mag_service(now);
  ++health_.samples;
  return Status::Ok;
}
Status Mpu9250::read_fifo_frame(std::span<std::uint8_t> frame, bool& have) noexcept {
  have = false;
  std::array<std::uint8_t, 2> c{};
  if (const Status s = rd(Register::FIFO_COUNTH, c, hal::Speed::SensorRead); s != Status::Ok) return s;
  const std::size_t count = (static_cast<std::size_t>(m::FIFO_COUNTH::FIFO_CNT_HI.get(c[0])) << 8) | c[1];
  if (count + frame.size() > m::kFifoSize) {  // full (stop mode drops the rest): alignment is gone
    ++health_.fifo_overflows;
    pending_flags_ |= kSampleFifoOverflow;
    return fifo_reset();
  }
  if (count % frame.size() != 0) {  // integrity: not a whole number of frames
    ++health_.fifo_misaligned;
    pending_flags_ |= kSampleFifoOverflow;
    return fifo_reset();
  }
  if (count == 0) return Status::Ok;
  if (const Status s = rd(Register::FIFO_R_W, frame, hal::Speed::SensorRead); s != Status::Ok) return s;
  backlog_ = static_cast<std::uint32_t>(count / frame.size() - 1);
  have = true;
  return Status::Ok;
}

// ---- self-test ---------------------------------------------------------------------------------
Status Mpu9250::average(int n, std::array<float, 3>& g, std::array<float, 3>& a) noexcept {
  g = {};
  a = {};
  std::array<std::uint8_t, kImuBytes> b{};
  for (int k = 0; k < n; ++k) {
    (void)clock_.sleep_until(clock_.now_ns() + kPollPeriod_ns);  // 1 kHz
    if (const Status s = rd(Register::ACCEL_XOUT_H, b, hal::Speed::SensorRead); s != Status::Ok) return s;
    for (std::size_t i = 0; i < 3; ++i) {
      a[i] += static_cast<float>(be16(b.data() + 2 * i));
      g[i] += static_cast<float>(be16(b.data() + 8 + 2 * i));
    }
  }
  for (std::size_t i = 0; i < 3; ++i) {
    a[i] /= static_cast<float>(n);
    g[i] /= static_cast<float>(n);
  }
  return Status::Ok;
}

Status Mpu9250::mag_transfer(bool write, std::uint8_t reg, std::uint8_t value, std::uint8_t& out) noexcept {
  Status s = write ? mag_->begin_write(reg, value) : mag_->begin_read(reg);
  const std::int64_t end = clock_.now_ns() + mag_op_timeout_ns();
  while (s == Status::Ok) {
    s = mag_->poll(out);
    if (s != Status::NoData) break;
    if (clock_.now_ns() >= end) return err_.set(Status::Timeout, "mpu9250", "AK8963 self-test", 0, "SLV4 transfer timed out");
    (void)clock_.sleep_until(clock_.now_ns() + kPollPeriod_ns);
    s = Status::Ok;
  }
  if (s != Status::Ok) return err_.set(s, "mpu9250", "AK8963 self-test", 0, mag_->last_error().message);
  return Status::Ok;
}

Status Mpu9250::self_test(SelfTestResult& r) noexcept {
  r = SelfTestResult{};
  if (state_ != State::Running) return err_.set(Status::InvalidArgument, "mpu9250", "self_test", 0, "start() first");
  state_ = State::Idle;  // the configuration is changed: start() again afterwards
  auto settle = [&] { (void)clock_.sleep_until(clock_.now_ns() + m::kSelfTestSettle_ns); };
  // AN-ST step 1: 1 kHz, DLPF 92 Hz, +-250 dps, +-2 g.
  Status s = wr(Register::SMPLRT_DIV, 0);
  if (s == Status::Ok) s = wr(Register::CONFIG, m::CONFIG::DLPF_CFG.put(static_cast<std::uint8_t>(m::GyroDlpf::Bw92Hz)));
  if (s == Status::Ok) s = wr(Register::GYRO_CONFIG, 0);
  if (s == Status::Ok) s = wr(Register::ACCEL_CONFIG2, m::ACCEL_CONFIG2::A_DLPFCFG.put(static_cast<std::uint8_t>(m::AccelDlpf::Bw99Hz)));
  if (s == Status::Ok) s = wr(Register::ACCEL_CONFIG, 0);
  if (s != Status::Ok) return s;
  settle();
  std::array<float, 3> og{}, oa{}, sg{}, sa{};
  if ((s = average(m::kSelfTestSamples, og, oa)) != Status::Ok) return s;
  s = wr(Register::GYRO_CONFIG, m::GYRO_CONFIG::SELF_TEST.put(m::GYRO_CONFIG::SELF_TEST.max_value()));
  if (s == Status::Ok) s = wr(Register::ACCEL_CONFIG, m::ACCEL_CONFIG::SELF_TEST.put(m::ACCEL_CONFIG::SELF_TEST.max_value()));
  if (s != Status::Ok) return s;
  settle();
  if ((s = average(m::kSelfTestSamples, sg, sa)) != Status::Ok) return s;
  s = wr(Register::GYRO_CONFIG, 0);
  if (s == Status::Ok) s = wr(Register::ACCEL_CONFIG, 0);
  if (s != Status::Ok) return s;
  settle();
  std::array<std::uint8_t, 3> cg{}, ca{};
  if ((s = rd(Register::SELF_TEST_X_GYRO, cg)) != Status::Ok) return s;
  if ((s = rd(Register::SELF_TEST_X_ACCEL, ca)) != Status::Ok) return s;
  const float glsb = m::kGyroLsbPerDps[0], alsb = m::kAccelLsbPerG[0];
  r.gyro_pass = r.accel_pass = true;
  for (std::size_t i = 0; i < 3; ++i) {
    const float str_g = sg[i] - og[i], str_a = sa[i] - oa[i];
    r.gyro_response_dps[i] = str_g / glsb;
    r.accel_response_g[i] = str_a / alsb;
    r.gyro_offset_dps[i] = og[i] / glsb;
    if (cg[i] != 0) {
      const float otp = m::kSelfTestOtpBase_lsb * std::pow(m::kSelfTestOtpGrowth, static_cast<float>(cg[i]) - 1.0f);
      r.gyro_ratio[i] = str_g / otp;
      r.gyro_pass &= r.gyro_ratio[i] > m::kSelfTestGyroMinRatio;
    } else {
      r.gyro_pass &= std::fabs(r.gyro_response_dps[i]) >= m::kSelfTestGyroMinAbs_dps;
    }
    r.gyro_pass &= std::fabs(r.gyro_offset_dps[i]) <= m::kSelfTestGyroMaxOffset_dps;
    if (ca[i] != 0) {
      const float otp = m::kSelfTestOtpBase_lsb * std::pow(m::kSelfTestOtpGrowth, static_cast<float>(ca[i]) - 1.0f);
      r.accel_ratio[i] = str_a / otp;
      r.accel_pass &= r.accel_ratio[i] > m::kSelfTestAccelMinRatio && r.accel_ratio[i] < m::kSelfTestAccelMaxRatio;
    } else {
      const float g = std::fabs(r.accel_response_g[i]);
      r.accel_pass &= g >= m::kSelfTestAccelMinAbs_g && g <= m::kSelfTestAccelMaxAbs_g;
    }
  }
  if (mag_ok_) return mag_self_test(r);
  return Status::Ok;
}
// AK8963 self-test (AKM §6.4.5): PD -> ASTC.SELF -> mode 1000 -> DRDY -> data -> ASTC 0 -> PD.
Status Mpu9250::mag_self_test(SelfTestResult& r) noexcept {
  Status s = Status::Ok;
  r.mag_run = true;
  std::uint8_t v = 0;
  if (mag_->path() == MagPath::InternalMaster && (s = wr(Register::I2C_SLV0_CTRL, 0)) != Status::Ok) return s;
  mag_->set_master_delay(0);
  auto wait_mode = [&] { (void)clock_.sleep_until(clock_.now_ns() + ak::kModeChangeWait_ns); };
  if ((s = mag_transfer(true, ak::addr(ak::Register::CNTL1), mode(ak::Mode::PowerDown, false), v)) !=
      Status::Ok)
    return s;
  wait_mode();
  // DRDY survives power-down -> mode (AKM 6.4.2): read ST2 so an old measurement is not taken
  // for the self-test result.
  if ((s = mag_transfer(false, ak::addr(ak::Register::ST2), 0, v)) != Status::Ok) return s;
  if ((s = mag_transfer(true, ak::addr(ak::Register::ASTC), ak::ASTC::SELF, v)) != Status::Ok) return s;
  if ((s = mag_transfer(true, ak::addr(ak::Register::CNTL1), mode(ak::Mode::SelfTest, true), v)) !=
      Status::Ok)
    return s;
  const std::int64_t end = clock_.now_ns() + kAkSelfTestTimeout_ns;
  for (;;) {
    if ((s = mag_transfer(false, ak::addr(ak::Register::ST1), 0, v)) != Status::Ok) return s;
    if (v & ak::ST1::DRDY) break;
    if (clock_.now_ns() >= end)
      return err_.set(Status::Timeout, "mpu9250", "AK8963 self-test", 0, "ST1.DRDY not set within 100 ms");
    (void)clock_.sleep_until(clock_.now_ns() + kPollPeriod_ns);
  }
  std::array<std::uint8_t, 7> d{};
  for (std::uint8_t i = 0; i < 7; ++i)
    if ((s = mag_transfer(false, static_cast<std::uint8_t>(ak::addr(ak::Register::HXL) + i), 0, d[i])) !=
        Status::Ok)
      return s;
  if ((s = mag_transfer(true, ak::addr(ak::Register::ASTC), 0, v)) != Status::Ok) return s;
  if ((s = mag_transfer(true, ak::addr(ak::Register::CNTL1), mode(ak::Mode::PowerDown, false), v)) !=
      Status::Ok)
    return s;
  for (std::size_t i = 0; i < 3; ++i)
    r.mag_counts[i] = static_cast<float>(le16(d.data() + 2 * i)) * ak_.asa_scale()[i];
  r.mag_pass = std::fabs(r.mag_counts[0]) <= ak::kSelfTestXYMax16 &&
               std::fabs(r.mag_counts[1]) <= ak::kSelfTestXYMax16 && r.mag_counts[2] >= ak::kSelfTestZMin16 &&
               r.mag_counts[2] <= ak::kSelfTestZMax16;
  return Status::Ok;
}

}  // namespace ahrs::drivers
