// The MAVLink component that answers (issue #21 item 2): byte streams in (good frames, garbage,
// bad CRCs, other targets, v1 frames, split frames), PARAM_VALUE / COMMAND_ACK out.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstring>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "ahrs/firmware/run/encoder.hpp"
#include "ahrs/firmware/run/mavlink_component.hpp"
#include "ahrs/firmware/run/telemetry.hpp"
#include "message_sinks.hpp"
#include "test_support.hpp"

using namespace ahrs::firmware::run;
namespace core = ahrs::core;
namespace ml = ahrs::firmware::run::mavlink;

namespace {

constexpr std::uint8_t kSys = 1, kComp = 200;

// The ground station's side: frames built with the firmware's framing (its CRC is checked against
// the standard's check value in test_telemetry.cpp and against fuzz/decoders.cpp by the fuzzers).
class Gcs {
 public:
  std::vector<std::uint8_t> frame(const ml::MessageInfo& m, std::span<const std::uint8_t> pl) {
    std::array<std::uint8_t, ml::kMaxFrame> b{};
    const std::size_t n = enc_.frame(b, m, pl);
    return {b.begin(), b.begin() + static_cast<std::ptrdiff_t>(n)};
  }
  std::vector<std::uint8_t> request_list(std::uint8_t ts = kSys, std::uint8_t tc = kComp) {
    const std::uint8_t pl[2] = {ts, tc};
    return frame(ml::kParamRequestList, pl);
  }
  std::vector<std::uint8_t> request_read(const char* name, std::int16_t index = -1) {
    std::array<std::uint8_t, 20> pl{};
    std::memcpy(pl.data(), &index, 2);
    pl[2] = kSys;
    pl[3] = kComp;
    std::memcpy(pl.data() + 4, name, std::min<std::size_t>(std::strlen(name), 16));
    return frame(ml::kParamRequestRead, pl);
  }
  std::vector<std::uint8_t> param_set(const char* name, float v) {
    std::array<std::uint8_t, 23> pl{};
    std::memcpy(pl.data(), &v, 4);
    pl[4] = kSys;
    pl[5] = kComp;
    std::memcpy(pl.data() + 6, name, std::min<std::size_t>(std::strlen(name), 16));
    pl[22] = ml::kParamTypeReal32;
    return frame(ml::kParamSet, pl);
  }
  std::vector<std::uint8_t> command(std::uint16_t cmd, std::array<float, 7> a, std::uint8_t ts = kSys,
                                    std::uint8_t tc = kComp) {
    std::array<std::uint8_t, 33> pl{};
    std::memcpy(pl.data(), a.data(), 28);
    std::memcpy(pl.data() + 28, &cmd, 2);
    pl[30] = ts;
    pl[31] = tc;
    return frame(ml::kCommandLong, pl);
  }

 private:
  MavlinkEncoder enc_{255, 190};
};

struct Reply {
  std::uint32_t msgid = 0;
  std::array<std::uint8_t, 255> pl{};
  [[nodiscard]] float f32(std::size_t o) const {
    float f;
    std::memcpy(&f, pl.data() + o, 4);
    return f;
  }
  [[nodiscard]] std::uint16_t u16(std::size_t o) const {
    return static_cast<std::uint16_t>(pl[o] | (pl[o + 1] << 8));
  }
  [[nodiscard]] std::string name() const {
    return std::string(reinterpret_cast<const char*>(pl.data() + 8),
                       strnlen(reinterpret_cast<const char*>(pl.data() + 8), 16));
  }
};

// Collects what the component sends, parsed back with the component's own parser (the frames are
// v2 from sysid 1 / compid 200).
class Replies final : public MessageOut {
 public:
  void message(std::span<const std::uint8_t> b) noexcept override {
    for (const std::uint8_t x : b)
      for (bool more = parser_.push(x); more; more = parser_.poll()) {
        Reply r;
        r.msgid = parser_.frame().msgid;
        r.pl = parser_.frame().payload;
        EXPECT_EQ(parser_.frame().sysid, kSys);
        EXPECT_EQ(parser_.frame().compid, kComp);
        got.push_back(r);
      }
  }
  std::vector<Reply> got;

