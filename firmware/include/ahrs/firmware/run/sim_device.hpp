// The simulated device of `ahrs run` (sim-spi:, sim-i2c:): the sample source (synthetic motion or
// a recording), the simulated MPU-9250, its own data-ready or the strobe by a timer, and the faults
// that --inject asks for. Allocates at start-up only.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "ahrs/drivers/sample_source.hpp"
#include "ahrs/drivers/sim_mpu9250.hpp"
#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/devices.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "ahrs/hal/clock.hpp"
#include "ahrs/hal/register_bus.hpp"

namespace CLI {
class App;
}  // namespace CLI

namespace ahrs::firmware::run {

// The simulated sensor's errors on a command line (ahrs run, ahrs calibrate --device), as given:
//   --sim-hard-iron=X,Y,Z [uT]   --sim-hard-iron-at=START:END [s]   --sim-soft-iron=A11,A12,...,A33
//   (row-major)   --sim-gyro-bias=X,Y,Z [deg/s]
//   --sim-acc-offset=X,Y,Z [m/s^2]   --sim-acc-scale=X,Y,Z
//   --sim-temperature=START[:END] [deg C]   --sim-gyro-tempco=X,Y,Z [deg/s per deg C]
struct SimErrorArgs {
  std::string hard_iron, hard_iron_at, soft_iron, gyro_bias, acc_offset, acc_scale;
  std::string temperature, gyro_tempco;
};
void add_sim_error_options(CLI::App& app, SimErrorArgs& args);
// The given ones into `out` (finite numbers, the soft iron non-singular). "" or the error naming the option.
std::string parse_sim_errors(const SimErrorArgs& args, SimSensorErrors& out);

// Scheduled chip faults (reset-at:S, stuck-at:S, dead-at:S), by the chip's sample tick (tick 1 = the
// first sample).
struct ChipFaultSchedule {
  static constexpr std::size_t kMaxResets = 8;
  std::array<std::uint32_t, kMaxResets> reset_ticks{};  // power-on reset when the chip reaches this tick
  std::size_t n_resets = 0;
  std::size_t next_reset = 0;
  // stuck-at: from this tick the data registers keep the value of this tick until a chip reset
  // (SimFaults::stuck_until_reset)
  std::array<std::uint32_t, kMaxResets> stuck_ticks{};
  std::size_t n_stuck = 0;
  std::size_t next_stuck = 0;
  std::uint32_t dead_tick = 0;  // 0 = never: the chip resets and never answers again
  bool dead = false;
  // mag-dead-at / mag-back-at: the AK8963 loses its supply / gets it back (0 = never)
  std::uint32_t mag_dead_tick = 0;
  std::uint32_t mag_back_tick = 0;
  bool mag_dead = false;
  bool mag_back = false;
};

// Scheduled stalls of the loop (pause-at:SECONDS:DURATION): after reading the sample of that tick
// the loop does not read for duration_ns of the loop clock, while the simulated chip keeps sampling
// (as under SIGSTOP or a starved CPU): the samples in between are never read.
struct PauseSchedule {
  static constexpr std::size_t kMaxPauses = 8;
  std::array<std::uint32_t, kMaxPauses> ticks{};  // the chip's sample tick after which the loop stalls
  std::array<std::int64_t, kMaxPauses> duration_ns{};
  std::size_t n = 0;
  std::size_t next = 0;
};

// What an --inject list asks for.
struct FaultSpec {
  drivers::SimDataReadyFaults drdy;  // drdy-miss:N, drdy-late:N
  drivers::SimFaults chip;           // fail-every:N, stuck-data, mag-overflow
  ChipFaultSchedule schedule;        // reset-at:SECONDS, stuck-at:SECONDS, dead-at:SECONDS
  PauseSchedule pauses;              // pause-at:SECONDS:DURATION
};

// Parses an --inject list such as "drdy-miss:10,reset-at:4" into `out`; `rate_hz` (the sample
// rate) turns seconds into sample ticks. Returns "" or the error message for the user.
std::string parse_fault_spec(const std::string& spec, double rate_hz, FaultSpec& out);

// The ImuSource of a simulated device, around the production adapter: when a timer strobes the
// chip, each event first loads the chip's next sample; the scheduled chip faults are applied when due.
class SimImuSource final : public ImuSource {
 public:
  // `clock`: the loop's clock, slept on by the scheduled stalls (`pauses`; none when null).
  SimImuSource(DriverSource& drv, drivers::SimMpu9250& sim, bool strobe, const ChipFaultSchedule& faults,
               const PauseSchedule& pauses = {}, hal::Clock* clock = nullptr) noexcept
      : drv_(drv), sim_(sim), strobe_(strobe), faults_(faults), pauses_(pauses), clock_(clock) {}
  [[nodiscard]] hal::Status read(const hal::DataReadyEvent& ev, drivers::ImuSample& out) noexcept override;
  // A data-ready timeout: the chip is not strobed (no timer period, no new sample).
  [[nodiscard]] hal::Status service(std::int64_t now_ns, drivers::ImuSample& out) noexcept override;
  [[nodiscard]] bool recovering() const noexcept override { return drv_.recovering(); }
  [[nodiscard]] bool reset_device(const char* why) noexcept override { return drv_.reset_device(why); }
  [[nodiscard]] bool finished() const noexcept override { return sim_.exhausted(); }
  // The recording's / motion's own time, unless a timer strobes the chip (then the timer's times).
  [[nodiscard]] bool source_time_ns(std::int64_t& t_ns) const noexcept override;
  [[nodiscard]] drivers::HealthCounters health() const noexcept override { return drv_.health(); }
  [[nodiscard]] const char* last_error() const noexcept override { return own_error_ ? error_ : drv_.last_error(); }

