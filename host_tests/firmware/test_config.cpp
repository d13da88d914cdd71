// Config file + device/drdy/protocol specs: values, errors with file:line:column and ranges.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "ahrs/firmware/io/toml_precheck.hpp"
#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/pipeline.hpp"
#include "test_support.hpp"

using namespace ahrs::firmware::run;

TEST(Config, ShippedDefaultConfigParses) {
  RunConfig c;
  const std::string path = ahrs::test::source_dir() + "/firmware/packaging/ahrs.toml";
  const std::string err = load_config_file(path, c);
  EXPECT_EQ(err, "");
  EXPECT_EQ(validate(c), "");
  EXPECT_EQ(c.device.kind, DeviceKind::Spi);
  // [[output]] tables since issue 21: MAVLink on the UART (the network outputs are commented out).
  ASSERT_EQ(c.outputs.size(), 1u);
  EXPECT_EQ(c.outputs[0].protocols, std::vector<std::string>{"mavlink"});
  EXPECT_EQ(c.outputs[0].to.kind, TransportKind::Serial);
  EXPECT_EQ(c.outputs[0].to.path, "/dev/ttyAMA0");
  EXPECT_EQ(effective_outputs(c).front().rate_hz, 50.0);
  EXPECT_FALSE(c.declination.known) << "the packaged config sets no declination (magnetic north)";
}

// The packaged config's commented-out network outputs, uncommented, parse: a MAVLink UDP output and
// an NMEA TCP server, both bound to localhost.
TEST(Config, ShippedConfigsCommentedNetworkOutputsParseWhenUncommented) {
  std::string text, err;
  ASSERT_TRUE(ahrs::firmware::io::read_text_file(ahrs::test::source_dir() + "/firmware/packaging/ahrs.toml",
                                                 text, err))
      << err;
  std::string uncommented;
  std::size_t from = 0, n = 0;
  for (std::size_t eol; (eol = text.find('\n', from)) != std::string::npos; from = eol + 1) {
    std::string line = text.substr(from, eol - from);
    for (const char* key : {"# [[output]]", "# protocols = ", "# to = ", "# rate_hz = "})
      if (line.rfind(key, 0) == 0) {
        line = line.substr(2);
        ++n;
      }
    uncommented += line + "\n";
  }
  EXPECT_EQ(n, 7u) << "two commented [[output]] tables";
  RunConfig c;
  ASSERT_EQ(load_config_string(uncommented, "ahrs.toml", c), "");
  ASSERT_EQ(c.outputs.size(), 3u);
  EXPECT_EQ(c.outputs[1].to.kind, TransportKind::Udp);
  EXPECT_EQ(c.outputs[1].to.host, "127.0.0.1");
  EXPECT_EQ(c.outputs[1].protocols, std::vector<std::string>{"mavlink"});
  EXPECT_EQ(c.outputs[2].to.kind, TransportKind::TcpIn);
  EXPECT_EQ(c.outputs[2].to.host, "127.0.0.1");
  EXPECT_EQ(c.outputs[2].protocols, std::vector<std::string>{"nmea"});
  EXPECT_EQ(validate(c), "");
}

// [device] calibration: the packaged calibration.toml beside it (relative to the config file),
// which holds no section: the identity, said in the note.
TEST(Config, ShippedConfigNamesTheShippedCalibrationWhichIsTheIdentity) {
  RunConfig c;
  ASSERT_EQ(load_config_file(ahrs::test::source_dir() + "/firmware/packaging/ahrs.toml", c), "");
  EXPECT_EQ(c.calibration_file, ahrs::test::source_dir() + "/firmware/packaging/calibration.toml");
  std::string note;
  c.calibration.mag_offset_uT = {1.0f, 2.0f, 3.0f};
  EXPECT_EQ(load_run_calibration(c, note), "");
  EXPECT_NE(note.find("no [gyro], [accel] or [mag] section yet: the identity"), std::string::npos) << note;
  EXPECT_EQ(c.calibration.mag_offset_uT[0], 0.0f);
}

TEST(Config, ValuesAreApplied) {
  RunConfig c;
  const std::string err = load_config_string(R"(
[device]
device = "sim-i2c:synthetic"
drdy = "timer:500"
sample_rate_hz = 500
[output]
protocol = "mavlink,nmea"
rate_hz = 25.5
attitude = "raw"
[mavlink]
sysid = 7
compid = 201
[mount]
matrix = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]
[estimator]
kind = "ekf"
kp = [0.1, 0.2, 0.3]
[realtime]
sched_fifo_priority = 50
)",
                                             "t.toml", c);
  ASSERT_EQ(err, "");
  EXPECT_EQ(c.device.kind, DeviceKind::SimI2c);
  EXPECT_TRUE(c.device.synthetic());
  EXPECT_EQ(c.drdy.kind, DrdyKind::Timer);
  EXPECT_DOUBLE_EQ(c.drdy.timer_rate_hz, 500.0);
  EXPECT_TRUE(c.protocols.has("mavlink") && c.protocols.has("nmea") && !c.protocols.has("text"));
  EXPECT_DOUBLE_EQ(c.output_rate_hz, 25.5);
  EXPECT_EQ(c.attitude, AttitudeSource::Raw);
  EXPECT_EQ(c.mavlink_sysid, 7);
  EXPECT_EQ(c.mount[0][1], 1.0f);
  EXPECT_EQ(c.estimator.kind, ahrs::core::EstimatorKind::Ekf);
  EXPECT_FLOAT_EQ(c.estimator.comp.kp[2], 0.3f);
  EXPECT_EQ(c.sched_fifo_priority, 50);
}