 private:
  ml::FrameParser parser_;
};

class FakeHost final : public MavlinkHost {
 public:
  bool set_declination(bool known, float deg) noexcept override {
    if (!accept) return false;
    decl_known = known;
    decl = deg;
    return true;
  }
  bool seed_gyro_bias(const core::Vec3f& b) noexcept override {
    bias = b;
    ++seeds;
    return true;
  }
  bool accept = true;
  bool decl_known = false;
  float decl = 0.0f;
  core::Vec3f bias{};
  int seeds = 0;
};

core::AttitudeReport valid_report(std::int64_t t_ns = 0) {
  core::AttitudeReport r;
  r.initialising = false;
  r.est_flags = 0;
  r.t_ns = t_ns;
  return r;
}

struct Rig {
  explicit Rig(MavlinkHost* host = nullptr) : comp(mav, kSys, kComp, init(), host) {}
  static MavlinkParamInit init() {
    MavlinkParamInit p;
    p.sample_rate_hz = 200.0f;
    p.output_rate_hz = 50.0f;
    return p;
  }
  void feed(const std::vector<std::uint8_t>& b) { comp.receive(b, out); }
  MavlinkEncoder mav{kSys, kComp};
  MavlinkComponent comp;
  Replies out;
};

}  // namespace

TEST(MavlinkComponent, ParamRequestListSendsEveryParameterWithCountAndIndex) {
  Rig rig;
  Gcs gcs;
  rig.feed(gcs.request_list());
  for (int slot = 0; slot < 4; ++slot) rig.comp.slot(valid_report(), rig.out);
  const std::size_t n = MavlinkComponent::kParamCount;
  ASSERT_GE(n, 8u);
  ASSERT_EQ(rig.out.got.size(), n) << "each parameter once";
  std::set<std::string> names;
  for (std::size_t i = 0; i < n; ++i) {
    const Reply& r = rig.out.got[i];
    EXPECT_EQ(r.msgid, ml::kParamValue.id);
    EXPECT_EQ(r.u16(4), n) << "param_count";
    EXPECT_EQ(r.u16(6), i) << "param_index";
    EXPECT_LE(r.name().size(), 16u);
    EXPECT_EQ(r.name(), rig.comp.params()[i].name);
    EXPECT_EQ(r.pl[24], ml::kParamTypeReal32);
    names.insert(r.name());
  }
  EXPECT_EQ(names.size(), n) << "names unique";
  EXPECT_EQ(rig.out.got[MavlinkComponent::kOutRate].f32(0), 50.0f);
}

TEST(MavlinkComponent, ParamRequestReadByNameOrIndexUnknownNameUnanswered) {
  Rig rig;
  Gcs gcs;
  rig.feed(gcs.request_read("SAMPLE_RATE_HZ"));
  rig.feed(gcs.request_read("", MavlinkComponent::kHeartbeat));
  rig.feed(gcs.request_read("NO_SUCH_PARAM"));
  rig.feed(gcs.request_read("", 200));
  ASSERT_EQ(rig.out.got.size(), 2u);
  EXPECT_EQ(rig.out.got[0].name(), "SAMPLE_RATE_HZ");
  EXPECT_EQ(rig.out.got[0].f32(0), 200.0f);
  EXPECT_EQ(rig.out.got[0].u16(6), MavlinkComponent::kSampleRate);
  EXPECT_EQ(rig.out.got[1].name(), "HEARTBEAT_HZ");
}

