// Marine outputs (issue #21 item 3): NMEA $HCXDR (pitch, roll) and $HCROT (rate of turn), the
// SignalK delta encoder, their run-config switches.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "ahrs/core/attitude_report.hpp"
#include "ahrs/core/rotation.hpp"
#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/encoder.hpp"
#include "ahrs/firmware/run/telemetry.hpp"
#include "message_sinks.hpp"
#include "test_support.hpp"

using namespace ahrs::firmware::run;
namespace core = ahrs::core;

namespace {

std::string sentence(const std::string& body) {
  char cs[3];
  std::snprintf(cs, sizeof cs, "%02X", nmea_checksum(body));
  return "$" + body + "*" + cs + "\r\n";
}

std::string fixed5(float v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.5f", static_cast<double>(v));
  return b;
}

using ahrs::test::Collect;

// A valid report: level, heading 30 deg magnetic, turning at 0.1 rad/s (body z) with a 0.02 rad/s bias.
core::AttitudeReport turning_report() {
  core::AttitudeReport r;
  r.initialising = false;
  r.est_flags = 0;
  r.rpy_rad = {0.05f, -0.1f, 0.5235988f};
  r.q_ned = core::quat_from_euler_zyx_deg(core::Vec3f{0.0f, 0.0f, 30.0f});
  r.heading_deg = r.heading_mag_deg = 30.0f;
  r.rate_rads = {0.0f, 0.0f, 0.1f};
  r.gyro_bias_rads = {0.0f, 0.0f, 0.02f};
  return r;
}

std::unique_ptr<Encoder> make(std::string_view name, const EncoderSettings& s = EncoderSettings{}) {
  const EncoderEntry* e = find_encoder(name);
  return e != nullptr ? e->make(s) : nullptr;
}

}  // namespace

TEST(MarineNmea, XdrSentenceNamesThePitchAndRollTransducers) {
  std::array<char, kNmeaMaxSentence + 1> b{};
  EXPECT_EQ(std::string(b.data(), nmea_hcxdr(b, 3.26f, -12.04f)),
            sentence("HCXDR,A,3.3,D,PTCH,A,-12.0,D,ROLL"));
  // As $PTNTHTM: a small negative value keeps its sign ("-0.0"), an exact zero does not.
  EXPECT_EQ(std::string(b.data(), nmea_hcxdr(b, -0.01f, -0.0f)),
            sentence("HCXDR,A,-0.0,D,PTCH,A,0.0,D,ROLL"));
  EXPECT_EQ(nmea_hcxdr(b, std::nanf(""), 0.0f), 0u);
  EXPECT_EQ(std::string(b.data(), nmea_hcxdr(b, -90.0f, -180.0f)),
            sentence("HCXDR,A,-90.0,D,PTCH,A,-180.0,D,ROLL"));
}

TEST(MarineNmea, RotSentenceInDegreesPerMinute) {
  std::array<char, kNmeaMaxSentence + 1> b{};
  EXPECT_EQ(std::string(b.data(), nmea_hcrot(b, -90.04f)), sentence("HCROT,-90.0,A"));
  EXPECT_EQ(std::string(b.data(), nmea_hcrot(b, 12345.67f)), sentence("HCROT,12345.7,A"));
  EXPECT_EQ(nmea_hcrot(b, INFINITY), 0u);
}

TEST(MarineNmea, TheRateOfTurnIsAboutTheEarthVerticalLessTheBias) {
  core::AttitudeReport r = turning_report();
  EXPECT_NEAR(vertical_rate_rads(r), 0.08f, 1e-6f) << "level: body z is down";
  // Rolled 90 deg right: body y points down, a body-y rate is a turn to starboard.
  r.q_ned = core::quat_from_euler_zyx_deg(core::Vec3f{90.0f, 0.0f, 0.0f});
  r.rate_rads = {0.0f, 0.2f, 0.3f};
  r.gyro_bias_rads = {0.0f, 0.05f, 0.0f};
  EXPECT_NEAR(vertical_rate_rads(r), 0.15f, 1e-6f);
  // Upside down: a body-z rate turns the other way round the vertical.
  r.q_ned = core::quat_from_euler_zyx_deg(core::Vec3f{180.0f, 0.0f, 0.0f});
  r.rate_rads = {0.0f, 0.0f, 0.1f};
  r.gyro_bias_rads = {};
  EXPECT_NEAR(vertical_rate_rads(r), -0.1f, 1e-6f);
}