TEST(Config, UnknownKeyNamesFileLineColumn) {
  RunConfig c;
  const std::string err = load_config_string("[output]\nrate_hz = 10\n  speling = 3\n", "x.toml", c);
  EXPECT_NE(err.find("x.toml:3:3"), std::string::npos) << err;
  EXPECT_NE(err.find("unknown key 'output.speling'"), std::string::npos) << err;
  EXPECT_DOUBLE_EQ(c.output_rate_hz, 50.0) << "a failed load changes nothing";
}

TEST(Config, UnknownSection) {
  RunConfig c;
  const std::string err = load_config_string("\n[outptu]\nrate_hz = 10\n", "x.toml", c);
  EXPECT_NE(err.find("x.toml:2:"), std::string::npos) << err;
  EXPECT_NE(err.find("unknown section [outptu]"), std::string::npos) << err;
}

TEST(Config, OutOfRangeShowsAllowedRange) {
  RunConfig c;
  std::string err = load_config_string("[mavlink]\nsysid = 0\n", "r.toml", c);
  EXPECT_NE(err.find("r.toml:2:9"), std::string::npos) << err;
  EXPECT_NE(err.find("mavlink.sysid: 0 is out of range [1, 255]"), std::string::npos) << err;
  err = load_config_string("[device]\ngyro_range_dps = 300\n", "r.toml", c);
  EXPECT_NE(err.find("300 is not one of {250, 500, 1000, 2000}"), std::string::npos) << err;
  err = load_config_string("[output]\nrate_hz = -1.0\n", "r.toml", c);
  EXPECT_NE(err.find("-1 is out of range (0, 1000]"), std::string::npos) << err;
  err = load_config_string("[output]\nattitude = \"cooked\"\n", "r.toml", c);
  EXPECT_NE(err.find("\"cooked\" is not one of \"compensated\", \"raw\""), std::string::npos) << err;
  err = load_config_string("[realtime]\nmlockall = 1\n", "r.toml", c);
  EXPECT_NE(err.find("expected true or false"), std::string::npos) << err;
  err = load_config_string("[mount]\nmatrix = [[1,0,0],[0,1,0],[0,0,-1]]\n", "r.toml", c);
  EXPECT_NE(err.find("reflection"), std::string::npos) << err;
  err = load_config_string("[mount]\nmatrix = [[1,0,0],[0.5,1,0],[0,0,1]]\n", "r.toml", c);
  EXPECT_NE(err.find("not a rotation"), std::string::npos) << err;
}

// A rate in [4, 1000] the chip cannot run (not 1000/(1+N)) is a configuration error with its location.
TEST(Config, SampleRateNotAChipRateHasLocation) {
  RunConfig c;
  std::string err = load_config_string("[device]\nsample_rate_hz = 300\n", "q.toml", c);
  EXPECT_NE(err.find("q.toml:2:18: device.sample_rate_hz: 300 Hz is not 1000/(1+N) Hz"), std::string::npos)
      << err;
  EXPECT_NE(err.find("nearest: 333.333 Hz with SMPLRT_DIV 2"), std::string::npos) << err;
  EXPECT_DOUBLE_EQ(c.sample_rate_hz, 200.0);
  for (const char* ok : {"4", "10", "16.6667", "1000"}) {
    RunConfig d;
    EXPECT_EQ(load_config_string(std::string("[device]\nsample_rate_hz = ") + ok + "\n", "q.toml", d), "")
        << ok;
  }
  EXPECT_EQ(check_chip_rate(1000.0 / 60.0), "");
  EXPECT_EQ(check_chip_rate(16.6667), "") << "the nearest rate as printed is accepted";
  EXPECT_NE(check_chip_rate(16.7), "");
  EXPECT_NE(check_chip_rate(3.9), "");
}