TEST(MavlinkComponent, ParamSetIsRangeCheckedAsTheConfigAndARejectedValueIsAnsweredUnchanged) {
  FakeHost host;
  Rig rig(&host);
  Gcs gcs;
  rig.feed(gcs.param_set("HEARTBEAT_HZ", 5.0f));   // [mavlink] heartbeat_hz: (0, 10]
  rig.feed(gcs.param_set("HEARTBEAT_HZ", 50.0f));  // out of range
  rig.feed(gcs.param_set("HEARTBEAT_HZ", std::nanf("")));
  rig.feed(gcs.param_set("SAMPLE_RATE_HZ", 100.0f));  // read-only
  rig.feed(gcs.param_set("DECLINATION", 12.5f));
  rig.feed(gcs.param_set("DECLINATION", 190.0f));  // [heading] declination_deg: [-180, 180]
  rig.feed(gcs.param_set("DECL_ENABLE", 1.0f));
  rig.feed(gcs.param_set("OUT_RATE_HZ", 25.0f));  // read-only (the output's schedule is set at start-up)
  rig.feed(gcs.param_set("DECLINATION", -3.25f));
  rig.feed(gcs.param_set("HIGHRES_IMU", 0.5f));  // a flag is 0 or 1
  ASSERT_EQ(rig.out.got.size(), 10u) << "every PARAM_SET answered";
  const float expect[] = {5.0f, 5.0f, 5.0f, 200.0f, 12.5f, 12.5f, 1.0f, 50.0f, -3.25f, 1.0f};
  for (std::size_t i = 0; i < 10; ++i) EXPECT_EQ(rig.out.got[i].f32(0), expect[i]) << "answer " << i;
  EXPECT_EQ(rig.comp.stats().param_set_rejected, 6u);
  EXPECT_EQ(rig.comp.heartbeat_hz(), 5.0f);
  EXPECT_TRUE(host.decl_known);
  EXPECT_EQ(host.decl, -3.25f);
  host.accept = false;  // the host refuses: the value stays
  rig.feed(gcs.param_set("DECLINATION", 10.0f));
  EXPECT_EQ(rig.out.got.back().f32(0), -3.25f);
  // Without a host the live parameters are read-only.
  Rig bare;
  bare.feed(gcs.param_set("DECLINATION", 3.0f));
  ASSERT_EQ(bare.out.got.size(), 1u);
  EXPECT_EQ(bare.out.got[0].f32(0), 0.0f);
}

TEST(MavlinkComponent, EveryCommandLongIsAcked) {
  Rig rig;
  Gcs gcs;
  rig.feed(gcs.command(ml::kCmdRequestMessage, {30, 0, 0, 0, 0, 0, 0}));       // ATTITUDE: sent
  rig.feed(gcs.command(ml::kCmdRequestMessage, {9999, 0, 0, 0, 0, 0, 0}));     // not ours
  rig.feed(gcs.command(400, {1, 0, 0, 0, 0, 0, 0}));                           // arm: not a thing here
  rig.feed(gcs.command(ml::kCmdPreflightCalibration, {0, 0, 1, 0, 0, 0, 0}));  // baro
  rig.feed(gcs.command(ml::kCmdPreflightCalibration, {1, 0, 0, 0, 0, 0, 0}));  // gyro, no host
  ASSERT_EQ(rig.out.got.size(), 5u);
  const std::uint16_t cmds[] = {512, 512, 400, 241, 241};
  const std::uint8_t results[] = {ml::kResultAccepted, ml::kResultDenied, ml::kResultUnsupported,
                                  ml::kResultUnsupported, ml::kResultUnsupported};
  for (std::size_t i = 0; i < 5; ++i) {
    EXPECT_EQ(rig.out.got[i].msgid, ml::kCommandAck.id);
    EXPECT_EQ(rig.out.got[i].u16(0), cmds[i]);
    EXPECT_EQ(rig.out.got[i].pl[2], results[i]) << i;
    EXPECT_EQ(rig.out.got[i].pl[8], 255) << "target_system: the sender";
    EXPECT_EQ(rig.out.got[i].pl[9], 190) << "target_component: the sender";
  }
  EXPECT_EQ(rig.comp.take_requested(), 2u) << "ATTITUDE asked for";
  EXPECT_EQ(rig.comp.take_requested(), 0u);
}

