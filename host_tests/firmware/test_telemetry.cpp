// Encoders: MAVLink CRC/framing, NMEA checksum and sentences, text line, frame conversion.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "ahrs/core/attitude_report.hpp"
#include "ahrs/core/rotation.hpp"
#include "ahrs/core/sample_conditioner.hpp"
#include "ahrs/firmware/run/encoder.hpp"
#include "ahrs/firmware/run/telemetry.hpp"
#include "message_sinks.hpp"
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

namespace {
// "$BODY*hh\r\n" with the checksum of BODY.
std::string sentence(const std::string& body) {
  char cs[3];
  std::snprintf(cs, sizeof cs, "%02X", nmea_checksum(body));
  return "$" + body + "*" + cs + "\r\n";
}
std::string str(const std::array<char, kNmeaMaxSentence>& b, std::size_t n) { return {b.data(), n}; }
}  // namespace

TEST(Nmea, HeadingSentences) {
  std::array<char, kNmeaMaxSentence> buf{};
  EXPECT_EQ(str(buf, nmea_hchdm(buf, 123.456f)), sentence("HCHDM,123.5,M"));
  EXPECT_EQ(str(buf, nmea_hchdg(buf, 123.456f, false, 0.0f)), sentence("HCHDG,123.5,,,,"))
      << "no declination: the variation fields are empty";
  EXPECT_EQ(str(buf, nmea_hchdg(buf, 123.456f, true, 12.5f)), sentence("HCHDG,123.5,,,12.5,E"));
  EXPECT_EQ(str(buf, nmea_hchdg(buf, 123.456f, true, -3.25f)), sentence("HCHDG,123.5,,,3.2,W"));
  EXPECT_EQ(str(buf, nmea_hchdt(buf, 123.456f, 12.5f)), sentence("HCHDT,136.0,T")) << "123.456 + 12.5";
  EXPECT_EQ(str(buf, nmea_hchdt(buf, 350.0f, 12.5f)), sentence("HCHDT,2.5,T")) << "wrapped past 360";
  EXPECT_EQ(str(buf, nmea_hchdt(buf, 5.0f, -12.5f)), sentence("HCHDT,352.5,T")) << "wrapped below 0";
  EXPECT_EQ(str(buf, nmea_hchdt(buf, 123.456f, 0.0f)), sentence("HCHDT,123.5,T"));
  const std::string s = str(buf, nmea_hchdm(buf, 1.0f));
  EXPECT_EQ(s.find("\r\n"), s.size() - 2) << "exactly one CRLF";
  EXPECT_EQ(nmea_hchdt(buf, std::nanf(""), 12.5f), 0u) << "a non-finite heading is not sent";
  EXPECT_EQ(nmea_hchdt(buf, 1.0f, INFINITY), 0u);
}

// The sentences of one slot agree: $HCHDT = $HCHDM + the declination to the tenth, exactly for a
// declination of one decimal, also where the magnetic heading is a tie of the rounding (x.25, x.75)
// or rounds up to 360.
TEST(Nmea, TrueHeadingIsTheMagneticOnePlusTheDeclinationExactly) {
  std::array<char, kNmeaMaxSentence> buf{};
  auto tenths = [&](std::size_t n, std::size_t skip) {
    const std::string s = str(buf, n);
    const std::string f = s.substr(skip, s.find(',', skip) - skip);
    const auto dot = f.find('.');
    EXPECT_EQ(dot, f.size() - 2) << s;
    return std::stoi(f.substr(0, dot)) * 10 + std::stoi(f.substr(dot + 1));
  };
  for (const float d : {12.5f, -12.5f, 0.1f, -7.3f, 179.9f, -180.0f}) {
    const int dt = static_cast<int>(std::lround(static_cast<double>(d) * 10.0));
    int checked = 0;
    for (float h : {0.0f, 0.04f, 0.05f, 100.25f, 100.75f, 359.95f, 359.96f, 359.99f, 180.0f}) {
      const int m = tenths(nmea_hchdm(buf, h), 7);
      const int t = tenths(nmea_hchdt(buf, h, d), 7);
      const int p = tenths(nmea_ptnthtm(buf, h, d, 0.0f, 0.0f, 0.0f, 0.0f), 9);
      EXPECT_TRUE(m >= 0 && m < 3600 && t >= 0 && t < 3600) << h;
      EXPECT_EQ(((m + dt) % 3600 + 3600) % 3600, t) << h << " + " << d;
      EXPECT_EQ(p, t) << "$PTNTHTM carries $HCHDT's heading";
      ++checked;
    }
    for (std::uint32_t k = 0; k < 20000; ++k) {  // headings spread over [0, 360)
      const float h = static_cast<float>(k) * 0.0179987f;
      const int m = tenths(nmea_hchdm(buf, h), 7);
      const int t = tenths(nmea_hchdt(buf, h, d), 7);
      ASSERT_EQ(((m + dt) % 3600 + 3600) % 3600, t) << h << " + " << d;
      ++checked;
    }
    EXPECT_EQ(checked, 20009);
  }
  EXPECT_EQ(str(buf, nmea_hchdm(buf, 100.25f)), sentence("HCHDM,100.3,M")) << "a tie rounds up";
  EXPECT_EQ(str(buf, nmea_hchdt(buf, 100.25f, 12.5f)), sentence("HCHDT,112.8,T"));
  EXPECT_EQ(str(buf, nmea_hchdm(buf, 359.96f)), sentence("HCHDM,0.0,M")) << "never 360.0";
}

