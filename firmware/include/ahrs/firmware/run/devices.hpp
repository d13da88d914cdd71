// Start-up of the device side of `ahrs run`: clocks, the simulated chip (fed by a recording or by
// synthetic motion, see sim_device.hpp) or a real bus, the MPU-9250 driver, the data-ready source.
// Allocates once.
#pragma once

#include <memory>
#include <string>

#include "ahrs/drivers/mpu9250.hpp"
#include "ahrs/drivers/sample_source.hpp"
#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "ahrs/hal/clock.hpp"
#include "ahrs/hal/data_ready.hpp"

namespace ahrs::drivers {
class SimMpu9250;
class SimDataReady;
class SyntheticMotion;
}  // namespace ahrs::drivers

namespace ahrs::firmware::run {

// The production ImuSource: one driver read per data-ready event, the driver's recovery step on
// a data-ready timeout. Knows nothing of simulated chips or injected faults.
class DriverSource final : public ImuSource {
 public:
  explicit DriverSource(drivers::Mpu9250& drv) noexcept : drv_(drv) {}
  [[nodiscard]] hal::Status read(const hal::DataReadyEvent& ev, drivers::ImuSample& out) noexcept override;
  [[nodiscard]] hal::Status service(std::int64_t now_ns, drivers::ImuSample& out) noexcept override;
  [[nodiscard]] bool recovering() const noexcept override { return !drv_.running(); }
  [[nodiscard]] bool reset_device(const char* why) noexcept override { return drv_.request_reset(why); }
  [[nodiscard]] drivers::HealthCounters health() const noexcept override { return drv_.health(); }
  [[nodiscard]] const char* last_error() const noexcept override { return error_; }

 private:
  hal::Status note(hal::Status s) noexcept;  // keeps the driver's message of a failure

  drivers::Mpu9250& drv_;
  char error_[200] = {};
};

// The chip configuration that RunConfig selects: gyro/accel full scale, DLPF (SMPLRT_DIV not set).
[[nodiscard]] drivers::Mpu9250Config chip_config(const RunConfig& cfg) noexcept;

// Sets cfg.smplrt_div for `rate_hz` (1 kHz / (1 + SMPLRT_DIV)). With `exact`, a rate that is not
// 1000/(1+N) Hz is an error; otherwise the nearest divider is used. Returns "" or the error.
std::string set_sample_rate(double rate_hz, bool exact, drivers::Mpu9250Config& cfg);

struct DeviceStack {
  DeviceStack();
  ~DeviceStack();
  DeviceStack(const DeviceStack&) = delete;
  DeviceStack& operator=(const DeviceStack&) = delete;

  hal::Clock* loop_clock = nullptr;   // the clock of the data-ready timestamps
  hal::Clock* pace_clock = nullptr;   // set for simulated devices paced in real time
  hal::DataReady* drdy = nullptr;
  ImuSource* imu = nullptr;
  drivers::SimMpu9250* sim = nullptr;         // simulated devices only
  const drivers::SyntheticMotion* synthetic = nullptr;  // sim-*:synthetic: the motion (its true gyro bias)
  drivers::SimDataReady* sim_drdy = nullptr;  // when the sim's own data-ready is used
  io::ReplayStream recording;                 // sim-*:FILE, read row by row as the chip needs it
  double sample_rate_hz = 0.0;                // the rate the chip was configured to
  std::string description;                    // for the summary
  bool six_axis = false;     // the chip has no magnetometer (MPU-6500): accel + gyro, no heading
  bool input_error = false;  // open_device failed on the user's input (recording, --inject, rates): exit 2
  struct Impl;
  std::unique_ptr<Impl> impl;
};

// Builds everything for `cfg`. Returns "" on success, or an error message for the user; with
// dev.input_error set when the input was at fault (a usage error) rather than the device.
std::string open_device(const RunConfig& cfg, DeviceStack& dev);

}  // namespace ahrs::firmware::run