TEST(MavlinkComponent, GyroCalibrationIsARestBiasCapture) {
  FakeHost host;
  Rig rig(&host);
  Gcs gcs;
  rig.feed(gcs.command(ml::kCmdPreflightCalibration, {1, 0, 0, 0, 0, 0, 0}));
  ASSERT_EQ(rig.out.got.size(), 1u);
  EXPECT_EQ(rig.out.got[0].pl[2], ml::kResultInProgress);
  core::AttitudeReport r = valid_report();
  for (int i = 0; i <= 100; ++i) {  // 2 s at 50 Hz, at rest with a small bias and noise
    r.t_ns = static_cast<std::int64_t>(i) * 20'000'000;
    r.rate_rads = {0.01f + ((i % 2) != 0 ? 0.001f : -0.001f), -0.02f, 0.005f};
    rig.comp.slot(r, rig.out);
  }
  ASSERT_EQ(rig.out.got.size(), 2u);
  EXPECT_EQ(rig.out.got[1].u16(0), ml::kCmdPreflightCalibration);
  EXPECT_EQ(rig.out.got[1].pl[2], ml::kResultAccepted);
  EXPECT_EQ(host.seeds, 1);
  EXPECT_NEAR(host.bias[0], 0.01f, 1e-4f);
  EXPECT_NEAR(host.bias[1], -0.02f, 1e-6f);
  EXPECT_NEAR(host.bias[2], 0.005f, 1e-6f);
  // Moving during the capture: FAILED, nothing seeded.
  rig.feed(gcs.command(ml::kCmdPreflightCalibration, {1, 0, 0, 0, 0, 0, 0}));
  r.rate_rads = {0.0f, 0.0f, 0.0f};
  rig.comp.slot(r, rig.out);
  r.rate_rads = {0.5f, 0.0f, 0.0f};
  rig.comp.slot(r, rig.out);
  ASSERT_EQ(rig.out.got.size(), 4u);
  EXPECT_EQ(rig.out.got[3].pl[2], ml::kResultFailed);
  EXPECT_EQ(host.seeds, 1);
}

TEST(MavlinkComponent, MessagesForOtherTargetsAreIgnoredBroadcastIsAnswered) {
  Rig rig;
  Gcs gcs;
  rig.feed(gcs.request_list(2, kComp));
  rig.feed(gcs.request_list(kSys, 1));
  rig.feed(gcs.command(400, {}, 7, 0));
  rig.comp.slot(valid_report(), rig.out);
  EXPECT_TRUE(rig.out.got.empty());
  EXPECT_EQ(rig.comp.stats().other_target, 3u);
  rig.feed(gcs.command(400, {}, 0, 0));
  ASSERT_EQ(rig.out.got.size(), 1u);
  rig.feed(gcs.request_list(0, 0));
  rig.comp.slot(valid_report(), rig.out);
  EXPECT_EQ(rig.out.got.size(), 1u + MavlinkComponent::kParamsPerSlot);
}

