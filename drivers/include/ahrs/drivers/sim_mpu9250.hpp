// SimMpu9250: a register-level model of the MPU-9250 + AK8963, written from
// ../shared/design/MPU9250_REFERENCE.md (not from the driver), with fault injection.
//
// Views (each a hal::RegisterBus):
//   i2c()     host I2C at 0x68. NACKs while in reset and once USER_CTRL.I2C_IF_DIS is set.
//   spi()     host SPI. Each transfer is built as a real frame (byte 1 = 0x80 | reg for reads);
//             during reset reads return 0x00 (SPI has no acknowledge).
//   ak8963()  the AK8963 at 0x0C through the bypass switch: reachable only from the I2C host with
//             INT_PIN_CFG.BYPASS_EN = 1, USER_CTRL.I2C_MST_EN = 0 and I2C_IF_DIS = 0; NACK otherwise.
// Modelled (reference section): reset values and H_RESET with a reset time (§6.1), SLEEP,
// PWR_MGMT_2 axis disable, quantisation + saturation per GYRO/ACCEL_FS_SEL, gyro user offsets
// (additive, D3), accel factory trim (D4), self-test responses from OTP codes (§6.7), temperature
// (§4), INT_STATUS read-clear and INT_ANYRD_2CLEAR (§6.2), I2C_MST_STATUS read-clear, the internal
// I2C master (SLV0..3 periodic with I2C_MST_DLY / DLY_EN, windows in slave order, BYTE_SW/GRP,
// RNW=0 writes repeating every tick, SLV4 single transfers completing at the next sample tick (every
// 1 + I2C_MST_DLY ticks with I2C_SLV4_DLY_EN),
// NACK bits) (§6.5), the FIFO (512 B, frame order, FIFO_MODE stop/overwrite, overflow flag,
// count latch, FIFO_RST, read-when-empty repeats the last byte) (§6.4), SIG_COND_RST, the AK8963
// (WIA, modes incl. fuse ROM, 100 Hz continuous 2, DRDY/DOR, read lock released by ST2, HOFL,
// BITM, ASA, SRST, I2CDIS, auto-increment wrap windows, mode change via power-down checked) (§6.6).
// Not modelled: the DMP, wake-on-motion, FSYNC, low-power accel mode, 32 kHz timing, clock drift.
//
// Time: the chip's sample tick is driven by the SampleSource. advance() loads the next source
// sample (the "sample strobe"): data registers, AK8963 measurements (every 10 ms of source time
// in continuous mode 2, whatever the source rate), slave reads, FIFO write, RAW_DATA_RDY_INT.
// Reset deadlines and SLV4 completion use max(clock.now_ns(), time of the current sample).
#pragma once

#include <array>
#include <cstdint>
#include <span>

#include "ahrs/drivers/ak8963_registers.hpp"
#include "ahrs/drivers/mpu9250_registers.hpp"
#include "ahrs/drivers/sample_source.hpp"
#include "ahrs/hal/clock.hpp"
#include "ahrs/hal/data_ready.hpp"
#include "ahrs/hal/register_bus.hpp"

