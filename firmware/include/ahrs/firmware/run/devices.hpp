// Start-up of the device side of `ahrs run`: clocks, the simulated chip (fed by a recording or by
// synthetic motion) or a real bus, the MPU-9250 driver, the data-ready source. Allocates once.
#pragma once

#include <memory>
#include <string>

#include "ahrs/drivers/sample_source.hpp"
#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "ahrs/hal/clock.hpp"
#include "ahrs/hal/data_ready.hpp"

namespace ahrs::drivers {
class SimMpu9250;
class SimDataReady;
}  // namespace ahrs::drivers

namespace ahrs::firmware::run {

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
  drivers::SimDataReady* sim_drdy = nullptr;  // when the sim's own data-ready is used
  io::ReplayData recording;                // sim-*:FILE
  double sample_rate_hz = 0.0;                // the rate the chip was configured to
  std::string description;                    // for the summary
  struct Impl;
  std::unique_ptr<Impl> impl;
};

// Builds everything for `cfg`. Returns "" on success, or an error message for the user.
std::string open_device(const RunConfig& cfg, DeviceStack& dev);

}  // namespace ahrs::firmware::run