TEST(MavlinkComponent, GarbageBadCrcSplitAndV1FramesAreFramedRight) {
  Rig rig;
  Gcs gcs;
  // Noise with start bytes in it: a v2 start with unknown incompat_flags, a v1 start whose short
  // "frame" ends inside the bad frame below (its CRC fails, the bytes after its start are searched again).
  std::vector<std::uint8_t> s = {0x00, 0xFD, 0x13, 0x55, 0xFE, 0x01};
  std::vector<std::uint8_t> bad = gcs.request_read("HEARTBEAT_HZ");
  bad[12] ^= 0x01;  // a payload bit: the CRC no longer matches
  s.insert(s.end(), bad.begin(), bad.end());
  const std::vector<std::uint8_t> good = gcs.request_read("HIGHRES_IMU");
  s.insert(s.end(), good.begin(), good.end());
  // split in two receives at every position of the good frame
  rig.comp.receive(std::span<const std::uint8_t>(s.data(), s.size() - 7), rig.out);
  rig.comp.receive(std::span<const std::uint8_t>(s.data() + s.size() - 7, 7), rig.out);
  ASSERT_EQ(rig.out.got.size(), 1u);
  EXPECT_EQ(rig.out.got[0].name(), "HIGHRES_IMU");
  EXPECT_GE(rig.comp.parser_stats().crc_errors, 1u);
  EXPECT_GT(rig.comp.parser_stats().garbage, 0u);
  // A MAVLink v1 frame: STX 0xFE, len, seq, sys, comp, msgid, payload, CRC (with CRC_EXTRA).
  std::vector<std::uint8_t> v1 = {0xFE, 2, 0, 255, 190, 21, kSys, kComp};
  std::uint16_t crc = crc_mcrf4xx(std::span<const std::uint8_t>(v1.data() + 1, 7));
  crc = crc_mcrf4xx_accumulate(ml::kParamRequestList.crc_extra, crc);
  v1.push_back(static_cast<std::uint8_t>(crc & 0xFF));
  v1.push_back(static_cast<std::uint8_t>(crc >> 8));
  rig.feed(v1);
  rig.comp.slot(valid_report(), rig.out);
  EXPECT_EQ(rig.out.got.size(), 1u + MavlinkComponent::kParamsPerSlot) << "the v1 list request answered (v2)";
}

// Found by the seed corpus of fuzz_mavlink_in: a signed frame (skipped) ended in an underflowed
// buffer move (a crash).
TEST(MavlinkComponent, ASignedFrameIsSkippedAndTheNextOneAnswered) {
  Rig rig;
  Gcs gcs;
  std::vector<std::uint8_t> s = gcs.request_list();
  s[2] = 0x01;  // incompat_flags: signed; CRC again over the changed header, then a 13-byte signature
  std::uint16_t crc = crc_mcrf4xx(std::span<const std::uint8_t>(s.data() + 1, s.size() - 3));
  crc = crc_mcrf4xx_accumulate(ml::kParamRequestList.crc_extra, crc);
  s[s.size() - 2] = static_cast<std::uint8_t>(crc & 0xFF);
  s[s.size() - 1] = static_cast<std::uint8_t>(crc >> 8);
  s.insert(s.end(), 13, 0x5A);
  const auto good = gcs.request_read("EST_KIND");
  s.insert(s.end(), good.begin(), good.end());
  rig.feed(s);
  EXPECT_EQ(rig.comp.parser_stats().signed_frames, 1u);
  ASSERT_EQ(rig.out.got.size(), 1u);
  EXPECT_EQ(rig.out.got[0].name(), "EST_KIND");
}

// Found by FuzzCorpus.MavlinkInSeededMutations: frames buffered behind a bad start (a v1 "header"
// whose length reaches into them) were dropped with it when the first of them was returned.
TEST(MavlinkComponent, FramesFoundWhileResynchronisingAreAllAnswered) {
  Rig rig;
  Gcs gcs;
  std::vector<std::uint8_t> s = {0xFE, 60};  // a v1 start claiming 68 bytes: the three frames below
  for (const char* n : {"EST_KIND", "BIAS_LEARN", "CAL_ENABLE"}) {
    const auto f = gcs.request_read(n);
    s.insert(s.end(), f.begin(), f.end());
  }
  rig.feed(s);
  ASSERT_EQ(rig.out.got.size(), 3u);
  EXPECT_EQ(rig.out.got[0].name(), "EST_KIND");
  EXPECT_EQ(rig.out.got[1].name(), "BIAS_LEARN");
  EXPECT_EQ(rig.out.got[2].name(), "CAL_ENABLE");
}

