// Encoders: MAVLink CRC/framing, NMEA checksum and sentences, text line, frame conversion.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <string_view>

#include "ahrs/core/attitude_report.hpp"
#include "ahrs/core/frames.hpp"
#include "ahrs/core/sample_conditioner.hpp"
#include "ahrs/firmware/run/telemetry.hpp"
#include "test_support.hpp"

using namespace ahrs::firmware::run;

namespace {
std::uint16_t crc_of(std::string_view s) {
  return crc_mcrf4xx(std::span<const std::uint8_t>(reinterpret_cast<const std::uint8_t*>(s.data()), s.size()));
}
float rd_f32(const std::uint8_t* p) {
  float f;
  std::memcpy(&f, p, 4);
  return f;
}
}  // namespace

TEST(MavlinkCrc, CheckValueOfCrc16Mcrf4xx) {
  // The catalogue check value of CRC-16/MCRF4XX: "123456789" -> 0x6F91.
  EXPECT_EQ(crc_of("123456789"), 0x6F91);
  EXPECT_EQ(crc_of(""), 0xFFFF);
  EXPECT_NE(crc_of("123456788"), 0x6F91);
}

TEST(MavlinkFrame, HeaderFieldsSequenceAndCrc) {
  MavlinkEncoder enc(42, 200);
  std::array<std::uint8_t, mavlink::kMaxFrame> buf{};
  const std::size_t n = enc.heartbeat(buf, true);
  ASSERT_GT(n, 12u);
  EXPECT_EQ(buf[0], 0xFD);
  EXPECT_EQ(buf[1], n - 12);  // payload length
  EXPECT_EQ(buf[4], 0);       // first sequence number
  EXPECT_EQ(buf[5], 42);
  EXPECT_EQ(buf[6], 200);
  EXPECT_EQ(buf[7] | (buf[8] << 8) | (buf[9] << 16), 0);
  // CRC over bytes 1..end of payload, then CRC_EXTRA 50.
  std::uint16_t crc = crc_mcrf4xx(std::span<const std::uint8_t>(buf.data() + 1, n - 3));
  crc = crc_mcrf4xx_accumulate(50, crc);
  EXPECT_EQ(buf[n - 2], crc & 0xFF);
  EXPECT_EQ(buf[n - 1], crc >> 8);
  const std::size_t n2 = enc.heartbeat(buf, true);
  EXPECT_EQ(n2, n);
  EXPECT_EQ(buf[4], 1);  // sequence increments
  for (int i = 0; i < 300; ++i) (void)enc.heartbeat(buf, true);
  EXPECT_EQ(enc.next_sequence(), static_cast<std::uint8_t>(302 % 256));  // wraps at 256
}

TEST(MavlinkFrame, ZeroTruncationKeepsFirstByte) {
  MavlinkEncoder enc;
  std::array<std::uint8_t, mavlink::kMaxFrame> buf{};
  std::array<std::uint8_t, 8> zeros{};
  EXPECT_EQ(enc.frame(buf, mavlink::kAttitude, zeros), 10u + 1u + 2u);
  EXPECT_EQ(buf[1], 1);
  std::array<std::uint8_t, 8> tail{1, 2, 3, 0, 0, 0, 0, 0};
  EXPECT_EQ(enc.frame(buf, mavlink::kAttitude, tail), 10u + 3u + 2u);
  EXPECT_EQ(buf[1], 3);
  std::array<std::uint8_t, 4> small{};
  EXPECT_EQ(enc.frame(std::span<std::uint8_t>(buf.data(), 20), mavlink::kAttitude, small), 0u)
      << "a buffer smaller than the largest frame is refused, not overrun";
}

TEST(MavlinkFrame, AttitudePayloadLayout) {
  MavlinkEncoder enc;
  std::array<std::uint8_t, mavlink::kMaxFrame> buf{};
  ahrs::core::AttitudeReport a;
  a.rpy_rad = {0.1f, -0.2f, 3.0f};
  a.rate_rads = {0.01f, 0.02f, 0.03f};
  const std::size_t n = enc.attitude(buf, 123456u, a);
  ASSERT_EQ(n, 12u + 28u);
  EXPECT_EQ(buf[7], 30);
  const std::uint8_t* p = buf.data() + 10;
  EXPECT_EQ(p[0] | (p[1] << 8) | (p[2] << 16) | (p[3] << 24), 123456);
  EXPECT_FLOAT_EQ(rd_f32(p + 4), 0.1f);
  EXPECT_FLOAT_EQ(rd_f32(p + 8), -0.2f);
  EXPECT_FLOAT_EQ(rd_f32(p + 12), 3.0f);
  EXPECT_FLOAT_EQ(rd_f32(p + 24), 0.03f);
}

