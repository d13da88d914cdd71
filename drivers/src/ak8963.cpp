#include "ahrs/drivers/ak8963.hpp"

#include <cstdio>
#include <cstring>

#include "ahrs/drivers/ak8963_registers.hpp"

namespace ahrs::drivers {

namespace ak = ak8963;
using hal::Status;

namespace {
constexpr std::int64_t kPollPeriod_ns = 1'000'000;
constexpr std::int64_t kNsPerMs = 1'000'000;
constexpr int kOpRetries = 2;        // extra attempts of an operation after a host-bus glitch
constexpr int kMaxPollGlitches = 8;  // failed I2C_MST_STATUS polls tolerated per operation
constexpr std::uint8_t kBusIdleLow = 0x00;
constexpr std::uint8_t kBusIdleHigh = 0xFF;
bool is_bus_glitch(Status s) { return s == Status::BusError || s == Status::Nack; }
std::int16_t le16(const std::uint8_t* p) {
  return static_cast<std::int16_t>(static_cast<std::uint16_t>((p[1] << 8) | p[0]));
}

// The start-up script (reference §6.6): power-down between every mode change.
enum class Check : std::uint8_t { None, Wia, AsaX, AsaY, AsaZ };
struct Op {
  bool write;
  ak::Register reg;
  std::uint8_t value;
  std::int64_t wait_ns;
  Check check;
};
constexpr std::uint8_t mode(ak::Mode md, bool bit16) {
  return static_cast<std::uint8_t>(ak::CNTL1::MODE.put(static_cast<std::uint8_t>(md)) |
                                   (bit16 ? ak::CNTL1::BIT : 0u));
}
constexpr std::size_t kSrstOp = 0;
constexpr std::size_t kWiaOp = 1;
constexpr std::array<Op, 9> kScript{{
    {true, ak::Register::CNTL2, ak::CNTL2::SRST, ak::kSoftResetWait_ns, Check::None},
    {false, ak::Register::WIA, 0, 0, Check::Wia},
    {true, ak::Register::CNTL1, mode(ak::Mode::PowerDown, false), ak::kModeChangeWait_ns, Check::None},
    {true, ak::Register::CNTL1, mode(ak::Mode::FuseRom, true), ak::kModeChangeWait_ns, Check::None},
    {false, ak::Register::ASAX, 0, 0, Check::AsaX},
    {false, ak::Register::ASAY, 0, 0, Check::AsaY},
    {false, ak::Register::ASAZ, 0, 0, Check::AsaZ},
    {true, ak::Register::CNTL1, mode(ak::Mode::PowerDown, false), ak::kModeChangeWait_ns, Check::None},
    {true, ak::Register::CNTL1, mode(ak::Mode::Continuous2, true), ak::kModeChangeWait_ns, Check::None},
}};
}  // namespace

void Ak8963::begin(std::int64_t now, const Ak8963Timing& t) noexcept {
  timing_ = t;
  state_ = State::Init;
  phase_ = Phase::Begin;
  op_ = 0;
  op_retries_ = 0;
  poll_glitches_ = 0;
  reset_deadline_ = now + t.reset_timeout_ns;
  have_block_ = false;
  have_value_ = false;
  last_activity_ns_ = now;
  err_.clear();
}

void Ak8963::fail(std::int64_t retry_at) noexcept {
  state_ = State::Backoff;
  retry_at_ = retry_at;
}

Status Ak8963::step(std::int64_t now, std::int64_t& deadline) noexcept {
  deadline = now;
  if (state_ != State::Init || io_ == nullptr)
    return err_.set(Status::InvalidArgument, "ak8963", "step", 0, "not initialising");
  const std::uint32_t g0 = io_->glitches();
  const Status r = step_inner(now, deadline);
  health_.bus_errors += io_->glitches() - g0;  // transfers the adapter repeated
  if (r == Status::Ok) {
    state_ = State::Streaming;
    last_activity_ns_ = now;
  }
  return r;
}

// A bus glitch on the host side of a transfer repeats the whole (idempotent) operation.
bool Ak8963::retry_glitch(Status s, std::int64_t now, std::int64_t& deadline) noexcept {
  if (!is_bus_glitch(s) || op_retries_ >= kOpRetries) return false;
  ++op_retries_;
  ++health_.bus_errors;
  phase_ = Phase::Begin;
  deadline = now;
  return true;
}

Status Ak8963::step_inner(std::int64_t now, std::int64_t& deadline) noexcept {
  if (phase_ == Phase::Begin) {
    const Status s = begin_op(now, deadline);
    if (s != Status::Ok || phase_ != Phase::Poll) return s;
  }
  if (phase_ == Phase::Poll) return poll_op(now, deadline);
  // Phase::Wait: the wait after the op has passed (called again only at the deadline)
  phase_ = Phase::Begin;
  if (repeat_) {
    repeat_ = false;
    return Status::NoData;
  }
  if (++op_ >= kScript.size()) return Status::Ok;
  return Status::NoData;
}

// The WIA read failed (the AK8963 still in its soft reset NACKs, or reads another value): read it
// again later while the reset deadline has not passed.
bool Ak8963::wia_again(std::int64_t now, std::int64_t& deadline) noexcept {
  if (op_ != kWiaOp || now >= reset_deadline_) return false;
  ++wia_retries_;
  op_retries_ = 0;
  poll_glitches_ = 0;
  phase_ = Phase::Wait;
  repeat_ = true;
  deadline = now + timing_.wia_retry_ns;
  return true;
}

Status Ak8963::begin_op(std::int64_t now, std::int64_t& deadline) noexcept {
  const Op& op = kScript[op_];
  const Status s =
      op.write ? io_->begin_write(ak::addr(op.reg), op.value) : io_->begin_read(ak::addr(op.reg));
  if (s != Status::Ok && wia_again(now, deadline)) return Status::NoData;
  if (s != Status::Ok && retry_glitch(s, now, deadline)) return Status::NoData;
  if (s != Status::Ok) return err_.set(s, "mpu9250", "AK8963", 0, io_->last_error().message);
  op_deadline_ = now + timing_.op_timeout_ns;
  phase_ = Phase::Poll;
  return Status::Ok;
}

Status Ak8963::poll_op(std::int64_t now, std::int64_t& deadline) noexcept {
  const Op& op = kScript[op_];
  std::uint8_t v = 0;
  const Status s = io_->poll(v);
  if (s == Status::NoData) {
    if (now >= op_deadline_ && poll_glitches_ > 0 && retry_glitch(Status::BusError, now, deadline))
      return Status::NoData;  // a failed poll may have cleared DONE: repeat the op
    if (now >= op_deadline_) {
      char d[150];
      std::snprintf(d, sizeof d,
                    "transfer of AK8963 register 0x%02X not done within %lld ms (I2C_SLV4_DONE never set)",
                    ak::addr(op.reg), static_cast<long long>(timing_.op_timeout_ns / kNsPerMs));
      return err_.set(Status::Timeout, "mpu9250", "AK8963", 0, d);
    }
    deadline = now + kPollPeriod_ns;
    return Status::NoData;
  }
  // An AK8963 NACK (SLV4_NACK) is an answer, not a host-bus glitch: not retried (but WIA is read
  // again until the reset deadline). A failed read of I2C_MST_STATUS (read-clear) is polled again;
  // if it had cleared DONE, the op times out and is repeated.
  const bool ak_nack = s == Status::Nack && io_->slave_nacked();
  if (s != Status::Ok && !ak_nack && is_bus_glitch(s) && io_->path() == MagPath::InternalMaster &&
      poll_glitches_ < kMaxPollGlitches) {
    ++poll_glitches_;
    ++health_.bus_errors;
    deadline = now + kPollPeriod_ns;
    return Status::NoData;
  }
  if (s != Status::Ok && wia_again(now, deadline)) return Status::NoData;
  if (s != Status::Ok && !ak_nack && retry_glitch(s, now, deadline)) return Status::NoData;
  if (s != Status::Ok) return err_.set(s, "mpu9250", "AK8963", 0, io_->last_error().message);
  op_retries_ = 0;
  poll_glitches_ = 0;
  return check(v, now, deadline);
}

Status Ak8963::check(std::uint8_t v, std::int64_t now, std::int64_t& deadline) noexcept {
  const Op& op = kScript[op_];
  char d[150];
  switch (op.check) {
    case Check::Wia:
      if (v != ak::kWia) {
        if (wia_again(now, deadline)) return Status::NoData;
        std::snprintf(
            d, sizeof d,
            "WIA (0x00) read 0x%02X, expected 0x48: no AK8963 behind this MPU-9250 (MPU-6500-based board?)",
            v);
        return err_.set(Status::WrongDevice, "mpu9250", "AK8963", 0, d);
      }
      break;
    case Check::AsaX:
    case Check::AsaY:
    case Check::AsaZ: {
      const std::size_t i = static_cast<std::size_t>(op.check) - static_cast<std::size_t>(Check::AsaX);
      if (v == kBusIdleLow || v == kBusIdleHigh) {
        std::snprintf(d, sizeof d,
                      "ASA%c (0x%02X) read 0x%02X: fuse ROM not readable (not in fuse-ROM mode?)",
                      static_cast<char>('X' + i), ak::addr(op.reg), v);
        return err_.set(Status::WrongDevice, "mpu9250", "AK8963", 0, d);
      }
      asa_[i] = v;
      asa_scale_[i] = (static_cast<float>(v) + ak::kAsaOffset) / ak::kAsaDivisor;
      break;
    }
    case Check::None:
      break;
  }
  if (op_ == kSrstOp) reset_deadline_ = now + timing_.reset_timeout_ns;
  phase_ = Phase::Wait;
  deadline = now + op.wait_ns;
  return Status::NoData;
}

Ak8963::Block Ak8963::decode(const std::uint8_t* mag8, std::int64_t now) noexcept {
  const std::uint8_t st1 = mag8[0], st2 = mag8[7];
  const bool changed = !have_block_ || std::memcmp(mag8, last_block_.data(), last_block_.size()) != 0;
  std::memcpy(last_block_.data(), mag8, last_block_.size());
  have_block_ = true;
  if (!(st1 & ak::ST1::DRDY) || !changed) return Block::Old;
  last_activity_ns_ = now;
  if (st2 & ak::ST2::HOFL) return Block::Overflow;
  if (!(st2 & ak::ST2::BITM)) return Block::NoBitm;  // CNTL1.BIT lost: not in 16-bit mode
  std::array<float, 3> h{};
  for (std::size_t i = 0; i < 3; ++i)
    h[i] = static_cast<float>(le16(mag8 + 1 + 2 * i)) * asa_scale_[i] * ak::kUtPerLsb16;
  // AK8963 axes -> accel axes: x = my, y = mx, z = -mz (reference §4)
  last_uT_ = {h[1], h[0], -h[2]};
  have_value_ = true;
  return Block::Fresh;
}

void Ak8963::fill(const std::uint8_t* block, std::int64_t now, ImuSample& out) noexcept {
  bool fresh = false;
  if (block != nullptr) {
    switch (decode(block, now)) {
      case Block::Fresh:
        fresh = true;
        break;
      case Block::Overflow:
        ++health_.mag_overflows;
        out.flags |= kSampleMagOverflow;
        break;
      case Block::NoBitm:
        ++health_.bad_register;
        break;
      case Block::Old:
        break;
    }
  }
  if (fresh) {
    out.flags |= kSampleMagFresh;
  } else {
    ++health_.mag_stale;
    out.flags |= kSampleMagStale;
  }
  if (!have_value_) {
    out.flags |= kSampleMagInvalid;
    out.mag_uT = {};
  } else {
    out.mag_uT = last_uT_;
  }
}

}  // namespace ahrs::drivers
