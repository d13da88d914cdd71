// What feeds the simulated chip: truth samples in SI units, in the accel/gyro axes.
// The firmware implements it over a replay CSV recording; SyntheticMotion implements it with a
// deterministic motion generator and a datasheet noise model.
#pragma once

#include <array>
#include <cstdint>

#include "ahrs/hal/status.hpp"

namespace ahrs::drivers {

struct TruthSample {
  std::int64_t t_ns = 0;                 // sample time in the source's own time base
  std::array<float, 3> gyr_rads{};       // angular rate, sensor (accel/gyro) axes
  std::array<float, 3> acc_ms2{};        // specific force, sensor axes (+9.81 up at rest)
  std::array<float, 3> mag_uT{};         // magnetic field, sensor (accel) axes
  std::array<float, 4> ref_q{1.0f, 0.0f, 0.0f, 0.0f};  // sensor -> ENU, w first; valid if has_ref
  bool has_ref = false;
  bool moving = false;
};

class SampleSource {
 public:
  virtual ~SampleSource() = default;
  // Next sample: Ok with `out` filled; NoData at the end of the source; a failure status
  // (with last_error()) when the source is broken (e.g. a malformed recording line).
  [[nodiscard]] virtual hal::Status next(TruthSample& out) noexcept = 0;
  [[nodiscard]] virtual const hal::ErrorInfo& last_error() const noexcept = 0;
};

}  // namespace ahrs::drivers