TEST(Nmea, ChecksumKnownVectors) {
  // Widely published example sentences with their checksums.
  EXPECT_EQ(nmea_checksum("GPGLL,4916.45,N,12311.12,W,225444,A,"), 0x1D);
  EXPECT_EQ(nmea_checksum("GPRMC,092750.000,A,5321.6802,N,00630.3372,W,0.02,31.66,280511,,,A"), 0x43);
  EXPECT_EQ(nmea_checksum("GPGGA,092750.000,5321.6802,N,00630.3372,W,1,8,1.03,61.7,M,55.2,M,,"), 0x76);
}

TEST(Nmea, HchdtSentence) {
  std::array<char, kNmeaMaxSentence> buf{};
  const std::size_t n = nmea_hchdt(buf, 123.456f);
  const std::string s(buf.data(), n);
  const std::string body = "HCHDT,123.5,T";
  char cs[3];
  std::snprintf(cs, sizeof cs, "%02X", nmea_checksum(body));
  EXPECT_EQ(s, "$" + body + "*" + cs + "\r\n");
  EXPECT_EQ(s.find("\r\n"), s.size() - 2) << "exactly one CRLF";
}

TEST(Nmea, PtnthtmSentenceAndNegativeZero) {
  std::array<char, kNmeaMaxSentence> buf{};
  const std::size_t n = nmea_ptnthtm(buf, 359.96f, -0.01f, 12.34f, 64.5f, 48.25f);
  const std::string s(buf.data(), n);
  ASSERT_GT(n, 10u);
  EXPECT_EQ(s.substr(0, 9), "$PTNTHTM,");
  EXPECT_EQ(s.substr(s.size() - 2), "\r\n");
  const auto star = s.find('*');
  ASSERT_NE(star, std::string::npos);
  const std::string body = s.substr(1, star - 1);
  EXPECT_EQ(body, "PTNTHTM,360.0,N,-0.0,N,12.3,N,64.5,48.2") << s;
  char cs[3];
  std::snprintf(cs, sizeof cs, "%02X", nmea_checksum(body));
  EXPECT_EQ(s.substr(star + 1, 2), cs);
}

TEST(Nmea, RefusesWhatDoesNotFit) {
  std::array<char, 10> small{};
  EXPECT_EQ(nmea_hchdt(small, 1.0f), 0u);
  std::array<char, kNmeaMaxSentence> buf{};
  EXPECT_EQ(nmea_ptnthtm(buf, 1e30f, 1e30f, 1e30f, 1e30f, 1e30f), 0u) << "longer than 82 chars";
}

TEST(Text, LineFormat) {
  std::array<char, kTextMaxLine> buf{};
  ahrs::core::AttitudeReport r;
  r.t_ns = 1'500'000'000;
  r.q_enu_raw = {1.0f, 0.0f, 0.0f, 0.0f};
  constexpr float d = 3.14159265358979f / 180.0f;
  r.rpy_raw_rad = {1.0f * d, -2.0f * d, 90.0f * d};
  r.rpy_rad = {1.5f * d, -2.5f * d, 89.0f * d};
  r.est_flags = 0x8;
  r.sample_flags = 0x101;
  const std::size_t n = text_line(buf, r);
  EXPECT_EQ(std::string(buf.data(), n),
            "t=1.5000 q=1.00000,0.00000,0.00000,0.00000 rpy=1.00,-2.00,90.00 rpy_comp=1.50,-2.50,89.00 "
            "est=0x8 imu=0x101 bias=0.0000,0.0000,0.0000 rest=0 mag=stale mag_age=0.00 acc=ok\n");
}

namespace {
// The outputs' frames through the program's path: the conditioner turns the sensor axes into the
// body frame (mount), the estimator's body -> ENU attitude is the sensor's turned the same way, and
// make_attitude_report derives NED, Euler angles and the heading.
ahrs::core::AttitudeReport report_for(const ahrs::core::Quatf& q_sensor_enu, const ahrs::core::Mat3f& mount,
                                      const ahrs::core::Vec3f& gyr_sensor) {
  namespace core = ahrs::core;
  core::SampleConditioner c;
  core::ConditionerConfig cc;
  cc.mount = mount;
  EXPECT_STREQ(c.configure(cc), "");
  core::SensorSample s;
  s.gyr_rads = gyr_sensor;
  s.acc_ms2 = {0.0f, 0.0f, 9.81f};
  core::ConditionedSample cs;
  EXPECT_EQ(c.condition(s, cs), core::Conditioned::Step);
  core::Output out;
  out.q = core::quat_positive(core::quat_mul(q_sensor_enu, core::quat_conj(core::quat_from_matrix(mount))));
  out.flags = 0;
  return core::make_attitude_report(out, cs, 0, 0, core::ReportConfig{});
}

constexpr ahrs::core::Mat3f kFrd{{{1, 0, 0}, {0, -1, 0}, {0, 0, -1}}};  // sensor FLU -> body FRD
}  // namespace

