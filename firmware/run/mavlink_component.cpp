// The MAVLink component that answers: framing of what arrives, parameters, commands (see
// mavlink_component.hpp). Fixed buffers, no heap, no exceptions.
#include "ahrs/firmware/run/mavlink_component.hpp"

#include <cmath>
#include <cstring>

#include "ahrs/core/estimator.hpp"
#include "ahrs/firmware/run/config.hpp"

namespace ahrs::firmware::run {

namespace mavlink {

int crc_extra_of(std::uint32_t msgid) noexcept {
  constexpr MessageInfo kKnown[] = {kHeartbeat,  kScaledImu,        kAttitude,         kAttitudeQuaternion,
                                    kHighresImu, kParamRequestRead, kParamRequestList, kParamValue,
                                    kParamSet,   kCommandLong,      kCommandAck};
  for (const MessageInfo& m : kKnown)
    if (m.id == msgid) return m.crc_extra;
  return -1;
}

namespace {
constexpr std::uint8_t kStxV1 = 0xFE;
constexpr std::size_t kHeaderV1 = 6;
constexpr std::uint8_t kIncompatSigned = 0x01;
constexpr std::size_t kSignatureLen = 13;
}  // namespace

void FrameParser::discard(std::size_t k) noexcept {
  std::memmove(buf_.data(), buf_.data() + k, n_ - k);
  n_ -= k;
  need_ = 0;
}

void FrameParser::resync() noexcept {
  // Drop the start byte of the bad frame; look for the next start byte in what is buffered.
  std::size_t i = 1;
  while (i < n_ && buf_[i] != kStx && buf_[i] != kStxV1) ++i;
  stats_.garbage += i;
  discard(i);
}

bool FrameParser::push(std::uint8_t b) noexcept {
  if (consumed_ > 0) {  // the frame returned last time leaves the buffer now (its bytes were raw())
    discard(consumed_);
    consumed_ = 0;
  }
  if (n_ == 0 && b != kStx && b != kStxV1) {
    ++stats_.garbage;
    return false;
  }
  buf_[n_++] = b;
  return scan();
}

bool FrameParser::poll() noexcept {
  if (consumed_ > 0) {
    discard(consumed_);
    consumed_ = 0;
  }
  return scan();
}

bool FrameParser::scan() noexcept {
  for (;;) {
    if (n_ > 0 && buf_[0] != kStx && buf_[0] != kStxV1) resync();  // left over after a frame
    if (n_ == 0) return false;
    const bool v2 = buf_[0] == kStx;
    if (need_ == 0 && n_ >= 3) {
      if (v2 && (buf_[2] & ~kIncompatSigned) != 0) {  // an incompatibility flag we do not know
        resync();
        continue;
      }
      need_ = (v2 ? kHeaderLen : kHeaderV1) + buf_[1] + 2 +
              (v2 && (buf_[2] & kIncompatSigned) != 0 ? kSignatureLen : 0);
    }
    if (need_ == 0 || n_ < need_) return false;
    const Outcome o = complete();
    if (o == Outcome::Good) {  // stays in the buffer until the next push/poll (raw())
      raw_len_ = need_;
      consumed_ = need_;
      return true;
    }
    if (o == Outcome::Skipped)
      discard(need_);  // a whole signed frame
    else
      resync();  // and look again at what followed the bad start byte
  }
}

FrameParser::Outcome FrameParser::complete() noexcept {
  const bool v2 = buf_[0] == kStx;
  const std::size_t header = v2 ? kHeaderLen : kHeaderV1;
  const std::size_t len = buf_[1];
  const std::uint32_t msgid = v2 ? static_cast<std::uint32_t>(buf_[7] | (buf_[8] << 8) | (buf_[9] << 16))
                                 : static_cast<std::uint32_t>(buf_[5]);
  const int extra = crc_extra_of(msgid);
  if (extra < 0) {
    ++stats_.unknown;
    return Outcome::Bad;
  }
  std::uint16_t crc = crc_mcrf4xx(std::span<const std::uint8_t>(buf_.data() + 1, header - 1 + len));
  crc = crc_mcrf4xx_accumulate(static_cast<std::uint8_t>(extra), crc);
  const auto got = static_cast<std::uint16_t>(buf_[header + len] | (buf_[header + len + 1] << 8));
  if (got != crc) {
    ++stats_.crc_errors;
    return Outcome::Bad;
  }
  if (v2 && (buf_[2] & kIncompatSigned) != 0) {
    ++stats_.signed_frames;  // good CRC, but the signature is not checked: not acted on
    return Outcome::Skipped;
  }
  frame_.version = v2 ? 2 : 1;
  frame_.len = static_cast<std::uint8_t>(len);
  frame_.seq = buf_[v2 ? 4 : 2];
  frame_.sysid = buf_[v2 ? 5 : 3];
  frame_.compid = buf_[v2 ? 6 : 4];
  frame_.msgid = msgid;
  frame_.payload.fill(0);
  std::memcpy(frame_.payload.data(), buf_.data() + header, len);
  ++stats_.frames;
  return Outcome::Good;
}

}  // namespace mavlink

namespace {
float u_f32(const std::uint8_t* p) noexcept {
  float f = 0.0f;
  std::memcpy(&f, p, sizeof f);
  return f;
}
std::uint16_t u_16(const std::uint8_t* p) noexcept { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
void put_f32(std::uint8_t* p, float f) noexcept { std::memcpy(p, &f, sizeof f); }
void put_16(std::uint8_t* p, std::uint16_t v) noexcept {
  p[0] = static_cast<std::uint8_t>(v & 0xFF);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
float flag(bool b) noexcept { return b ? 1.0f : 0.0f; }
// The config's range check without its message (no heap here).
bool inside(double v, const Range& r) noexcept {
  return std::isfinite(v) && (r.lo_open ? v > r.lo : v >= r.lo) && v <= r.hi;
}
}  // namespace

MavlinkComponent::MavlinkComponent(MavlinkEncoder& mav, std::uint8_t sysid, std::uint8_t compid,
                                   const MavlinkParamInit& in, MavlinkHost* host) noexcept
    : mav_(mav),
      sysid_(sysid),
      compid_(compid),
      host_(host),
      params_{{
          {"DECLINATION", in.declination_deg, mavlink::kParamTypeReal32, true},
          {"DECL_ENABLE", flag(in.declination_known), mavlink::kParamTypeReal32, true},
          {"OUT_RATE_HZ", in.output_rate_hz, mavlink::kParamTypeReal32, false},
          {"SAMPLE_RATE_HZ", in.sample_rate_hz, mavlink::kParamTypeReal32, false},
          {"HEARTBEAT_HZ", in.heartbeat_hz, mavlink::kParamTypeReal32, true},
          {"HIGHRES_IMU", flag(in.highres_imu), mavlink::kParamTypeReal32, true},
          {"CAL_ENABLE", flag(in.calibration), mavlink::kParamTypeReal32, false},
          {"BIAS_LEARN", flag(in.bias_learning), mavlink::kParamTypeReal32, false},
          {"EST_KIND", in.estimator_kind, mavlink::kParamTypeReal32, false},
          {"EKF_SIGMA_G", in.ekf_sigma_g_rads, mavlink::kParamTypeReal32, false},
          {"EKF_C_MAG", in.ekf_c_mag, mavlink::kParamTypeReal32, false},
          {"ROB_TAU_ACC", in.robust_tau_acc_s, mavlink::kParamTypeReal32, false},
          {"ROB_TAU_MAG", in.robust_tau_mag_s, mavlink::kParamTypeReal32, false},
          {"ROB_LEAD_S", in.robust_output_lead_s, mavlink::kParamTypeReal32, false},
      }} {}

void MavlinkComponent::slot(const core::AttitudeReport& r, MessageOut& out) noexcept {
  if (in_ != nullptr) {
    const hal::ReadResult rr = in_->read(rx_);
    if (rr.status != hal::Status::Ok && rr.status != hal::Status::NoData) ++stats_.read_failures;
    if (rr.got > 0)
      receive(std::span<const std::uint8_t>(rx_.data(), rr.got < rx_.size() ? rr.got : rx_.size()), out);
  }
  for (std::size_t k = 0; k < kParamsPerSlot && list_next_ < kParamCount; ++k) send_param(list_next_++, out);
  if (capturing_) capture_step(r, out);
}

void MavlinkComponent::receive(std::span<const std::uint8_t> bytes, MessageOut& out) noexcept {
  stats_.bytes_read += bytes.size();
  for (const std::uint8_t b : bytes) {
    bool got = parser_.push(b);
    while (got) {
      handle(parser_.frame(), out);
      got = parser_.poll();
    }
  }
}

bool MavlinkComponent::for_us(std::uint8_t target_system, std::uint8_t target_component) noexcept {
  const bool ours = (target_system == 0 || target_system == sysid_) &&
                    (target_component == 0 || target_component == compid_);
  if (!ours) ++stats_.other_target;
  return ours;
}

void MavlinkComponent::handle(const mavlink::Frame& f, MessageOut& out) noexcept {
  const std::uint8_t* p = f.payload.data();
  switch (f.msgid) {
    case mavlink::kParamRequestList.id:
      if (for_us(p[0], p[1])) list_next_ = 0;  // sent from this slot on, kParamsPerSlot at a time
      break;
    case mavlink::kParamRequestRead.id:
      if (for_us(p[2], p[3])) param_request_read(f, out);
      break;
    case mavlink::kParamSet.id:
      if (for_us(p[4], p[5])) param_set(f, out);
      break;
    case mavlink::kCommandLong.id:
      if (for_us(p[30], p[31])) command_long(f, out);
      break;
    default:
      break;  // HEARTBEAT of the ground station, our own messages echoed: nothing to answer
  }
}

int MavlinkComponent::find(std::span<const std::uint8_t> id16) const noexcept {
  std::size_t len = 0;
  while (len < mavlink::kParamIdLen && id16[len] != 0) ++len;
  const std::string_view id(reinterpret_cast<const char*>(id16.data()), len);
  for (std::size_t i = 0; i < kParamCount; ++i)
    if (params_[i].name == id) return static_cast<int>(i);
  return -1;
}

void MavlinkComponent::param_request_read(const mavlink::Frame& f, MessageOut& out) noexcept {
  const auto index = static_cast<std::int16_t>(u_16(f.payload.data()));
  int i = index >= 0 ? (index < static_cast<int>(kParamCount) ? index : -1)
                     : find(std::span<const std::uint8_t>(f.payload.data() + 4, mavlink::kParamIdLen));
  if (i >= 0) send_param(static_cast<std::size_t>(i), out);  // an unknown name: no answer (the spec's rule)
}

void MavlinkComponent::param_set(const mavlink::Frame& f, MessageOut& out) noexcept {
  const int i = find(std::span<const std::uint8_t>(f.payload.data() + 6, mavlink::kParamIdLen));
  if (i < 0) return;  // not ours: no answer
  const auto k = static_cast<std::size_t>(i);
  const float v = u_f32(f.payload.data());
  if (!params_[k].writable || !apply(k, v)) ++stats_.param_set_rejected;
  send_param(k, out);  // the value in force: the new one, or the unchanged one when refused
}

bool MavlinkComponent::apply(std::size_t k, float v) noexcept {
  const double d = static_cast<double>(v);
  switch (k) {
    case kDeclination:
      if (!inside(d, ranges::kDeclinationDeg) || host_ == nullptr) return false;
      if (!host_->set_declination(params_[kDeclEnable].value != 0.0f, v)) return false;
      break;
    case kDeclEnable:
      if ((v != 0.0f && v != 1.0f) || host_ == nullptr) return false;
      if (!host_->set_declination(v != 0.0f, params_[kDeclination].value)) return false;
      break;
    case kHeartbeat:
      if (!inside(d, ranges::kHeartbeatHz)) return false;
      break;
    case kHighresImu:
      if (v != 0.0f && v != 1.0f) return false;
      break;
    default:
      return false;
  }
  params_[k].value = v;
  return true;
}

void MavlinkComponent::send_param(std::size_t k, MessageOut& out) noexcept {
  std::array<std::uint8_t, mavlink::kParamValue.payload_len> pl{};
  put_f32(pl.data(), params_[k].value);
  put_16(pl.data() + 4, static_cast<std::uint16_t>(kParamCount));
  put_16(pl.data() + 6, static_cast<std::uint16_t>(k));
  params_[k].name.copy(reinterpret_cast<char*>(pl.data() + 8), mavlink::kParamIdLen);
  pl[24] = params_[k].type;
  const std::size_t n = mav_.frame(tx_, mavlink::kParamValue, pl);
  if (n > 0) {
    out.message({tx_.data(), n});
    ++stats_.param_values;
  }
}

void MavlinkComponent::ack(std::uint16_t command, std::uint8_t result, const mavlink::Frame& to,
                           MessageOut& out) noexcept {
  std::array<std::uint8_t, mavlink::kCommandAck.payload_len> pl{};
  put_16(pl.data(), command);
  pl[2] = result;
  pl[8] = to.sysid;   // target_system: who asked
  pl[9] = to.compid;  // target_component
  const std::size_t n = mav_.frame(tx_, mavlink::kCommandAck, pl);
  if (n > 0) {
    out.message({tx_.data(), n});
    ++stats_.command_acks;
  }
}

std::uint8_t MavlinkComponent::request_message(float id) noexcept {
  if (id == static_cast<float>(mavlink::kHeartbeat.id))
    requested_ |= 1u;
  else if (id == static_cast<float>(mavlink::kAttitude.id))
    requested_ |= 2u;
  else if (id == static_cast<float>(mavlink::kAttitudeQuaternion.id))
    requested_ |= 4u;
  else if (id == static_cast<float>(mavlink::kHighresImu.id) && highres_imu())
    requested_ |= 8u;
  else
    return mavlink::kResultDenied;  // a message this component does not send
  return mavlink::kResultAccepted;
}

void MavlinkComponent::command_long(const mavlink::Frame& f, MessageOut& out) noexcept {
  const std::uint8_t* p = f.payload.data();
  const std::uint16_t cmd = u_16(p + 28);
  std::array<float, 7> a{};
  for (std::size_t i = 0; i < a.size(); ++i) a[i] = u_f32(p + 4 * i);
  if (cmd == mavlink::kCmdRequestMessage) {
    ack(cmd, request_message(a[0]), f, out);
  } else if (cmd == mavlink::kCmdPreflightCalibration) {
    // param1 = 1: gyro; every other calibration (param2..7) is not done by this component.
    bool only_gyro = a[0] == 1.0f;
    for (std::size_t i = 1; i < a.size(); ++i) only_gyro = only_gyro && a[i] == 0.0f;
    if (!only_gyro || host_ == nullptr) {
      ack(cmd, mavlink::kResultUnsupported, f, out);
    } else if (capturing_) {
      ack(cmd, mavlink::kResultInProgress, f, out);  // one capture at a time: the running one
    } else {
      capturing_ = true;
      capture_started_ = false;
      capture_sys_ = f.sysid;
      capture_comp_ = f.compid;
      ack(cmd, mavlink::kResultInProgress, f, out);
    }
  } else {
    ack(cmd, mavlink::kResultUnsupported, f, out);
  }
}

void MavlinkComponent::capture_step(const core::AttitudeReport& r, MessageOut& out) noexcept {
  mavlink::Frame to{};
  to.sysid = capture_sys_;
  to.compid = capture_comp_;
  const core::Vec3f& w = r.rate_rads;  // calibrated, the estimator's bias not removed: the bias at rest
  const bool finite = std::isfinite(w[0]) && std::isfinite(w[1]) && std::isfinite(w[2]);
  if (!core::attitude_valid(r.est_flags) || !finite) {
    capturing_ = false;
    ack(mavlink::kCmdPreflightCalibration, mavlink::kResultFailed, to, out);
    return;
  }
  if (!capture_started_) {
    capture_started_ = true;
    capture_t0_ = r.t_ns;
    capture_first_ = w;
    capture_sum_ = {};
    capture_n_ = 0;
  }
  for (std::size_t i = 0; i < 3; ++i) {
    if (std::fabs(w[i] - capture_first_[i]) > kCaptureRestRads) {  // it moved: no bias from this
      capturing_ = false;
      ack(mavlink::kCmdPreflightCalibration, mavlink::kResultFailed, to, out);
      return;
    }
    capture_sum_[i] += static_cast<double>(w[i]);
  }
  ++capture_n_;
  if (r.t_ns - capture_t0_ < kCaptureNs) return;
  core::Vec3f bias{};
  for (std::size_t i = 0; i < 3; ++i)
    bias[i] = static_cast<float>(capture_sum_[i] / static_cast<double>(capture_n_));
  capturing_ = false;
  const bool ok = host_->seed_gyro_bias(bias);
  ack(mavlink::kCmdPreflightCalibration, ok ? mavlink::kResultAccepted : mavlink::kResultFailed, to, out);
}

}  // namespace ahrs::firmware::run