namespace ahrs::drivers {

struct SimConfig {
  std::uint8_t who_am_i = mpu9250::kWhoAmIMpu9250;
  std::uint8_t pwr_mgmt_1_reset = mpu9250::kPwrMgmt1ResetValue;  // or 0x40 (D21)
  std::int64_t reset_time_ns = 100'000'000;  // H_RESET / power-up: no access before this (D14)
  std::uint8_t ak_wia = ak8963::kWia;
  std::array<std::uint8_t, 3> asa{176, 178, 165};  // fuse ROM sensitivity codes
  std::array<std::int16_t, 3> accel_factory_trim{-1234, 2345, 800};  // XA/YA/ZA_OFFSET words
  std::array<float, 3> gyro_self_test_response_lsb{9000.0f, 9500.0f, 8800.0f};  // at FS 0
  std::array<float, 3> accel_self_test_response_lsb{7000.0f, 7300.0f, 9000.0f};  // at FS 0
  std::array<std::int16_t, 3> ak_self_test_counts{20, -30, -1800};
  float self_test_actual_scale = 1.0f;  // actual response / factory response (a worn part: < 0.5)
  // Die temperature (TEMP_OUT = (T - 21) * 333.87, reference §4 / PS Table 4): temperature_degC, or
  // with temp_ramp_s > 0 a linear ramp from temperature_degC (first sample) to temperature_end_degC
  // (at temp_ramp_s of source time), held after.
  float temperature_degC = 30.0f;
  float temperature_end_degC = 30.0f;
  double temp_ramp_s = 0.0;
  // The gyro's zero-rate output over temperature: gyro_tempco_dps[i] * (T - gyro_tempco_ref_degC)
  // [deg/s] is added to axis i (on top of the source's own bias). 0 = none (the default).
  std::array<float, 3> gyro_tempco_dps{};
  float gyro_tempco_ref_degC = 25.0f;  // the datasheet's specification temperature (PS Table 1)
  // AK8963 soft reset / power-up: it does not acknowledge for this long (AKM leaves the SRST time
  // undocumented; PX4 retries WIA for 1 s, the kernel waits >= 30 ms). 0 = ready at once.
  std::int64_t ak_reset_time_ns = 0;
  // SPI read clock of the host for Speed::SensorRead reads, and the trace's limit: above it a read
  // loses bit timing (MISO arrives late, the host latches the previous bit from a point on) with a
  // probability growing with the clock: min(1, 0.05 * (hz - max) / max) per read. 0 = no limit.
  std::uint32_t host_spi_read_hz = 10'000'000;
  std::uint32_t spi_max_hz = 0;
  std::uint32_t spi_error_seed = 1;
  // FIFO frames written while more than this many frames are queued are corrupt (ArduPilot saw it
  // beyond 32 samples: reference §6.4, D13): the frame's bytes come one late (a whole frame, its
  // content shifted by one byte). 0 = never.
  std::uint32_t fifo_corrupt_above_frames = 0;
  // Deliberate model errors, used to prove the tests can fail (never on in normal use).
  bool mutation_wrong_mag_remap = false;  // feeds the AK8963 as if its axes equalled the accel axes
  bool mutation_mag_big_endian = false;   // AK8963 data big-endian instead of little-endian
};

// Faults at the host bus and in the chip. Change them at any time.
struct SimFaults {
  int fail_register = -1;              // a host transfer that touches this register fails
  hal::Status fail_status = hal::Status::BusError;
  std::uint32_t fail_every_nth = 0;    // every Nth host transfer fails (0 = off)
  bool nack_all = false;               // the device does not answer on I2C (address NACK)
  bool stuck_data = false;             // sensor data registers stop updating (frozen at the last value)
  // The same, until the next chip reset (H_RESET or power-on) clears it: a latched-up data path
  // that the driver's reset brings back (--inject stuck-at:SECONDS). Cleared by the model itself.
  bool stuck_until_reset = false;
  bool mag_overflow = false;           // every AK8963 measurement sets ST2.HOFL
  bool mag_nack = false;               // the AK8963 NACKs the internal master and the bypass
  bool fifo_overflow_bit_stuck = false;  // FIFO_OFLOW_INT reads 1 always (D13)
};

struct SimCounters {
  std::uint32_t host_transfers = 0;
  std::uint32_t injected_failures = 0;
  std::uint32_t samples = 0;            // sample ticks (advance())
  std::uint32_t ak_measurements = 0;
  std::uint32_t ak_mode_violations = 0;  // AK8963 mode changed without power-down + wait (D17)
  std::uint32_t spi_without_i2c_if_dis = 0;  // SPI sensor-register reads while I2C_IF_DIS = 0
  std::uint32_t spi_fast_config_reads = 0;   // Speed::SensorRead reads outside 0x3A..0x60, 0x72..0x74
  std::uint32_t accesses_during_reset = 0;
  std::uint32_t slv4_transfers = 0;
  std::uint32_t fifo_overflows = 0;
  std::uint32_t resets = 0;
  // AK8963 measurements with ST2.HOFL set, and those of them the host could see: read through the
  // bypass, or (internal master) copied into EXT_SENS_DATA and read there by the host before the
  // next copy replaced them (register path; the FIFO path is not counted here).
  std::uint32_t ak_overflows = 0;
  std::uint32_t ak_overflows_delivered = 0;
  // ... of which the measurement equals the previous one byte for byte (a field steady to one LSB):
  // a host that misses the sample in between cannot tell it from a repeated copy of the old one.
  std::uint32_t ak_overflows_repeated = 0;
  std::uint32_t spi_corrupted_reads = 0;  // SensorRead reads that lost bit timing (spi_max_hz)
  std::uint32_t aux_hangs = 0;  // H_RESET cut an internal-master transfer: the AK8963 holds the aux bus
  std::uint32_t fifo_corrupt_frames = 0;  // frames written shifted (fifo_corrupt_above_frames)
};

class SimMpu9250 {
 public:
  SimMpu9250(SampleSource& source, hal::Clock& clock, const SimConfig& cfg = {}) noexcept;