TEST(Frames, FlatSensorFacingNorthIsLevelAtHeadingZero) {
  // Sensor x -> north, y -> west, z -> up: sensor->ENU rotation is a +90 deg yaw.
  const float h = std::sqrt(0.5f);
  const auto a = report_for({h, 0.0f, 0.0f, h}, kFrd, {0.1f, 0.2f, 0.3f});
  EXPECT_NEAR(a.rpy_rad[0], 0.0f, 1e-5f);
  EXPECT_NEAR(a.rpy_rad[1], 0.0f, 1e-5f);
  EXPECT_NEAR(a.heading_deg, 0.0f, 1e-3f);
  EXPECT_NEAR(a.q_ned[0], 1.0f, 1e-5f);
  EXPECT_FLOAT_EQ(a.rate_rads[0], 0.1f);
  EXPECT_FLOAT_EQ(a.rate_rads[1], -0.2f);
  EXPECT_FLOAT_EQ(a.rate_rads[2], -0.3f);
  EXPECT_FLOAT_EQ(a.acc_ms2[2], -9.81f) << "specific force in FRD: level reads (0, 0, -g)";
}

TEST(Frames, IdentitySensorIsHeadingEastAndNoseUpIsPositivePitch) {
  // identity: sensor x -> east
  auto a = report_for({1, 0, 0, 0}, kFrd, {});
  EXPECT_NEAR(a.heading_deg, 90.0f, 1e-3f);
  // rotate sensor about its y axis by -20 deg (x tips up towards +z in ENU): nose up.
  const float t = -20.0f * 3.14159265f / 180.0f;
  a = report_for({std::cos(t / 2), 0, std::sin(t / 2), 0}, kFrd, {});
  EXPECT_NEAR(a.rpy_rad[1] * 180.0f / 3.14159265f, 20.0f, 1e-3f);
  // rotate about x (forward) by +30 deg: the sensor's y (left) goes up -> right wing down -> roll +30.
  const float r = 30.0f * 3.14159265f / 180.0f;
  a = report_for({std::cos(r / 2), std::sin(r / 2), 0, 0}, kFrd, {});
  EXPECT_NEAR(a.rpy_rad[0] * 180.0f / 3.14159265f, 30.0f, 1e-3f);
}

TEST(Frames, TheCompensatedAttitudeIsRebuiltFromTheCompensatorsNedEulerAngles) {
  namespace core = ahrs::core;
  core::Output out;
  out.flags = 0;
  out.q = {1, 0, 0, 0};
  out.euler_comp_deg = {10.0f, -20.0f, 130.0f};  // NED roll, pitch, yaw of the body
  core::ReportConfig rc;
  rc.frame = core::NavFrame::Ned;
  rc.carry_compensated = true;
  const auto r = core::make_attitude_report(out, core::ConditionedSample{}, 0, 0, rc);
  EXPECT_NEAR(r.rpy_rad[0] * 180.0f / 3.14159265f, 10.0f, 1e-3f);
  EXPECT_NEAR(r.rpy_rad[1] * 180.0f / 3.14159265f, -20.0f, 1e-3f);
  EXPECT_NEAR(r.heading_deg, 130.0f, 1e-3f);
  EXPECT_NEAR(r.rpy_raw_rad[2] * 180.0f / 3.14159265f, 90.0f, 1e-3f) << "identity body->ENU faces east";
}

TEST(Frames, AMountThatIsNotARotationIsRefused) {
  ahrs::core::SampleConditioner c;
  ahrs::core::ConditionerConfig cc;
  cc.mount = {{{1, 0, 0}, {0, 1, 0}, {0, 0, -1}}};  // a reflection
  EXPECT_STRNE(c.configure(cc), "");
}

TEST(Encoders, NoHeap) {
  MavlinkEncoder enc;
  std::array<std::uint8_t, mavlink::kMaxFrame> mb{};
  std::array<char, kTextMaxLine> tb{};
  ahrs::test::HeapGuard g;
  std::size_t total = 0;
  for (int i = 0; i < 1000; ++i) {
    const ahrs::core::AttitudeReport a = ahrs::core::make_attitude_report(
        ahrs::core::Output{}, ahrs::core::ConditionedSample{}, 0, 0, ahrs::core::ReportConfig{});
    total += enc.attitude(mb, 1, a) + enc.attitude_quaternion(mb, 1, a) + enc.highres_imu(mb, a);
    total += nmea_hchdt(tb, 1.0f) + nmea_ptnthtm(tb, 1, 2, 3, 4, 5) + text_line(tb, a);
  }
  EXPECT_EQ(g.allocations(), 0u);
  EXPECT_GT(total, 0u);
}
