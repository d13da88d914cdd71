// MPU-9250 / MPU-9255 + AK8963 driver over a hal::RegisterBus (I2C or SPI).
//
// Use (FIRMWARE):
//   drivers::MasterMagAdapter mag(bus);                  // or BypassMagAdapter(ak_bus) on I2C
//   drivers::Mpu9250 imu(bus, clock, cfg, &mag);
//   if (imu.start() != Ok) -> report imu.last_error().message, exit
//   loop: data_ready.wait(timeout, ev);
//         s = imu.read(ev.timestamp_ns, sample, ev.missed);   // also call it on Timeout
//         Ok     -> sample is new (flags say what is fresh/stale/saturated/...)
//         NoData -> no sample this time (recovering from a chip reset, FIFO realigned, ...)
//         other  -> a transfer failed (counted in health().bus_errors, text in last_error())
//         In FIFO mode, while backlog() > 0 call read() again for the queued frames.
//
// start() runs the start-up state machine to completion (sleeping on hal::Clock until each
// deadline): H_RESET (100 ms) -> WHO_AM_I probe (retries until probe_timeout) -> I2C_IF_DIS on SPI
// -> SIGNAL_PATH_RESET (100 ms) -> wake (10 ms) -> configuration table written and read back ->
// AK8963 (through SLV4 at 1 kHz, SMPLRT_DIV 0 meanwhile): SRST, WIA = 0x48, power-down, fuse ROM,
// ASA x3, power-down, continuous mode 2 16-bit (>= 1 ms in power-down between modes) -> SMPLRT_DIV
// restored -> SLV0 streaming of ST1..ST2 (8 bytes, read rate
// mag_read_rate_hz via I2C_MST_DLY) -> optional FIFO reset/enable. The same machine runs without
// blocking inside read() when a reset chip is detected (one step per call, deadlines from the clock).
// If the AK8963 fails during such a recovery, the IMU is configured without it (samples flagged
// kSampleMagInvalid, mag_suspended() true) and the whole configuration is retried after mag_retry_ns.
//
// read() per cycle: ONE burst INT_STATUS..GYRO_ZOUT_L (+ EXT_SENS_DATA_00..07 with the internal
// master) at Speed::SensorRead (FIFO mode: FIFO count + one frame), a bypass ST1..ST2 read when due,
// and one health transfer: a configuration-table entry read back (round robin) or I2C_MST_STATUS.
// After two failed data cycles in a row the whole table is read back before data is delivered again.
// Conversion: counts -> SI with the configured full scale, temperature raw/333.87 + 21, ASA, AK8963
// axes -> accel axes (x = my, y = mx, z = -mz). The output is in the sensor (accel) frame, as the chip
// measures it: calibration and the mount rotation (body <- sensor) are the SampleConditioner's
// (core/include/ahrs/core/sample_conditioner.hpp), applied by the user of the driver.
#pragma once

#include <array>
#include <cstdint>
#include <span>

#include "ahrs/drivers/ak8963.hpp"
#include "ahrs/drivers/imu_sample.hpp"
#include "ahrs/drivers/mag_adapter.hpp"
#include "ahrs/drivers/mpu9250_registers.hpp"
#include "ahrs/hal/clock.hpp"
#include "ahrs/hal/register_bus.hpp"
#include "ahrs/hal/status.hpp"