  [[nodiscard]] hal::RegisterBus& i2c() noexcept { return i2c_view_; }
  [[nodiscard]] hal::RegisterBus& spi() noexcept { return spi_view_; }
  [[nodiscard]] hal::RegisterBus& ak8963() noexcept { return ak_view_; }

  // Loads the next source sample (one sample tick). Ok with its timestamp (clock domain), NoData
  // at the end of the source, or the source's failure status.
  [[nodiscard]] hal::Status advance(std::int64_t& t_ns) noexcept;
  [[nodiscard]] bool exhausted() const noexcept { return exhausted_; }
  // The truth of the sample currently in the data registers.
  [[nodiscard]] const TruthSample& current() const noexcept { return cur_; }
  [[nodiscard]] std::int64_t current_time_ns() const noexcept { return cur_t_ns_; }
  // The die temperature of the current sample, and the gyro bias the temperature model adds to it
  // (sensor axes, rad/s; on top of the source's own bias).
  [[nodiscard]] float die_temperature_degC() const noexcept;
  [[nodiscard]] std::array<float, 3> gyro_temp_bias_rads() const noexcept;
  // Truth (accel axes) of the last AK8963 measurement.
  [[nodiscard]] const std::array<float, 3>& last_mag_truth_uT() const noexcept { return mag_truth_; }

  // Power-on reset of the chip (brown-out) now; `include_mag` also resets the AK8963.
  void inject_power_on_reset(bool include_mag = true) noexcept;
  // The AK8963 loses its supply (it stops acknowledging; its registers are gone) / gets it back
  // (power-on reset: power-down mode, ak_reset_time_ns before it answers).
  void inject_mag_power(bool on) noexcept;
  [[nodiscard]] bool aux_hung() const noexcept { return aux_hung_; }

  SimFaults& faults() noexcept { return faults_; }
  [[nodiscard]] const SimCounters& counters() const noexcept { return counters_; }
  [[nodiscard]] const SimConfig& config() const noexcept { return cfg_; }
  // Direct register peek for tests (no side effects).
  [[nodiscard]] std::uint8_t peek(mpu9250::Register r) const noexcept { return regs_[mpu9250::addr(r)]; }
  [[nodiscard]] std::uint8_t peek_ak(ak8963::Register r) const noexcept { return ak_[ak8963::addr(r)]; }
  [[nodiscard]] std::size_t fifo_count() const noexcept { return fifo_count_; }
  [[nodiscard]] ak8963::Mode ak_mode() const noexcept;
  // The SMPLRT_DIV rule as the model applies it (rate of the configured chip).
  [[nodiscard]] float configured_rate_hz() const noexcept;

 private:
  class HostView final : public hal::RegisterBus {
   public:
    HostView(SimMpu9250& s, hal::BusKind k) noexcept : sim_(s), kind_(k) {}
    hal::Status read(std::uint8_t reg, std::span<std::uint8_t> out, hal::Speed speed) noexcept override;
    hal::Status write(std::uint8_t reg, std::uint8_t value) noexcept override;
    const hal::ErrorInfo& last_error() const noexcept override { return err_; }
    hal::BusKind kind() const noexcept override { return kind_; }

