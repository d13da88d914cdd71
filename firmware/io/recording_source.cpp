#include "ahrs/firmware/io/recording_source.hpp"

#include <cmath>

namespace ahrs::firmware::io {

hal::Status RecordingSource::next(drivers::TruthSample& out) noexcept {
  if (failed_) return err_.status;
  ReplayRow r;
  const ReplayStream::Next n = stream_.next(r);
  if (n == ReplayStream::Next::End) return hal::Status::NoData;
  if (n == ReplayStream::Next::Error) {
    failed_ = true;
    if (report_ != nullptr) std::fprintf(report_, "recording: %s\n", stream_.error().c_str());
    return err_.set(hal::Status::InvalidArgument, "recording", "", 0, stream_.error());
  }
  ++index_;
  out.t_ns = static_cast<std::int64_t>(std::llround(r.t_s * 1e9));
  out.gyr_rads = r.gyr_rads;
  out.acc_ms2 = r.acc_ms2;
  out.mag_uT = r.mag_uT;
  out.has_ref = stream_.info().has_ref && std::isfinite(r.ref_q[0]);
  out.ref_q = out.has_ref ? r.ref_q : std::array<float, 4>{1.0f, 0.0f, 0.0f, 0.0f};
  out.moving = r.moving == 1;
  return hal::Status::Ok;
}

}  // namespace ahrs::firmware::io
