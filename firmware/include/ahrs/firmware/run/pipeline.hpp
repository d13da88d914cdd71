// What `ahrs run` builds from its configuration before the loop starts (start-up: may allocate):
// the estimator, the encoders and the loop over an opened device. run_command.cpp and the tests
// build the program's sample path through this one function.
#pragma once

#include <memory>
#include <string>

#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/devices.hpp"
#include "ahrs/firmware/run/encoder.hpp"
#include "ahrs/firmware/run/loop.hpp"

namespace ahrs::firmware::run {

// The loop's options for `cfg` on the opened device `dev` (sample rate, pacing, conditioner,
// report, failure budgets).
[[nodiscard]] LoopOptions loop_options(const RunConfig& cfg, const DeviceStack& dev);
// The encoders' settings from the [mavlink] part of the config.
[[nodiscard]] EncoderSettings encoder_settings(const RunConfig& cfg) noexcept;

struct Pipeline {
  explicit Pipeline(const core::EstimatorParams& params) : estimator(params) {}
  core::AnyEstimator estimator;
  EncoderSet encoders;
  std::unique_ptr<RunLoop> loop;
};

// Builds the encoders of cfg.protocols and the loop over `dev` (which must stay open). "" or the
// error text (an unusable mount matrix, an unknown protocol).
[[nodiscard]] std::string build_pipeline(const RunConfig& cfg, DeviceStack& dev, Pipeline& p);

}  // namespace ahrs::firmware::run