   private:
    SimMpu9250& sim_;
    hal::BusKind kind_;
    hal::ErrorInfo err_{};
    friend class SimMpu9250;
  };
  class AkView final : public hal::RegisterBus {
   public:
    explicit AkView(SimMpu9250& s) noexcept : sim_(s) {}
    hal::Status read(std::uint8_t reg, std::span<std::uint8_t> out, hal::Speed speed) noexcept override;
    hal::Status write(std::uint8_t reg, std::uint8_t value) noexcept override;
    const hal::ErrorInfo& last_error() const noexcept override { return err_; }
    hal::BusKind kind() const noexcept override { return hal::BusKind::I2c; }

   private:
    SimMpu9250& sim_;
    hal::ErrorInfo err_{};
  };

  // host side
  hal::Status host_gate(HostView& v, std::uint8_t reg, std::size_t len, bool is_read) noexcept;
  hal::Status spi_frame(std::span<const std::uint8_t> tx, std::span<std::uint8_t> rx) noexcept;
  void mpu_read(std::uint8_t reg, std::span<std::uint8_t> out) noexcept;
  void mpu_write(std::uint8_t reg, std::uint8_t value) noexcept;
  [[nodiscard]] std::int64_t now_ns() noexcept;
  [[nodiscard]] bool in_reset() noexcept;
  void catch_up() noexcept;  // completes SLV4 transfers that are due
  void reset_registers() noexcept;
  void render_data() noexcept;  // current truth -> data registers per the configuration
  // chip internals
  void compute_windows() noexcept;
  void run_slaves() noexcept;
  void run_slv4() noexcept;
  void fifo_write_frame() noexcept;
  void fifo_push(std::uint8_t b) noexcept;
  [[nodiscard]] std::uint8_t fifo_pop() noexcept;
  // AK8963
  void ak_reset() noexcept;
  void ak_process(std::int64_t t_ns) noexcept;
  void ak_measure(bool self_test) noexcept;
  [[nodiscard]] bool ak_read(std::uint8_t reg, std::span<std::uint8_t> out) noexcept;  // false = NACK
  [[nodiscard]] bool ak_write(std::uint8_t reg, std::uint8_t v) noexcept;
  [[nodiscard]] bool ak_reachable() noexcept {
    return !faults_.mag_nack && !ak_i2c_disabled_ && !aux_hung_ && !mag_off_ && now_ns() >= ak_ready_ns_;
  }
  [[nodiscard]] bool aux_busy() noexcept;  // an internal-master transfer may be in flight
  void spi_timing_errors(std::uint8_t header, std::span<std::uint8_t> out) noexcept;

  SampleSource& source_;
  hal::Clock& clock_;
  SimConfig cfg_;
  SimFaults faults_{};
  SimCounters counters_{};
  HostView i2c_view_;
  HostView spi_view_;
  AkView ak_view_;

  std::array<std::uint8_t, mpu9250::kRegisterCount> regs_{};
  std::array<std::uint8_t, ak8963::kRegisterCount> ak_{};
  std::array<std::uint8_t, mpu9250::kFifoSize> fifo_{};
  std::size_t fifo_head_ = 0, fifo_count_ = 0;
  std::uint16_t fifo_count_latched_ = 0;
  std::uint8_t fifo_last_byte_ = 0;
  std::uint8_t fifo_last_pushed_ = 0;

  TruthSample cur_{};
  bool have_sample_ = false;
  bool rendered_ = false;  // data registers written since the last reset
  bool exhausted_ = false;
  std::int64_t cur_t_ns_ = 0;
  std::int64_t first_src_t_ns_ = 0;  // the source time of the first sample (the temperature ramp's start)
  std::int64_t time_offset_ns_ = 0;
  std::int64_t reset_until_ns_ = 0;
  std::uint32_t tick_ = 0;
  bool slv4_pending_ = false;
  std::int64_t slv4_due_ns_ = 0;