namespace ahrs::drivers {

struct Mpu9250Config {
  mpu9250::GyroRange gyro_range = mpu9250::GyroRange::Dps2000;
  mpu9250::AccelRange accel_range = mpu9250::AccelRange::G16;
  mpu9250::GyroDlpf gyro_dlpf = mpu9250::GyroDlpf::Bw41Hz;        // DLPF_CFG 3: 41 Hz, Fs 1 kHz
  std::uint8_t gyro_fchoice_b = 0;                                  // 0 = DLPF in use (1..3 bypass it)
  mpu9250::AccelDlpf accel_dlpf = mpu9250::AccelDlpf::Bw44_8Hz;
  bool accel_dlpf_bypass = false;                                   // ACCEL_FCHOICE_B = 1 (4 kHz)
  std::uint8_t smplrt_div = 4;   // 1 kHz / (1 + 4) = 200 Hz; must be 0 when the DLPF does not apply
  bool int_latched = false;      // false: 50 us pulse per sample; true: held until INT_STATUS is read
  bool int_active_low = false;
  bool int_open_drain = false;
  bool int_any_read_clears = false;  // INT_ANYRD_2CLEAR
  bool data_ready_interrupt = true;  // INT_ENABLE.RAW_RDY_EN
  bool fifo = false;                 // read samples through the FIFO (stop-when-full mode)
  float mag_read_rate_hz = 200.0f;   // SLV0 read rate target (>= 2x the AK8963's 100 Hz)
  std::int64_t reset_wait_ns = mpu9250::kResetTime_ns;
  std::int64_t signal_path_reset_wait_ns = mpu9250::kSignalPathResetTime_ns;
  std::int64_t wake_wait_ns = mpu9250::kWakeTime_ns;
  std::int64_t probe_timeout_ns = 1'000'000'000;  // keep retrying WHO_AM_I this long after reset
  // One SLV4 transfer; at least kSlv4TimeoutPeriods sample periods (it runs at the next sample tick).
  std::int64_t mag_op_timeout_ns = 50'000'000;
  // No AK8963 measurement this long -> reconfigure; at least kMagSilencePeriods SLV0 read periods.
  std::int64_t mag_silence_timeout_ns = 200'000'000;
  std::int64_t mag_retry_ns = 5'000'000'000;  // AK8963 set-up failed while running: retry it after this
  // After the AK8963's soft reset, WIA is read again every 10 ms until this (PX4: 1 s).
  std::int64_t mag_reset_timeout_ns = 1'000'000'000;
};

struct SelfTestResult {
  std::array<float, 3> gyro_ratio{};   // STR / ST_OTP per axis (0 when the OTP code is 0)
  std::array<float, 3> accel_ratio{};
  std::array<float, 3> gyro_response_dps{};
  std::array<float, 3> accel_response_g{};
  std::array<float, 3> gyro_offset_dps{};
  bool gyro_pass = false;
  bool accel_pass = false;
  bool mag_run = false;
  std::array<float, 3> mag_counts{};  // AK8963 self-test field after ASA
  bool mag_pass = false;
};

class Mpu9250 {
 public:
  Mpu9250(hal::RegisterBus& bus, hal::Clock& clock, const Mpu9250Config& cfg = {},
          MagAdapter* mag = nullptr) noexcept;

  // Validates the configuration and runs the start-up state machine to completion.
  // Errors: InvalidArgument (bad config), WrongDevice (WHO_AM_I / WIA / ASA), Nack / BusError,
  // Timeout (a deadline passed), IoError (configuration read-back mismatch).
  [[nodiscard]] hal::Status start() noexcept;
  // One cycle. `missed_events` = DataReadyEvent::missed. See the header comment.
  [[nodiscard]] hal::Status read(std::int64_t t_ns, ImuSample& out, std::uint32_t missed_events = 0) noexcept;
  // AN-MPU-9250A-03 self-test (changes the configuration; start() again afterwards). Needs a
  // started driver. The chip is sampled every 1 ms through the clock.
  [[nodiscard]] hal::Status self_test(SelfTestResult& out) noexcept;
  // Starts the reset recovery now (H_RESET, then the whole configuration, without blocking inside
  // read(), as for a chip found reset; counted in health().resets), e.g. for a chip whose data
  // registers froze. `why` becomes last_error(). False (nothing done) unless running.
  [[nodiscard]] bool request_reset(const char* why) noexcept;