TEST(Nmea, PtnthtmSentenceAndNegativeZero) {
  std::array<char, kNmeaMaxSentence> buf{};
  const std::size_t n = nmea_ptnthtm(buf, 359.96f, 0.0f, -0.01f, 12.34f, 64.5f, 48.25f);
  const std::string s(buf.data(), n);
  ASSERT_GT(n, 10u);
  EXPECT_EQ(s.substr(0, 9), "$PTNTHTM,");
  EXPECT_EQ(s.substr(s.size() - 2), "\r\n");
  const auto star = s.find('*');
  ASSERT_NE(star, std::string::npos);
  const std::string body = s.substr(1, star - 1);
  EXPECT_EQ(body, "PTNTHTM,0.0,N,-0.0,N,12.3,N,64.5,48.2") << s;
  char cs[3];
  std::snprintf(cs, sizeof cs, "%02X", nmea_checksum(body));
  EXPECT_EQ(s.substr(star + 1, 2), cs);
}

TEST(Nmea, RefusesWhatDoesNotFit) {
  std::array<char, 10> small{};
  EXPECT_EQ(nmea_hchdt(small, 1.0f, 0.0f), 0u);
  EXPECT_EQ(nmea_hchdm(small, 1.0f), 0u);
  std::array<char, kNmeaMaxSentence> buf{};
  EXPECT_EQ(nmea_ptnthtm(buf, 1.0f, 0.0f, 1e30f, 1e30f, 1e30f, 1e30f), 0u) << "longer than 82 chars";
  EXPECT_EQ(nmea_hchdg(buf, 1.0f, true, std::nanf("")), 0u) << "a non-finite declination is not sent";
  EXPECT_GT(nmea_hchdg(buf, 1.0f, false, std::nanf("")), 0u) << "... unless there is none";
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
    total += nmea_hchdm(tb, 1.0f) + nmea_hchdg(tb, 1.0f, true, 12.5f) + nmea_hchdt(tb, 1.0f, 12.5f) +
             nmea_ptnthtm(tb, 1, 12.5f, 2, 3, 4, 5) + text_line(tb, a) + text_metadata_line(tb, a);
  }
  EXPECT_EQ(g.allocations(), 0u);
  EXPECT_GT(total, 0u);
}

// ---- magnetic declination: which north the outputs are relative to ---------------------------