TEST(MavlinkComponent, AnsweringDoesNotAllocate) {
  FakeHost host;
  Rig rig(&host);
  Gcs gcs;
  std::vector<std::uint8_t> all;
  for (const auto& f :
       {gcs.request_list(), gcs.request_read("DECLINATION"), gcs.param_set("HEARTBEAT_HZ", 2.0f),
        gcs.command(ml::kCmdRequestMessage, {0, 0, 0, 0, 0, 0, 0}), gcs.command(400, {})})
    all.insert(all.end(), f.begin(), f.end());
  ahrs::test::CountBytes count;
  ahrs::test::HeapGuard g;
  for (int i = 0; i < 200; ++i) {
    rig.comp.receive(all, count);
    rig.comp.slot(valid_report(), count);
  }
  EXPECT_EQ(g.allocations(), 0u);
  EXPECT_GT(count.bytes, 200u * 100u);
}

namespace {
// A transport whose peer sent `pending` (read() hands it out at most `into.size()` at a time).
class ReplySink final : public ahrs::hal::ByteSink {
 public:
  ahrs::hal::WriteResult write(std::span<const std::uint8_t> b) noexcept override {
    return {ahrs::hal::Status::Ok, b.size()};
  }
  ahrs::hal::Status reopen() noexcept override { return ahrs::hal::Status::Ok; }
  ahrs::hal::ReadResult read(std::span<std::uint8_t> into) noexcept override {
    const std::size_t n = std::min(into.size(), pending.size() - at);
    std::memcpy(into.data(), pending.data() + at, n);
    at += n;
    ++reads;
    return {n > 0 ? ahrs::hal::Status::Ok : ahrs::hal::Status::NoData, n};
  }
  [[nodiscard]] bool is_open() const noexcept override { return true; }
  [[nodiscard]] const ahrs::hal::ErrorInfo& last_error() const noexcept override { return err_; }
  std::vector<std::uint8_t> pending;
  std::size_t at = 0;
  int reads = 0;

 private:
  ahrs::hal::ErrorInfo err_{};
};
}  // namespace

TEST(MavlinkComponent, TheMavlinkProtocolReadsItsTransportEachSlotBoundedAndAnswers) {
  const std::unique_ptr<Encoder> enc = find_encoder("mavlink")->make(EncoderSettings{});
  ReplySink in;
  Gcs gcs;
  for (int i = 0; i < 60; ++i) {  // 60 x 20 bytes: more than one slot's read
    const auto f = gcs.request_read("BIAS_LEARN");
    in.pending.insert(in.pending.end(), f.begin(), f.end());
  }
  const auto f = gcs.param_set("HEARTBEAT_HZ", 10.0f);
  in.pending.insert(in.pending.end(), f.begin(), f.end());
  enc->set_reply_input(&in);
  Replies out;
  core::AttitudeReport r = valid_report();
  r.est_flags = core::kFlagNoHeading;
  enc->encode(r, out);
  EXPECT_EQ(in.reads, 1) << "one read per slot";
  EXPECT_EQ(in.at, MavlinkComponent::kReadPerSlot) << "bounded";
  for (int i = 1; i < 10; ++i) {
    r.t_ns = i * 20'000'000;
    enc->encode(r, out);
  }
  int values = 0, heartbeats = 0;
  for (const Reply& x : out.got) {
    values += x.msgid == ml::kParamValue.id ? 1 : 0;
    heartbeats += x.msgid == ml::kHeartbeat.id ? 1 : 0;
  }
  EXPECT_EQ(values, 61);
  // HEARTBEAT_HZ = 10 took effect: a heartbeat at t = 0 (1 Hz schedule: next at 1 s), then every 0.1 s.
  EXPECT_GE(heartbeats, 2);
}