 private:
  void apply_faults() noexcept;  // the scheduled faults due at the chip's current sample tick
  void apply_pauses() noexcept;  // a stall due after the sample just read: the loop clock jumps (or sleeps)

  DriverSource& drv_;
  drivers::SimMpu9250& sim_;
  bool strobe_;
  ChipFaultSchedule faults_;
  PauseSchedule pauses_;
  hal::Clock* clock_;
  bool own_error_ = false;  // the last failure was the sample source's, not the driver's
  char error_[200] = {};
};

// The parts of a simulated device, built in this order by the functions below.
struct SimDevice {
  std::unique_ptr<drivers::SampleSource> source;
  std::unique_ptr<drivers::SimMpu9250> chip;
  std::unique_ptr<drivers::SimDataReady> drdy;  // null when a timer strobes the chip
  FaultSpec faults;
  std::unique_ptr<SimImuSource> imu;
  hal::Clock* clock = nullptr;  // the loop clock the chip was opened on (the stalls sleep on it)
};

// The sample source of cfg.device: synthetic motion at `rate_hz`, or the recording, opened as the
// stream `recording` (its rate replaces `rate_hz` unless a timer drives the device; a malformed row
// found later ends the source, its message on stderr). Sets `description`. Returns "" or the error
// message.
std::string open_sim_source(const RunConfig& cfg, double& rate_hz, io::ReplayStream& recording,
                            std::string& description, SimDevice& sim);

// The simulated chip over sim.source on `clock` with the faults of cfg.inject, and its own
// data-ready unless cfg.drdy is a timer (`vclock`: the virtual clock it sets, or null). `bus` is
// the chip's SPI or I2C side. Returns "" or the error message.
std::string open_sim_chip(const RunConfig& cfg, double rate_hz, hal::Clock& clock, hal::VirtualClock* vclock,
                          SimDevice& sim, hal::RegisterBus*& bus);

// The ImuSource of the simulated device over the started driver's adapter.
ImuSource& attach_sim_imu(const RunConfig& cfg, DriverSource& drv, SimDevice& sim);

}  // namespace ahrs::firmware::run