  // AK8963 state
  bool ak_locked_ = false;          // a data read started, ST2 not read yet
  bool ak_read_hofl_ = false;       // the last ak_read() read ST1 with DRDY, then ST2 with HOFL
  bool ext_hofl_pending_ = false;   // EXT_SENS_DATA holds such a read the host has not read yet
  bool ak_i2c_disabled_ = false;
  bool aux_hung_ = false;         // the AK8963 holds the aux bus (a transfer cut by H_RESET)
  bool mag_off_ = false;          // no supply (inject_mag_power)
  std::int64_t ak_ready_ns_ = 0;  // soft reset / power-up: no acknowledge before
  std::int64_t mst_stopped_ns_ = -1'000'000'000'000;  // when I2C_MST_EN last went 1 -> 0
  std::uint32_t rng_ = 1;
  std::int64_t ak_mode_start_ns_ = 0;
  std::int64_t ak_next_meas_ns_ = 0;
  std::int64_t ak_powerdown_since_ns_ = 0;
  bool ak_single_pending_ = false;
  std::array<float, 3> mag_truth_{};
  std::array<std::uint8_t, 4> win_off_{}, win_len_{};
};

// A data-ready source over the simulated chip: wait() advances the chip to its next sample and
// returns that sample's timestamp. With a VirtualClock it also sets the clock to the timestamp
// (plus `late_ns` for a late event), so a replay runs as fast as possible. Samples whose time is
// already past (the caller was busy, e.g. reconfiguring) are advanced through and reported in
// ev.missed. At the end of the source: Status::Disconnected with last_error() saying so.
// No event is delivered while INT_ENABLE.RAW_RDY_EN = 0, the chip sleeps, or (LATCH_INT_EN = 1)
// the previous RAW_DATA_RDY_INT was never cleared (the pin does not move): the chip keeps sampling for
// timeout_ns of its time (at least one sample), then Timeout. The same when the edges are lost
// (SimDataReadyFaults::miss_every_nth): a wait whose lost edges span more than timeout_ns of chip time ends
// in Timeout (an edge after a lost one is delivered). A chip that reset has RAW_RDY_EN = 0: call
// Mpu9250::read() on Timeout too, so it can recover.
struct SimDataReadyFaults {
  std::uint32_t miss_every_nth = 0;  // every Nth event is lost (the chip still samples)
  std::uint32_t late_every_nth = 0;  // every Nth event arrives late
  std::int64_t late_ns = 2'000'000;
};

class SimDataReady final : public hal::DataReady {
 public:
  SimDataReady(SimMpu9250& sim, hal::VirtualClock* clock) noexcept : sim_(sim), clock_(clock) {}
  [[nodiscard]] hal::Status wait(std::int64_t timeout_ns, hal::DataReadyEvent& ev) noexcept override;
  [[nodiscard]] const hal::ErrorInfo& last_error() const noexcept override { return err_; }
  SimDataReadyFaults& faults() noexcept { return faults_; }
  [[nodiscard]] std::uint32_t events() const noexcept { return events_; }
  // What the faults did: edges lost (miss_every_nth, while the pin moves), events made late, and
  // edges that passed unseen because the caller came back after their time (with a VirtualClock).
  // Every one of them is reported to the caller (DataReadyEvent::missed / late) unless the wait
  // ended in a timeout; those are counted in missed_in_timeouts().
  [[nodiscard]] std::uint32_t injected_missed() const noexcept { return injected_missed_; }
  [[nodiscard]] std::uint32_t injected_late() const noexcept { return injected_late_; }
  [[nodiscard]] std::uint32_t passed_unseen() const noexcept { return passed_unseen_; }
  [[nodiscard]] std::uint32_t missed_in_timeouts() const noexcept { return missed_in_timeouts_; }

 private:
  SimMpu9250& sim_;
  hal::VirtualClock* clock_;
  hal::ErrorInfo err_{};
  SimDataReadyFaults faults_{};
  std::uint32_t events_ = 0;
  std::uint32_t injected_missed_ = 0;
  std::uint32_t injected_late_ = 0;
  std::uint32_t passed_unseen_ = 0;
  std::uint32_t missed_in_timeouts_ = 0;
  std::uint32_t ticks_ = 0;
};

}  // namespace ahrs::drivers
