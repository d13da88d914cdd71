// Configuration of `ahrs run`: a TOML file (toml++) plus command-line overrides (CLI11).
// Start-up only: parsing may allocate and reports errors as text; the loop never touches it.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/sample_conditioner.hpp"
#include "ahrs/firmware/run/encoder.hpp"

namespace ahrs::firmware::run {

enum class DeviceKind : std::uint8_t { SimSpi, SimI2c, I2c, Spi };
enum class DrdyKind : std::uint8_t { Auto, Gpio, Timer };
enum class AttitudeSource : std::uint8_t { Compensated, Raw };

struct DeviceSpec {
  DeviceKind kind = DeviceKind::SimSpi;
  std::string path = "synthetic";  // recording for sim-*, "synthetic", or the device node
  std::uint8_t i2c_address = 0x68;
  [[nodiscard]] bool simulated() const noexcept {
    return kind == DeviceKind::SimSpi || kind == DeviceKind::SimI2c;
  }
  [[nodiscard]] bool synthetic() const noexcept { return simulated() && path == "synthetic"; }
};

struct DrdySpec {
  DrdyKind kind = DrdyKind::Auto;
  std::string chip;            // gpio: chip name or path ("gpiochip0")
  unsigned line = 0;           // gpio: line offset
  bool falling = false;        // gpio: falling edge (active-low INT pin)
  double timer_rate_hz = 0.0;  // timer: rate
};

using core::Mat3f;

// Sensor errors of the simulated chip's synthetic motion (sim-*:synthetic; --sim-* options, see
// sim_device.hpp), what a calibration removes, applied in the sensor frame to the true values:
//   mag = soft_iron * mag_true + hard_iron;  acc = acc_scale .* acc_true + acc_offset;  gyr += gyro bias
struct SimSensorErrors {
  std::array<double, 3> hard_iron_uT{};
  // --sim-hard-iron-at START:END: the hard iron is present only for START <= t < END (source time
  // from the first sample, the rest included; a magnet attached to the board and removed again)
  bool hard_iron_scheduled = false;
  double hard_iron_on_s = 0.0, hard_iron_off_s = 0.0;
  std::array<double, 9> soft_iron{1, 0, 0, 0, 1, 0, 0, 0, 1};  // row-major
  std::array<double, 3> acc_offset_ms2{};
  std::array<double, 3> acc_scale{1, 1, 1};
  bool gyro_bias_given = false;           // false: the synthetic motion's own bias
  std::array<double, 3> gyro_bias_dps{};
  bool any = false;                       // one of them was given
  // The chip's die temperature and the gyro's zero-rate drift with it (any simulated device, the
  // recordings' too: the chip model adds them): --sim-temperature START[:END] [deg C], a linear ramp
  // over the run (--duration, else --synthetic-duration); --sim-gyro-tempco X,Y,Z [deg/s per deg C]
  // about 25 deg C (drivers::SimConfig::gyro_tempco_ref_degC).
  bool temperature_given = false;
  double temp_start_degC = 30.0, temp_end_degC = 30.0;
  std::array<double, 3> gyro_tempco_dps{};
};

// Where the live view listens (`--web ADDR:PORT`, [output] web).
struct ListenAddress {
  std::string host;        // a literal IPv4 or IPv6 address (localhost = 127.0.0.1)
  std::uint16_t port = 0;  // 0 = a free port chosen by the system
};

// The telemetry protocols of a run: names of encoder_registry() entries, in the order given.
struct Protocols {
  std::vector<std::string> names;
  [[nodiscard]] bool any() const noexcept { return !names.empty(); }
  [[nodiscard]] bool has(std::string_view name) const noexcept {
    for (const std::string& n : names)
      if (n == name) return true;
    return false;
  }
};

// Where one output's bytes go (--output PROTOCOLS@TRANSPORT, [[output]] to = "TRANSPORT"); see
// docs/outputs.md. Path: the single-output shorthand's --serial PATH (a tty/pty, a file, a FIFO or
// "-", chosen by what the path is).
enum class TransportKind : std::uint8_t { Udp, UdpIn, TcpIn, Tcp, Serial, File, Stdout, Path };
struct TransportSpec {
  TransportKind kind = TransportKind::Stdout;
  std::string host;        // udp, udpin, tcpin, tcp: a numeric address (localhost = 127.0.0.1)
  std::uint16_t port = 0;  // udp, tcp: 1..65535; udpin, tcpin: 0..65535 (0 = a free port)
  std::string path;        // serial, file, path
  int baud = 115200;       // serial (serial:PATH:BAUD), path (--baud)
  [[nodiscard]] bool network() const noexcept {
    return kind == TransportKind::Udp || kind == TransportKind::UdpIn || kind == TransportKind::TcpIn ||
           kind == TransportKind::Tcp;
  }
};
[[nodiscard]] std::string_view to_string(TransportKind k) noexcept;

// One output: a protocol set on a transport at its own rate.
struct OutputSpec {
  std::vector<std::string> protocols;  // encoder_registry() names, in the order given
  TransportSpec to{};
  std::string to_text;   // the transport as written ("udp:127.0.0.1:14550")
  double rate_hz = 0.0;  // 0 = the run's output rate (--output-rate, rate_hz)
  std::string origin;    // "--output" or "FILE:LINE:COLUMN [[output]]", for messages
};

// The allowed range of a numeric setting: one table for the config file and the command line.
struct Range {
  double lo;
  double hi;
  bool lo_open = false;  // (lo, hi] instead of [lo, hi]
};
namespace ranges {
inline constexpr Range kSampleRateHz{4.0, 1000.0};
inline constexpr Range kOutputRateHz{0.0, 1000.0, true};
inline constexpr Range kHeartbeatHz{0.0, 10.0, true};
inline constexpr Range kDurationS{0.0, 1e9};
inline constexpr Range kSyntheticDurationS{0.0, 86400.0, true};
inline constexpr Range kSyntheticRestS{0.0, 86400.0};
inline constexpr Range kMavlinkId{1.0, 255.0};
inline constexpr Range kSchedFifo{0.0, 99.0};
inline constexpr Range kCpu{-1.0, 1023.0};
inline constexpr Range kBackoffMinS{0.001, 60.0};
inline constexpr Range kBackoffMaxS{0.001, 600.0};
inline constexpr Range kDeclinationDeg{-180.0, 180.0};
// SPI clock of the sensor-register reads: the PS allows 20 MHz at most (§7.5); PX4 and ArduPilot
// read at 10-11 MHz. Configuration writes and reads stay at 1 MHz.
inline constexpr Range kSpiReadHz{1e6, 20e6};
inline constexpr Range kSimSpiMaxHz{0.0, 1e9};
inline constexpr Range kSimAkResetMs{0.0, 10000.0};
}  // namespace ranges
// "" when v is finite and inside r, otherwise "<v> is out of range [lo, hi]".
[[nodiscard]] std::string check_range(double v, const Range& r);
// "" when `deg` is a usable magnetic declination (finite, in [-180, 180]), otherwise the error
// saying what is expected (degrees, east positive, west negative).
[[nodiscard]] std::string check_declination(double deg);
// "" when `label` can be a SignalK source.label ([signalk] label): 1..kSignalkMaxLabel bytes of
// valid UTF-8; otherwise what is wrong.
[[nodiscard]] std::string check_signalk_label(std::string_view label);
// "" when the chip runs at `hz`: 1000/(1+N) Hz for N = SMPLRT_DIV 0..255, within a relative 1e-5
// (so the nearest rate as printed, e.g. 16.6667, is accepted); otherwise the error naming the nearest.
[[nodiscard]] std::string check_chip_rate(double hz);
// The synthetic motion modes (sim-*:synthetic): the moving default, a rest, a boat (yaw turns with
// heel and pitch), the six- and twelve-pose sequences of an accelerometer calibration. "" or what was expected.
inline constexpr const char* kSyntheticMotions[] = {"default", "rest", "boat", "poses", "poses12"};
[[nodiscard]] std::string check_synthetic_motion(const std::string& name);

struct RunConfig {
  // [device]
  DeviceSpec device{};
  DrdySpec drdy{};
  double sample_rate_hz = 200.0;      // chip output data rate requested from the driver
  int gyro_range_dps = 2000;          // 250 | 500 | 1000 | 2000
  int accel_range_g = 16;             // 2 | 4 | 8 | 16
  int dlpf_hz = 92;                   // chip DLPF bandwidth (gyro)
  double synthetic_duration_s = 20.0; // length of the synthetic motion (sim-*:synthetic)
  double synthetic_rest_s = 0.0;      // the synthetic sensor rests this long before it moves
  std::uint64_t synthetic_seed = 1;
  std::string synthetic_motion = "default";  // kSyntheticMotions: default | rest | boat | poses | poses12
  // [device] spi_read_hz (--spi-read-hz): SPI clock of the sensor reads (spi: and sim-spi: devices)
  std::uint32_t spi_read_hz = 10'000'000;
  // [device] calibration: the calibration file (firmware/io/calibration_file.hpp) whose corrections
  // the conditioner applies ("" = none; a file without sections = the identity). `calibration`
  // holds them once load_run_calibration (pipeline.hpp) has read the file.
  std::string calibration_file;
  core::Calibration calibration{};
  double calibration_field_uT = 0.0;  // the file's [mag] field_uT (0: none)
  // [calibration] learn_mag = true / --learn-calibration FILE: the magnetometer calibration is
  // learned while running (core::MagLearner) and an accepted fit saved to learn_file at the end
  // (io::save_calibration_file: atomic, the previous file kept as FILE.bak). learn_file "" with
  // learn_mag: the [device] calibration file.
  bool learn_mag = false;
  std::string learn_file;
  // [output]
  Protocols protocols{{"text"}};
  std::string serial = "-";
  // [[output]] tables / --output: when any is listed these are the outputs and protocol/serial
  // (the single-output shorthand) are not used.
  std::vector<OutputSpec> outputs;
  int baud = 115200;
  double output_rate_hz = 50.0;   // decimated from the loop rate
  bool output_rate_given = false; // set in the file or on the command line: above the sample rate is an
                                  // error; the default 50 Hz becomes the sample rate when that is lower
  AttitudeSource attitude = AttitudeSource::Compensated;
  std::optional<ListenAddress> web;  // [output] web = "ADDR:PORT": the live view (off when unset)
  std::string web_root;              // [output] web_root: the page's folder ("" = found at run time)
  // [heading] declination_deg (--declination): magnetic declination, east positive (true heading =
  // magnetic heading + declination). Unset: the streams are relative to magnetic north.
  core::Declination declination{};
  // [mavlink]
  int mavlink_sysid = 1;
  int mavlink_compid = 200;       // MAV_COMP_ID_IMU
  double heartbeat_hz = 1.0;
  bool mavlink_highres_imu = true;
  // [nmea] xdr, rot: $HCXDR (pitch, roll) and $HCROT (rate of turn) in the nmea protocol
  bool nmea_xdr = false;  // off by default (marine displays: switch on)
  bool nmea_rot = false;
  // [signalk] label: the deltas' source.label (check_signalk_label)
  std::string signalk_label = "ahrs";
  // [mount]  v_body(FRD) = mount * v_sensor
  Mat3f mount{{{1.0f, 0.0f, 0.0f}, {0.0f, -1.0f, 0.0f}, {0.0f, 0.0f, -1.0f}}};
  // [estimator]  (base: the built-in tuned parameters of the tools, or `params` = FILE)
  core::EstimatorParams estimator{};
  std::string params_file;
  bool mag_hold = true;  // [estimator] mag_hold: the last valid magnetometer value on every sample
  // [estimator] bias_learning = false / --no-bias-learning: core::disable_gyro_bias_learning (the
  // calibration file's gyro bias is then the only correction).
  bool bias_learning = true;
  // [realtime]
  int sched_fifo_priority = 0;  // 0 = off, 1..99
  bool mlockall = false;
  int cpu = -1;                 // -1 = no affinity
  // [run]
  double duration_s = 0.0;      // 0 = until the source ends or a signal
  bool realtime = false;        // simulated devices: pace by timestamps
  std::string record;           // replay CSV of the samples
  std::string estimates;        // estimate CSV
  bool stop_on_record_error = false;  // [recording] on_error = "stop": a lost row ends the run
  double reopen_backoff_min_s = 0.1;
  double reopen_backoff_max_s = 2.0;
  // test / measurement hooks (command line only)
  bool latency_report = false;
  bool count_allocations = false;
  std::string inject;           // data-ready fault injection spec (simulated devices)
  SimSensorErrors sim_errors{};  // --sim-hard-iron etc. (sim-*:synthetic only)
  // The simulated chip's board behaviours (command line only; docs/driver.md):
  std::uint32_t sim_spi_max_hz = 0;  // --sim-spi-max-hz: trace limit of the SPI read clock (0 = none)
  double sim_ak_reset_ms = 0.0;      // --sim-ak-reset-ms: AK8963 soft-reset / power-up time
  int sim_who_am_i = -1;             // --sim-who-am-i: the chip's WHO_AM_I (-1 = 0x71, an MPU-9250)
  bool quiet = false;
};

// Parses "sim-spi:FILE", "sim-i2c:synthetic", "i2c:/dev/i2c-1:0x68", "spi:/dev/spidev0.0".
// Returns an error message, or empty on success.
std::string parse_device(const std::string& text, DeviceSpec& out);
// Parses "gpio:CHIP:LINE[:falling|:rising]" or "timer:RATE_HZ" (or "auto").
std::string parse_drdy(const std::string& text, DrdySpec& out);
// Parses "ADDR:PORT": ADDR an IPv4 address, [IPv6 address] or localhost; PORT 0..65535.
std::string parse_listen_address(const std::string& text, ListenAddress& out);
// Parses "mavlink,nmea,text" (any non-empty subset of encoder_registry(), or "none").
std::string parse_protocols(const std::string& text, Protocols& out);
// Parses a transport: udp:HOST:PORT, udpin:ADDR:PORT, tcpin:ADDR:PORT, tcp:HOST:PORT,
// serial:PATH[:BAUD], file:PATH or - (stdout). HOST/ADDR an IPv4 address, [IPv6 address] or
// localhost. The error says which part is wrong and what is expected.
std::string parse_transport(const std::string& text, TransportSpec& out);
// Parses --output's "PROTOCOLS[/RATE_HZ]@TRANSPORT", e.g. "mavlink@udp:127.0.0.1:14550",
// "nmea/10@tcpin:127.0.0.1:10110" (out.origin is left to the caller).
std::string parse_output(const std::string& text, OutputSpec& out);
// The outputs of a run: cfg.outputs, or (none listed) the single-output shorthand from
// protocol/serial/baud (nothing when the protocol is none). Rates resolved (0 -> output_rate_hz).
[[nodiscard]] std::vector<OutputSpec> effective_outputs(const RunConfig& cfg);

// Loads `path` into `cfg` (only the keys present change). Errors name "path:line:column",
// the key, the value and the allowed range. Returns the error text, empty on success.
std::string load_config_file(const std::string& path, RunConfig& cfg);
// Same for a TOML document held in memory (`source_name` is used in messages).
std::string load_config_string(const std::string& toml_text, const std::string& source_name,
                               RunConfig& cfg);

// Cross-field checks after file + overrides (e.g. output rate <= sample rate). Empty if fine.
std::string validate(const RunConfig& cfg);

}  // namespace ahrs::firmware::run
