// A data-ready source: a GPIO line event (libgpiod), a periodic timer, or a simulated chip.
#pragma once

#include <cstdint>

#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

struct DataReadyEvent {
  std::int64_t timestamp_ns = 0;  // when the sample became ready (kernel edge timestamp, or the
                                  // timer's scheduled deadline), CLOCK_MONOTONIC domain
  std::uint32_t missed = 0;       // periods/edges known to be lost since the previous event
  bool late = false;              // the event was delivered after its deadline (timer only)
};

class DataReady {
 public:
  virtual ~DataReady() = default;
  // Waits at most `timeout_ns` for the next event. Returns Ok with `ev` filled, Timeout when
  // nothing arrived in time (not an error), or a failure status with last_error() set.
  [[nodiscard]] virtual Status wait(std::int64_t timeout_ns, DataReadyEvent& ev) noexcept = 0;
  [[nodiscard]] virtual const ErrorInfo& last_error() const noexcept = 0;
};

}  // namespace ahrs::hal
