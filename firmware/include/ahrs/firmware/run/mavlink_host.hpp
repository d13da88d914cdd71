// What the MAVLink component may change in a running `ahrs run` (MavlinkHost): the declination the
// reports are relative to, the estimator's gyro bias; and the hand-over of each output's transport
// to its encoders as their reply input.
#pragma once

#include <cstdio>
#include <memory>
#include <vector>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/estimator_iface.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/run/mavlink_params.hpp"
#include "ahrs/firmware/run/outputs.hpp"
#include "ahrs/firmware/run/pipeline.hpp"

namespace ahrs::firmware::run {

class RunMavlinkHost final : public MavlinkHost {
 public:
  RunMavlinkHost(RunLoop& loop, core::Estimator& estimator, const core::EstimatorParams& params,
                 bool compensated) noexcept
      : loop_(loop), est_(estimator), params_(params), compensated_(compensated) {}
  // The reports turn to true north (known) or back to magnetic north from the next sample on.
  bool set_declination(bool known, float deg) noexcept override;
  // The estimator subtracts this bias from the next sample on (what it learns later still applies).
  bool seed_gyro_bias(const core::Vec3f& bias_rads) noexcept override;

 private:
  RunLoop& loop_;
  core::Estimator& est_;
  core::EstimatorParams params_;
  bool compensated_;
};

// Every encoder of every output gets that output's transport as its reply input and `host`: the
// first output's are the pipeline's (the loop's sink), the others' their own.
void attach_replies(Pipeline& p, std::vector<std::unique_ptr<RunOutput>>& outputs,
                    MavlinkHost* host) noexcept;

// The summary's line of each output whose answering protocol received bytes ("  replies ...").
void print_reply_summary(std::FILE* o, Pipeline& p, const std::vector<std::unique_ptr<RunOutput>>& outputs);

}  // namespace ahrs::firmware::run
