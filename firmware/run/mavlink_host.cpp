// RunMavlinkHost and attach_replies (mavlink_host.hpp).
#include "ahrs/firmware/run/mavlink_host.hpp"

#include "ahrs/core/attitude_report.hpp"

#include <cinttypes>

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

void print_reply_summary(std::FILE* o, Pipeline& p, const std::vector<std::unique_ptr<RunOutput>>& outputs) {
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const RunOutput& out = *outputs[i];
    for (const Encoder* e : (i == 0 ? p.encoders : out.encoders).list()) {
      ReplyCounters c;
      if (!e->reply_counters(c) || c.bytes_read == 0) continue;
      std::fprintf(o,
                   "  replies        output %zu (%s): %" PRIu64 " bytes read, %" PRIu64 " frames (%" PRIu64
                   " bad CRC, %" PRIu64 " unknown, %" PRIu64 " signed skipped, %" PRIu64
                   " bytes outside frames), %" PRIu64 " for other targets ignored; %" PRIu64
                   " PARAM_VALUE sent (%" PRIu64 " PARAM_SET refused), %" PRIu64 " COMMAND_ACK sent, %" PRIu64
                   " read failures\n",
                   i + 1, out.what.c_str(), c.bytes_read, c.frames, c.crc_errors, c.unknown, c.signed_frames,
                   c.garbage, c.other_target, c.param_values, c.param_set_rejected, c.command_acks,
                   c.read_failures);
    }
  }
}

}  // namespace ahrs::firmware::run