TEST(MarineNmea, NmeaSendsXdrAndRotWhileTheAttitudeIsValidEachSwitchable) {
  const core::AttitudeReport r = turning_report();
  EncoderSettings marine;  // both off by default (cost, bytes); a marine display switches them on
  EXPECT_FALSE(marine.nmea_xdr);
  EXPECT_FALSE(marine.nmea_rot);
  marine.nmea_xdr = marine.nmea_rot = true;
  Collect c;
  make("nmea", marine)->encode(r, c);
  ASSERT_EQ(c.msgs.size(), 5u);  // HDM, HDG, PTNTHTM, XDR, ROT
  EXPECT_EQ(c.msgs[3], sentence("HCXDR,A,-5.7,D,PTCH,A,2.9,D,ROLL"));
  EXPECT_EQ(c.msgs[4], sentence("HCROT,275.0,A")) << "0.08 rad/s = 275.0 deg/min";
  for (const bool xdr : {false, true})
    for (const bool rot : {false, true}) {
      EncoderSettings s;
      s.nmea_xdr = xdr;
      s.nmea_rot = rot;
      Collect d;
      make("nmea", s)->encode(r, d);
      EXPECT_EQ(d.msgs.size(), 3u + (xdr ? 1u : 0u) + (rot ? 1u : 0u));
      bool saw_xdr = false, saw_rot = false;
      for (const std::string& m : d.msgs) {
        saw_xdr = saw_xdr || m.rfind("$HCXDR,", 0) == 0;
        saw_rot = saw_rot || m.rfind("$HCROT,", 0) == 0;
      }
      EXPECT_EQ(saw_xdr, xdr);
      EXPECT_EQ(saw_rot, rot);
    }
  // No heading yet (6-axis, or before the magnetometer): pitch, roll and the turn rate only.
  core::AttitudeReport nh = r;
  nh.est_flags = core::kFlagNoHeading;
  Collect e;
  make("nmea", marine)->encode(nh, e);
  ASSERT_EQ(e.msgs.size(), 2u);
  EXPECT_EQ(e.msgs[0].rfind("$HCXDR,", 0), 0u);
  EXPECT_EQ(e.msgs[1].rfind("$HCROT,", 0), 0u);
  // An invalid attitude: nothing.
  for (const std::uint32_t f :
       {core::kFlagInitialising | 0u, core::kFlagSensorFrozen | 0u, core::kFlagStall | 0u}) {
    core::AttitudeReport bad = r;
    bad.est_flags = f;
    Collect n;
    make("nmea", marine)->encode(bad, n);
    EXPECT_TRUE(n.msgs.empty()) << f;
  }
}

TEST(SignalkDelta, OneDeltaWithAttitudeHeadingAndRateOfTurnInSiUnits) {
  const core::AttitudeReport r = turning_report();
  Collect c;
  make("signalk")->encode(r, c);
  ASSERT_EQ(c.msgs.size(), 1u);
  const std::string expect =
      R"({"context":"vessels.self","updates":[{"source":{"label":"ahrs"},"values":[)"
      R"({"path":"navigation.attitude","value":{"roll":0.05000,"pitch":-0.10000,"yaw":)" +
      fixed5(r.rpy_rad[2]) + R"(}},{"path":"navigation.headingMagnetic","value":)" +
      fixed5(30.0f * (3.14159265358979f / 180.0f)) +
      R"(},{"path":"navigation.rateOfTurn","value":0.08000}]}]})" + "\n";
  EXPECT_EQ(c.msgs[0], expect);
  EXPECT_EQ(c.msgs[0].find("headingTrue"), std::string::npos) << "no declination: no true heading";
}