namespace {
namespace core = ahrs::core;
constexpr float kDegF = 3.14159265358979f / 180.0f;

// A report of a tilted, turned body (ekf+comp carried, so raw and compensated differ).
core::AttitudeReport declination_report(float decl_deg, bool known, float yaw_deg = 300.0f) {
  core::Output out;
  out.flags = 0;
  out.q = core::quat_from_euler_zyx_deg(core::Vec3f{20.0f, -10.0f, 45.0f});  // body -> ENU
  out.euler_comp_deg = {5.0f, 15.0f, yaw_deg};                               // NED roll, pitch, yaw
  core::EstimatorParams p;
  p.kind = core::EstimatorKind::EkfComp;
  p.ekf.frame = core::NavFrame::Ned;
  const core::ReportConfig rc = core::report_config(p, true, core::Declination{known, decl_deg});
  core::ConditionedSample cs;
  cs.in.mag_uT = {20.0f, 5.0f, 40.0f};
  return core::make_attitude_report(out, cs, 0, 0, rc);
}

float wrap180(float a) { return std::remainder(a, 360.0f); }

// Rotation angle between two unit quaternions [deg], from the vector part of a* (x) b (acos of the
// dot product is too coarse near 1 in float).
float angle_deg(const core::Quatf& a, const core::Quatf& b) {
  const core::Quatf d = core::quat_mul(core::quat_conj(a), b);
  const float v = std::sqrt(d[1] * d[1] + d[2] * d[2] + d[3] * d[3]);
  return 2.0f * std::asin(std::fmin(1.0f, v)) / kDegF;
}

using ahrs::test::Collect;
}  // namespace

// Issue #11: a message with a non-finite value is not sent, and the loop is told (it counts them).
TEST(Encoders, ANonFiniteValueSuppressesTheMessageAndSaysSo) {
  for (const EncoderEntry& e : encoder_registry()) {
    if (e.make == nullptr) continue;  // a name the parsers know whose encoder is not built (signalk)
    const std::unique_ptr<Encoder> enc = e.make(EncoderSettings{});
    core::AttitudeReport r = declination_report(0.0f, false);
    Collect ok;
    enc->encode(r, ok);
    ok.msgs.clear();
    enc->encode(r, ok);  // a steady slot (after any start-up line)
    EXPECT_EQ(ok.suppressed_n, 0) << e.name;
    const std::size_t steady = ok.msgs.size();
    EXPECT_GT(steady, 0u) << e.name;
    r.heading_deg = r.heading_mag_deg = std::nanf("");
    r.rpy_rad = r.rpy_raw_rad = {std::nanf(""), std::nanf(""), std::nanf("")};
    r.q_ned = r.q_enu = r.q_enu_raw = {std::nanf(""), 0.0f, 0.0f, 0.0f};
    Collect bad;
    enc->encode(r, bad);
    EXPECT_GT(bad.suppressed_n, 0) << e.name;
    for (const std::string& m : bad.msgs) EXPECT_EQ(m.find("nan"), std::string::npos) << e.name << ": " << m;
  }
}

TEST(Declination, TheReportTurnsToTrueNorthAboutTheVertical) {
  const core::AttitudeReport m = declination_report(0.0f, false);
  const core::AttitudeReport t = declination_report(12.5f, true);
  EXPECT_EQ(m.north, core::North::Magnetic);
  EXPECT_EQ(t.north, core::North::True);
  EXPECT_FLOAT_EQ(t.declination_deg, 12.5f);
  EXPECT_FLOAT_EQ(m.heading_deg, m.heading_mag_deg) << "without a declination: the magnetic heading";
  EXPECT_NEAR(m.heading_mag_deg, 300.0f, 1e-3f);
  EXPECT_FLOAT_EQ(t.heading_mag_deg, m.heading_mag_deg) << "the magnetic heading stays";
  EXPECT_NEAR(t.heading_deg, 312.5f, 1e-4f);
  // yaw +12.5 deg (wrapped to (-180, 180]), roll and pitch unchanged, for both attitudes
  EXPECT_NEAR(wrap180(t.rpy_rad[2] / kDegF - m.rpy_rad[2] / kDegF - 12.5f), 0.0f, 1e-4f);
  EXPECT_NEAR(wrap180(t.rpy_raw_rad[2] / kDegF - m.rpy_raw_rad[2] / kDegF - 12.5f), 0.0f, 1e-4f);
  for (int i = 0; i < 2; ++i) {
    EXPECT_FLOAT_EQ(t.rpy_rad[i], m.rpy_rad[i]);
    EXPECT_FLOAT_EQ(t.rpy_raw_rad[i], m.rpy_raw_rad[i]);
  }
  // the quaternions: true = (turn about down by +12.5 deg in NED, about up by -12.5 deg in ENU) x magnetic
  const core::Quatf rz_ned = core::quat_from_euler_zyx_deg(core::Vec3f{0.0f, 0.0f, 12.5f});
  EXPECT_LT(angle_deg(t.q_ned, core::quat_mul(rz_ned, m.q_ned)), 1e-3f);
  EXPECT_LT(angle_deg(t.q_ned, core::quat_from_euler_zyx_rad(t.rpy_rad)), 1e-3f) << "q_ned and rpy agree";
  EXPECT_LT(angle_deg(t.q_ned, core::ned_from_enu(t.q_enu)), 1e-3f) << "ENU and NED agree";
  EXPECT_LT(angle_deg(core::ned_from_enu(m.q_enu_raw), core::quat_from_euler_zyx_rad(m.rpy_raw_rad)), 1e-3f);
  EXPECT_LT(angle_deg(core::ned_from_enu(t.q_enu_raw), core::quat_from_euler_zyx_rad(t.rpy_raw_rad)), 1e-3f);
  EXPECT_GT(angle_deg(t.q_ned, m.q_ned), 12.0f);
  EXPECT_GE(t.q_ned[0], 0.0f);
  EXPECT_FLOAT_EQ(t.mag_dip_deg, m.mag_dip_deg) << "the dip does not depend on the north";
  // wrapping: 350 + 12.5 -> 2.5; 5 - 12.5 -> 352.5; +-180
  EXPECT_NEAR(declination_report(12.5f, true, 350.0f).heading_deg, 2.5f, 1e-3f);
  EXPECT_NEAR(declination_report(-12.5f, true, 5.0f).heading_deg, 352.5f, 1e-3f);
  const core::AttitudeReport w = declination_report(180.0f, true, 180.0f);
  EXPECT_NEAR(wrap180(w.heading_deg), 0.0f, 1e-3f);
  EXPECT_TRUE(w.heading_deg >= 0.0f && w.heading_deg < 360.0f);
  EXPECT_TRUE(w.rpy_rad[2] > -3.1416f && w.rpy_rad[2] <= 3.1416f);
  // a configured declination of 0 is true north (the same angles)
  const core::AttitudeReport z = declination_report(0.0f, true);
  EXPECT_EQ(z.north, core::North::True);
  EXPECT_FLOAT_EQ(z.heading_deg, m.heading_deg);
}

