// RunMavlinkHost and attach_replies (mavlink_host.hpp).
#include "ahrs/firmware/run/mavlink_host.hpp"

#include "ahrs/core/attitude_report.hpp"

namespace ahrs::firmware::run {

bool RunMavlinkHost::set_declination(bool known, float deg) noexcept {
  loop_.set_report_config(
      core::report_config(params_, compensated_, core::Declination{known, static_cast<double>(deg)}));
  return true;
}

bool RunMavlinkHost::seed_gyro_bias(const core::Vec3f& bias_rads) noexcept {
  est_.seed_gyro_bias(bias_rads);
  return true;
}

void attach_replies(Pipeline& p, std::vector<std::unique_ptr<RunOutput>>& outputs,
                    MavlinkHost* host) noexcept {
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    RunOutput& o = *outputs[i];
    for (Encoder* e : (i == 0 ? p.encoders : o.encoders).list()) {
      e->set_reply_input(o.sink.get());
      e->set_host(host);
    }
  }
}

}  // namespace ahrs::firmware::run