TEST(SignalkDelta, TheTrueHeadingOnlyWithADeclinationAndNoYawWithoutAHeading) {
  core::AttitudeReport r = turning_report();
  r.north = core::North::True;
  r.declination_deg = 10.0f;
  r.heading_deg = 40.0f;
  std::array<char, kSignalkMaxDelta> b{};
  const std::string d(b.data(), signalk_delta(b, r, "ahrs"));
  EXPECT_NE(d.find(R"({"path":"navigation.headingTrue","value":)" +
                   fixed5(40.0f * (3.14159265358979f / 180.0f)) + "}"),
            std::string::npos)
      << d;
  r.est_flags = core::kFlagNoHeading;
  const std::string n(b.data(), signalk_delta(b, r, "ahrs"));
  EXPECT_NE(n.find(R"("value":{"roll":0.05000,"pitch":-0.10000}})"), std::string::npos) << n;
  EXPECT_EQ(n.find("heading"), std::string::npos) << n;
  EXPECT_NE(n.find("navigation.rateOfTurn"), std::string::npos) << n;
  r.est_flags = core::kFlagInitialising;
  EXPECT_EQ(signalk_delta(b, r, "ahrs"), 0u);
  r.est_flags = 0;
  r.rpy_rad[0] = std::nanf("");
  EXPECT_EQ(signalk_delta(b, r, "ahrs"), 0u) << "a non-finite value: not sent";
}

TEST(SignalkDelta, TheLabelIsConfigurableAndEscaped) {
  EncoderSettings s;
  const std::string label = "mast \"IMU\"\\1";
  s.signalk_label = label;
  Collect c;
  make("signalk", s)->encode(turning_report(), c);
  ASSERT_EQ(c.msgs.size(), 1u);
  EXPECT_NE(c.msgs[0].find(R"("source":{"label":"mast \"IMU\"\\1"})"), std::string::npos) << c.msgs[0];
  // The longest label allowed, every byte escaped, still fits.
  const std::string worst(kSignalkMaxLabel, '\x01');
  s.signalk_label = worst;
  Collect w;
  make("signalk", s)->encode(turning_report(), w);
  ASSERT_EQ(w.msgs.size(), 1u);
  EXPECT_NE(w.msgs[0].find(R"("label":"\u0001\u0001)"), std::string::npos) << w.msgs[0];
}

TEST(MarineConfig, NmeaSwitchesAndTheSignalkLabelFromTheRunConfig) {
  RunConfig c;
  EXPECT_FALSE(c.nmea_xdr);
  EXPECT_FALSE(c.nmea_rot);
  EXPECT_EQ(c.signalk_label, "ahrs");
  ASSERT_EQ(load_config_string("[nmea]\nxdr = true\nrot = true\n[signalk]\nlabel = \"port compass\"\n",
                               "t.toml", c),
            "");
  EXPECT_TRUE(c.nmea_xdr);
  EXPECT_TRUE(c.nmea_rot);
  EXPECT_EQ(c.signalk_label, "port compass");
  RunConfig d;
  const std::string e =
      load_config_string("[signalk]\nlabel = \"" + std::string(65, 'x') + "\"\n", "t.toml", d);
  EXPECT_NE(e.find("t.toml:2"), std::string::npos) << e;
  EXPECT_NE(e.find("at most 64"), std::string::npos) << e;
  EXPECT_NE(load_config_string("[signalk]\nlabel = \"\"\n", "t.toml", d).find("non-empty"),
            std::string::npos);
  EXPECT_NE(load_config_string("[nmea]\nxdr = 1\n", "t.toml", d), "");
  Protocols p;
  EXPECT_EQ(parse_protocols("signalk,nmea", p), "");
  EXPECT_TRUE(p.has("signalk"));
}

TEST(MarineEncoders, NoHeapPerSlot) {
  const std::unique_ptr<Encoder> nmea = make("nmea");
  const std::unique_ptr<Encoder> sk = make("signalk");
  core::AttitudeReport r = turning_report();
  ahrs::test::CountBytes count;
  ahrs::test::HeapGuard g;
  for (int i = 0; i < 1000; ++i) {
    r.rpy_rad[0] = 0.001f * static_cast<float>(i);
    nmea->encode(r, count);
    sk->encode(r, count);
  }
  EXPECT_EQ(g.allocations(), 0u);
  EXPECT_GT(count.bytes, 1000u * 200u);
}