  [[nodiscard]] const HealthCounters& health() const noexcept { return health_; }
  [[nodiscard]] const hal::ErrorInfo& last_error() const noexcept { return err_; }
  [[nodiscard]] const Mpu9250Config& config() const noexcept { return cfg_; }
  [[nodiscard]] bool running() const noexcept { return state_ == State::Running; }
  [[nodiscard]] std::uint8_t who_am_i() const noexcept { return who_am_i_; }
  [[nodiscard]] const std::array<std::uint8_t, 3>& asa() const noexcept { return ak_.asa(); }
  // True while running 6-axis because the AK8963 is being set up again or waits for its retry
  // (the IMU streams meanwhile; samples flagged kSampleMagInvalid).
  [[nodiscard]] bool mag_suspended() const noexcept { return mag_ok_ && !ak_.streaming(); }
  [[nodiscard]] const Ak8963& magnetometer() const noexcept { return ak_; }
  // The chip has no magnetometer (WHO_AM_I 0x70, an MPU-6500 sold as MPU-9250): accel + gyro only,
  // every sample flagged kSampleMagInvalid.
  [[nodiscard]] bool six_axis() const noexcept { return six_axis_; }
  [[nodiscard]] float sample_rate_hz() const noexcept;
  [[nodiscard]] std::int64_t sample_period_ns() const noexcept;
  // The timeouts in use: the configured ones, raised to follow the sample rate.
  [[nodiscard]] std::int64_t mag_op_timeout_ns() const noexcept;
  [[nodiscard]] std::int64_t mag_silence_timeout_ns() const noexcept;
  // The internal master runs SLV4 at the next sample tick (reference §6.5): up to one period.
  static constexpr std::int64_t kSlv4TimeoutPeriods = 3;
  // SLV0 reads ST1..ST2 every 1 + I2C_MST_DLY samples; the silence watchdog allows this many.
  static constexpr std::int64_t kMagSilencePeriods = 4;
  [[nodiscard]] std::uint8_t mag_slave_delay() const noexcept { return mag_dly_; }
  [[nodiscard]] std::uint32_t backlog() const noexcept { return backlog_; }

  // Checks a configuration without touching the bus; Ok or InvalidArgument with `err` set.
  [[nodiscard]] static hal::Status validate(const Mpu9250Config& cfg, hal::BusKind bus, const MagAdapter* mag,
                                            hal::ErrorInfo& err) noexcept;

 private:
  enum class State : std::uint8_t {
    Idle,
    Reset,
    StopMaster,
    WaitReset,
    Probe,
    WaitSignalPath,
    Wake,
    WaitWake,
    Configure,
    MagInit,
    MagStream,
    FifoSetup,
    Verify,
    Running,
    Failed
  };
  enum class Phase : std::uint8_t { Base, MagStream, Fifo };
  struct Entry {
    std::uint8_t reg;
    std::uint8_t value;  // written
    std::uint8_t set;    // bits that must read back 1
    std::uint8_t clear;  // bits that must read back 0
    Phase phase;
  };