TEST(Declination, MavlinkAttitudeYawAndQuaternionAreTrue) {
  const core::AttitudeReport m = declination_report(0.0f, false);
  const core::AttitudeReport t = declination_report(12.5f, true);
  MavlinkEncoder enc;
  std::array<std::uint8_t, mavlink::kMaxFrame> buf{};
  ASSERT_GT(enc.attitude(buf, 1, m), 0u);
  const float yaw_m = rd_f32(buf.data() + 10 + 12);
  ASSERT_GT(enc.attitude(buf, 1, t), 0u);
  const float yaw_t = rd_f32(buf.data() + 10 + 12);
  EXPECT_NEAR(wrap180((yaw_t - yaw_m) / kDegF - 12.5f), 0.0f, 1e-4f);
  ASSERT_GT(enc.attitude_quaternion(buf, 1, t), 0u);
  const core::Quatf q{rd_f32(buf.data() + 14), rd_f32(buf.data() + 18), rd_f32(buf.data() + 22),
                      rd_f32(buf.data() + 26)};
  EXPECT_LT(angle_deg(q, t.q_ned), 1e-4f);
}

TEST(Declination, NmeaSendsTheTrueHeadingOnlyWithADeclination) {
  for (const bool known : {false, true}) {
    EncoderSet set;
    const std::string names[] = {"nmea"};
    EncoderSettings heading_only;  // the heading sentences ($HCXDR, $HCROT: test_marine.cpp)
    heading_only.nmea_xdr = heading_only.nmea_rot = false;
    ASSERT_EQ(set.create(names, heading_only), "");
    Collect c;
    const core::AttitudeReport r = declination_report(12.5f, known);
    set.list()[0]->encode(r, c);
    char hdm[16];
    std::snprintf(hdm, sizeof hdm, "%.1f", static_cast<double>(r.heading_mag_deg));
    if (!known) {
      ASSERT_EQ(c.msgs.size(), 3u);
      EXPECT_EQ(c.msgs[0], sentence(std::string("HCHDM,") + hdm + ",M"));
      EXPECT_EQ(c.msgs[1], sentence(std::string("HCHDG,") + hdm + ",,,,"));
      EXPECT_EQ(c.msgs[2].rfind(std::string("$PTNTHTM,") + hdm + ",N,", 0), 0u) << "magnetic: " << c.msgs[2];
      for (const std::string& m : c.msgs) EXPECT_EQ(m.find("HDT"), std::string::npos) << "no $HCHDT: " << m;
    } else {
      ASSERT_EQ(c.msgs.size(), 4u);
      std::array<char, kNmeaMaxSentence> buf{};
      EXPECT_EQ(c.msgs[0], sentence(std::string("HCHDM,") + hdm + ",M"));
      EXPECT_EQ(c.msgs[1], sentence(std::string("HCHDG,") + hdm + ",,,12.5,E"));
      EXPECT_EQ(c.msgs[2], str(buf, nmea_hchdt(buf, r.heading_mag_deg, 12.5f)));
      EXPECT_EQ(c.msgs[2].substr(0, 13), "$HCHDT,312.5,") << c.msgs[2];
      EXPECT_EQ(c.msgs[3].rfind("$PTNTHTM,312.5,N,", 0), 0u) << "true, as $HCHDT: " << c.msgs[3];
    }
  }
}