// [heading] declination_deg: east positive, finite, within +-180; an error names file:line:column.
TEST(Config, Declination) {
  RunConfig c;
  EXPECT_FALSE(c.declination.known) << "default: no declination (magnetic north)";
  ASSERT_EQ(load_config_string("[heading]\ndeclination_deg = 12.5\n", "h.toml", c), "");
  EXPECT_TRUE(c.declination.known);
  EXPECT_DOUBLE_EQ(c.declination.deg, 12.5);
  ASSERT_EQ(load_config_string("[heading]\ndeclination_deg = -7\n", "h.toml", c), "") << "an integer";
  EXPECT_DOUBLE_EQ(c.declination.deg, -7.0);
  for (const char* bad : {"nan", "inf", "-inf", "180.5", "-200", "1e300"}) {
    RunConfig d;
    const std::string err =
        load_config_string(std::string("[heading]\ndeclination_deg = ") + bad + "\n", "h.toml", d);
    EXPECT_EQ(err.rfind("h.toml:2:19: heading.declination_deg: ", 0), 0u) << err;
    EXPECT_NE(err.find("expected a finite number of degrees in [-180, 180], east positive, west negative"),
              std::string::npos)
        << err;
    EXPECT_FALSE(d.declination.known) << bad;
  }
  std::string err = load_config_string("[heading]\ndeclination_deg = \"12.5E\"\n", "h.toml", c);
  EXPECT_EQ(err,
            "h.toml:2:19: heading.declination_deg: expected a number of degrees (east positive, west "
            "negative), e.g. 12.5 or -3.2")
      << err;
  err = load_config_string("[heading]\ndeclinaton_deg = 1\n", "h.toml", c);
  EXPECT_NE(err.find("h.toml:2:1: unknown key 'heading.declinaton_deg'"), std::string::npos) << err;
  EXPECT_EQ(check_declination(180.0), "");
  EXPECT_EQ(check_declination(-180.0), "");
  EXPECT_EQ(check_declination(0.0), "");
  EXPECT_NE(check_declination(std::nan("")), "");
}

TEST(Config, SyntaxErrorHasLocation) {
  RunConfig c;
  const std::string err = load_config_string("[output]\nrate_hz = = 3\n", "s.toml", c);
  EXPECT_EQ(err.rfind("s.toml:2:", 0), 0u) << err;
}

TEST(Config, MissingFile) {
  RunConfig c;
  const std::string err = load_config_file("/nonexistent/ahrs.toml", c);
  EXPECT_NE(err.find("/nonexistent/ahrs.toml"), std::string::npos);
  EXPECT_NE(err.find("No such file"), std::string::npos) << err;
}

TEST(DeviceSpec, Forms) {
  DeviceSpec d;
  EXPECT_EQ(parse_device("sim-spi:synthetic", d), "");
  EXPECT_TRUE(d.synthetic());
  EXPECT_EQ(parse_device("sim-i2c:/data/rec.csv.gz", d), "");
  EXPECT_EQ(d.kind, DeviceKind::SimI2c);
  EXPECT_EQ(d.path, "/data/rec.csv.gz");
  EXPECT_EQ(parse_device("i2c:/dev/i2c-1:0x69", d), "");
  EXPECT_EQ(d.kind, DeviceKind::I2c);
  EXPECT_EQ(d.path, "/dev/i2c-1");
  EXPECT_EQ(d.i2c_address, 0x69);
  EXPECT_EQ(parse_device("spi:/dev/spidev0.0", d), "");
  EXPECT_EQ(d.kind, DeviceKind::Spi);
  EXPECT_NE(parse_device("i2c:/dev/i2c-1", d), "");
  EXPECT_NE(parse_device("i2c:/dev/i2c-1:0x80", d), "");
  EXPECT_NE(parse_device("usb:/dev/x", d), "");
  EXPECT_NE(parse_device("sim-spi:", d), "");
}

TEST(DrdySpec, Forms) {
  DrdySpec d;
  EXPECT_EQ(parse_drdy("gpio:gpiochip0:17:falling", d), "");
  EXPECT_EQ(d.kind, DrdyKind::Gpio);
  EXPECT_EQ(d.chip, "gpiochip0");
  EXPECT_EQ(d.line, 17u);
  EXPECT_TRUE(d.falling);
  EXPECT_EQ(parse_drdy("gpio:gpiochip0:4", d), "");
  EXPECT_FALSE(d.falling);
  EXPECT_EQ(parse_drdy("timer:1000", d), "");
  EXPECT_DOUBLE_EQ(d.timer_rate_hz, 1000.0);
  EXPECT_NE(parse_drdy("timer:0", d), "");
  EXPECT_NE(parse_drdy("timer:1k", d), "");
  EXPECT_NE(parse_drdy("gpio:gpiochip0:x", d), "");
  EXPECT_NE(parse_drdy("gpio:gpiochip0:4:both", d), "");
}

TEST(Protocols, Combinations) {
  Protocols p;
  EXPECT_EQ(parse_protocols("mavlink,nmea", p), "");
  EXPECT_TRUE(p.has("mavlink") && p.has("nmea") && !p.has("text"));
  EXPECT_EQ(parse_protocols("text", p), "");
  EXPECT_TRUE(!p.has("mavlink") && !p.has("nmea") && p.has("text"));
  EXPECT_NE(parse_protocols("mavlink,json", p), "");
  EXPECT_NE(parse_protocols("", p), "");
}