  [[nodiscard]] hal::Status step() noexcept;  // one state-machine step; NoData = wait for deadline_
  [[nodiscard]] hal::Status state_stop_master(std::int64_t now) noexcept;
  [[nodiscard]] hal::Status state_reset(std::int64_t now) noexcept;
  [[nodiscard]] hal::Status state_probe(std::int64_t now) noexcept;
  [[nodiscard]] hal::Status state_configure(std::int64_t now) noexcept;
  [[nodiscard]] hal::Status state_mag_init(std::int64_t now) noexcept;
  [[nodiscard]] hal::Status state_mag_stream(std::int64_t now) noexcept;
  [[nodiscard]] hal::Status state_verify() noexcept;
  [[nodiscard]] Ak8963Timing ak_timing() const noexcept;
  void mag_service(std::int64_t now) noexcept;  // the AK8963 alone: watchdog, set-up, retry
  [[nodiscard]] hal::Status read_not_running(std::int64_t now) noexcept;
  [[nodiscard]] hal::Status read_data(std::span<std::uint8_t> buf, std::int64_t& t, const std::uint8_t*& imu,
                                      const std::uint8_t*& mag8) noexcept;
  [[nodiscard]] hal::Status data_failed(hal::Status s) noexcept;
  [[nodiscard]] bool st2_plausible(std::uint8_t st2) noexcept;
  [[nodiscard]] bool fifo_temp_plausible(std::int16_t t) noexcept;
  [[nodiscard]] hal::Status corrupt_read(const char* what) noexcept;
  [[nodiscard]] hal::Status fifo_corrupt(const char* what) noexcept;
  [[nodiscard]] bool verify_all_now() noexcept;
  [[nodiscard]] const std::uint8_t* bypass_read(std::int64_t now, std::span<std::uint8_t> block) noexcept;
  void build_table() noexcept;
  void add(mpu9250::Register r, std::uint8_t value, std::uint8_t set, std::uint8_t clear, Phase ph) noexcept;
  [[nodiscard]] hal::Status write_phase(Phase ph) noexcept;
  [[nodiscard]] hal::Status fifo_reset() noexcept;
  [[nodiscard]] hal::Status wr(mpu9250::Register r, std::uint8_t v) noexcept;
  [[nodiscard]] hal::Status rd(mpu9250::Register r, std::span<std::uint8_t> out,
                               hal::Speed speed = hal::Speed::Config) noexcept;
  [[nodiscard]] hal::Status check_who_am_i(std::uint8_t v) noexcept;
  void begin_recovery() noexcept;
  void health_step() noexcept;
  [[nodiscard]] hal::Status read_fifo_frame(std::span<std::uint8_t> frame, bool& have) noexcept;
  void convert(const std::uint8_t* imu14, const std::uint8_t* mag8, std::int64_t t_ns,
               ImuSample& out) noexcept;
  [[nodiscard]] hal::Status average(int n, std::array<float, 3>& gyr_lsb, std::array<float, 3>& acc_lsb) noexcept;
  [[nodiscard]] hal::Status mag_self_test(SelfTestResult& r) noexcept;
  [[nodiscard]] hal::Status mag_transfer(bool write, std::uint8_t reg, std::uint8_t value, std::uint8_t& out) noexcept;

  hal::RegisterBus& bus_;
  hal::Clock& clock_;
  Mpu9250Config cfg_;
  MagAdapter* mag_;
  HealthCounters health_{};
  hal::ErrorInfo err_{};

  State state_ = State::Idle;
  std::int64_t deadline_ = 0;
  std::int64_t probe_deadline_ = 0;
  bool recovering_ = false;
  bool master_stopped_ = false;  // the internal master was running before this reset: pulse I2C_MST_RST
  bool six_axis_ = false;        // the chip has no magnetometer (WHO_AM_I 0x70, MPU-6500)
  std::uint8_t who_am_i_ = 0;

  std::array<Entry, 24> table_{};
  std::size_t n_entries_ = 0;
  std::size_t health_idx_ = 0;
  std::uint8_t user_ctrl_base_ = 0;
  std::uint8_t fifo_sources_ = 0;

  // magnetometer
  Ak8963 ak_;
  bool mag_ok_ = false;  // the periodic ST1..ST2 read (SLV0 or bypass) is configured
  std::uint8_t mag_dly_ = 0;
  std::int64_t ak_deadline_ = 0;  // next Ak8963::step() while it is set up during Running
  std::int64_t silence_ns_ = 200'000'000;  // mag_silence_timeout_ns() of the running configuration
  std::int64_t next_bypass_read_ns_ = 0;

  // data path
  std::array<std::uint8_t, 14> last_imu_{};
  bool have_imu_ = false;
  std::uint32_t pending_flags_ = 0;
  std::uint32_t backlog_ = 0;
  bool st2_bitm_seen_ = false;     // ST2.BITM was 1 since the AK8963 streams (expected from then on)
  std::uint32_t corrupt_run_ = 0;  // integrity failures in a row
  std::int16_t temp_ref_ = 0;      // last TEMP_OUT read for the FIFO frame check
  bool verify_all_ = false;  // set by failed data cycles: read back the whole table next time
  std::uint32_t failed_cycles_ = 0;
  std::int64_t last_read_ns_ = 0;  // time of the previous read() (stall detection)
};

}  // namespace ahrs::drivers