TEST(Declination, TextSaysItsNorthOnceFirst) {
  for (const bool known : {false, true}) {
    EncoderSet set;
    const std::string names[] = {"text"};
    ASSERT_EQ(set.create(names, EncoderSettings{}), "");
    Collect c;
    const core::AttitudeReport r = declination_report(-3.25f, known);
    set.list()[0]->encode(r, c);
    set.list()[0]->encode(r, c);
    ASSERT_EQ(c.msgs.size(), 3u);
    EXPECT_EQ(c.msgs[0], known ? "# ahrs text: north=true declination_deg=-3.25 (q, rpy and rpy_comp relative to "
                                 "true north: yaw = magnetic yaw + declination, east positive)\n"
                               : "# ahrs text: north=magnetic (q, rpy and rpy_comp relative to magnetic north: no "
                                 "declination configured)\n");
    EXPECT_EQ(c.msgs[1].rfind("t=", 0), 0u);
    EXPECT_EQ(c.msgs[2].rfind("t=", 0), 0u) << "the metadata line comes once";
  }
}

namespace {
// The slots (index, at 50 Hz from t = 0) of a text stream that are preceded by the metadata line;
// output_reopened() is called before slot `reopen_at` (-1: never).
std::vector<int> text_metadata_slots(const EncoderSettings& settings, int slots, int reopen_at) {
  EncoderSet set;
  const std::string names[] = {"text"};
  EXPECT_EQ(set.create(names, settings), "");
  core::AttitudeReport r = declination_report(12.5f, true);
  std::vector<int> at;
  Collect c;
  for (int k = 0; k < slots; ++k) {
    if (k == reopen_at) set.list()[0]->output_reopened();
    r.t_ns = std::int64_t{k} * 20'000'000;
    c.msgs.clear();
    set.list()[0]->encode(r, c);
    EXPECT_EQ(c.msgs.back().rfind("t=", 0), 0u) << "slot " << k << ": its line last";
    if (c.msgs.size() == 2) {
      EXPECT_EQ(c.msgs[0].rfind("# ahrs text: north=true declination_deg=12.5 (", 0), 0u) << c.msgs[0];
      at.push_back(k);
    } else {
      EXPECT_EQ(c.msgs.size(), 1u) << "slot " << k;
    }
  }
  return at;
}
}  // namespace

TEST(Declination, TextRepeatsItsNorthEvery10SecondsAndAfterAReopen) {
  // 25 s at 50 Hz (t = 0 .. 24.98): at t = 0, 10, 20 s
  EXPECT_EQ(text_metadata_slots(EncoderSettings{}, 1250, -1), (std::vector<int>{0, 500, 1000}));
  // reopened before t = 7 s: there too; the 10 s schedule stays where it was
  EXPECT_EQ(text_metadata_slots(EncoderSettings{}, 1250, 350), (std::vector<int>{0, 350, 500, 1000}));
  EncoderSettings once;
  once.text_metadata_period_ns = 0;
  EXPECT_EQ(text_metadata_slots(once, 1250, 700), (std::vector<int>{0, 700}));
  EncoderSettings fast;
  fast.text_metadata_period_ns = 3'000'000'000;  // a slot at 3.00 s, 6.00 s, ... exactly
  EXPECT_EQ(text_metadata_slots(fast, 500, -1), (std::vector<int>{0, 150, 300, 450}));
}
