// libahrs-core: the estimators of `ahrs` (robust, ekf, ekf+comp) as a library.
//
//   #include <ahrs/ahrs_core.hpp>
//   ahrs::lib::Estimator est;
//   std::string error;
//   if (!est.configure("robust", error)) { ... }          // the built-in (shipped) parameters
//   est.update(0.005f, gyr_rads, acc_ms2, &mag_uT);       // or nullptr: 6-axis, no heading
//   ahrs::lib::Quatf q = est.quaternion();                // body -> ENU, {w, x, y, z}
//
// Frames and units: the sensor (= body, after the optional mount) frame; gyro [rad/s], specific
// force [m/s^2], magnetic field [uT] (any consistent unit works for the field: only its direction
// and relative size are used). The quaternion turns body vectors into the ENU earth frame (x east,
// y north, z up), Hamilton, scalar first, unit, w >= 0.
//
// Estimator holds everything in place (no heap): configure() and the file readers allocate while
// they parse; update() never allocates, never throws, and works in float, as on the board.
// The sample path is the one of `ahrs replay`: SampleConditioner (calibration, mount, dt from the
// timestamps, magnetometer hold) -> the estimator's step. Same inputs, same numbers, bit for bit.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "ahrs/core/estimator.hpp"  // EstimatorParams, Output, the OutputFlag bits

#define AHRS_CORE_API __attribute__((visibility("default")))

namespace ahrs::lib {

using Vec3f = core::Vec3f;
using Quatf = core::Quatf;
using Mat3f = std::array<std::array<float, 3>, 3>;  // row-major
using Params = core::EstimatorParams;               // every parameter, with its unit (estimator.hpp)
using Output = core::Output;                        // everything one step produced

// The library's version ("0.1.0": the project version; the SONAME is libahrs-core.so.1).
AHRS_CORE_API const char* version() noexcept;
// The estimator names: "ekf|ekf+comp|robust".
AHRS_CORE_API std::string_view estimator_names() noexcept;
// The name of the built-in default estimator ("robust").
AHRS_CORE_API std::string_view default_estimator() noexcept;

// The built-in parameters (firmware/tools/default_params.toml, the set `ahrs` ships) for
// estimator `name` ("" = default_estimator()). False with a message for an unknown name.
AHRS_CORE_API bool default_params(std::string_view name, Params& out, std::string& error);
// Reads a params TOML (as written by `ahrs tune`; the reader `ahrs --params` uses) on top of
// `params`: keys absent from the file keep their value. False with "file:line:column: ...".
AHRS_CORE_API bool load_params(const std::string& path, Params& params, std::string& error);
// The same ranges `ahrs` enforces; false with the offending parameter in `error`.
AHRS_CORE_API bool check_params(const Params& params, std::string& error);

// What happens to a sample before the estimator (identity by default, as `ahrs replay`).
struct Conditioning {
  Mat3f mount{{{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}};  // v_body = mount * v_sensor
  // Sensor-frame corrections: gyr - gyro_bias; acc_matrix (acc - acc_offset); mag_matrix (mag - mag_offset).
  Vec3f gyro_bias_rads{};
  Vec3f acc_offset_ms2{};
  Mat3f acc_matrix{{{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}};
  Vec3f mag_offset_uT{};
  Mat3f mag_matrix{{{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}};
  // true: a magnetometer value marked MagInput::Held is fed again (zero-order hold); false: only
  // fresh values update the estimator (the replay default unless the recording says mag_hold).
  bool mag_hold = false;
};
// Reads a calibration file (written by `ahrs calibrate`) into the corrections of `c` (the mount
// and mag_hold are kept). False with "file:line:column: ...".
AHRS_CORE_API bool load_calibration(const std::string& path, Conditioning& c, std::string& error);

// The magnetometer value of a sample.
enum class MagInput : std::uint8_t {
  Fresh = 0,    // a new measurement
  Held = 1,     // the previous measurement repeated (used only with Conditioning::mag_hold)
  Invalid = 2,  // no usable value
};

// The health of the last step (decoded from Output::flags; see estimator.hpp for every bit).
struct Health {
  std::uint32_t flags = 0;
  bool attitude_valid = false;  // the quaternion may be used (not initialising, frozen, stalled)
  bool heading_valid = false;   // ... and the heading too (a magnetometer initialised it)
  bool initialising = true;     // still collecting the start-up window
  bool rest = false;            // robust: the rest detector says the sensor is still
  bool acc_rejected = false;    // the accelerometer was not used (|f| ~ 0, out of range, saturated)
  bool mag_rejected = false;    // the magnetometer sample was unusable (zero, parallel to f, ...)
  bool mag_disturbed = false;   // robust: the field is outside the learned norm/dip: not used
  bool mag_stale = false;       // no fresh magnetometer sample in this step (or 6-axis)
  bool gyro_invalid = false;    // the gyro was not usable (non-finite, saturated)
  float mag_age_s = 0.0f;       // robust: time since the last accepted magnetometer update [s]
};
AHRS_CORE_API Health health_of(std::uint32_t flags, float mag_age_s = 0.0f) noexcept;

// What update() did with a sample.
enum class Status : std::uint8_t {
  Ok = 0,             // stepped: the accessors show this sample's estimate
  Duplicate = 1,      // same timestamp (within 1 ns) as the previous one: not stepped
  Backwards = 2,      // earlier timestamp than the previous one: not stepped
  NotConfigured = 3,  // configure() has not succeeded
};

class AHRS_CORE_API Estimator {
 public:
  static constexpr std::size_t kImplBytes = 3072;  // in place (checked at compile time)

  Estimator() noexcept;  // not configured: update() returns Status::NotConfigured
  ~Estimator();
  Estimator(const Estimator&) = delete;
  Estimator& operator=(const Estimator&) = delete;

  // By name with the built-in parameters; by name on top of which a params TOML is read (name ""
  // = the file's `estimator`, else the built-in default); or from a parameter struct. Each checks
  // the parameters, keeps the Conditioning and resets the state. False with `error` set (the
  // estimator is then not configured).
  bool configure(std::string_view name, std::string& error);
  bool configure(std::string_view name, const std::string& params_path, std::string& error);
  bool configure(const Params& params, std::string& error);
  // The sample conditioner in front (mount, calibration, magnetometer hold); resets the state.
  bool set_conditioning(const Conditioning& c, std::string& error);
  // Back to the state after configure() (the next sample is a first sample).
  void reset() noexcept;

  // One sample dt_s after the previous one (ignored on the first). mag == nullptr: 6-axis (robust
  // runs without a heading; ekf and ekf+comp initialise by TRIAD, which needs the field: they stay
  // initialising).
  Status update(float dt_s, const Vec3f& gyr_rads, const Vec3f& acc_ms2,
                const Vec3f* mag_uT = nullptr) noexcept;
  // One sample at time t_s (dt from the timestamps in whole nanoseconds, as `ahrs replay` does).
  Status update_at(double t_s, const Vec3f& gyr_rads, const Vec3f& acc_ms2, const Vec3f* mag_uT = nullptr,
                   MagInput mag_state = MagInput::Fresh) noexcept;

  [[nodiscard]] bool configured() const noexcept;
  [[nodiscard]] const Params& params() const noexcept;  // what configure() set
  [[nodiscard]] const Conditioning& conditioning() const noexcept;
  [[nodiscard]] const Output& output() const noexcept;                    // the last step's output, all of it
  [[nodiscard]] Quatf quaternion() const noexcept { return output().q; }  // body -> ENU {w, x, y, z}
  // ZYX roll, pitch, yaw [deg] in the navigation frame of params().ekf.frame (ENU by default);
  // for ekf+comp the compensated angles are output().euler_comp_deg.
  [[nodiscard]] Vec3f euler_deg() const noexcept { return output().euler_deg; }
  [[nodiscard]] Vec3f gyro_bias_rads() const noexcept { return output().gyro_bias_rads; }
  [[nodiscard]] std::uint32_t flags() const noexcept { return output().flags; }
  [[nodiscard]] Health health() const noexcept { return health_of(output().flags, output().mag_age_s); }

 private:
  alignas(64) unsigned char impl_[kImplBytes];
};

// A whole run: n samples at t_s[i] (seconds), gyr/acc/mag as n x 3 row-major floats (mag nullptr:
// 6-axis; mag_state nullptr: finite = Fresh, otherwise Invalid). Writes n x 4 quaternions and n
// flags (euler_deg: n x 3, optional). `est` is reset first. False with "row K: ..." in `error` at a
// duplicate or backwards timestamp (the outputs before it are written). No allocation but that
// message.
AHRS_CORE_API bool run(Estimator& est, std::size_t n, const double* t_s, const float* gyr, const float* acc,
                       const float* mag, const std::uint8_t* mag_state, float* quat, std::uint32_t* flags,
                       float* euler_deg, std::string& error) noexcept;

// A replay CSV (plain or gzip; REPLAY_FORMAT.md), as `ahrs replay` reads it, columns in the file's
// units: t [s], gyro [rad/s], specific force [m/s^2], field [uT], reference quaternion (NaN where
// none), moving (-1: no column), the magnetometer state of each row and the recording's mag_hold.
struct Recording {
  std::string path;
  std::vector<std::pair<std::string, std::string>> metadata;  // `# key: value`, in file order
  double rate_hz = 0.0;
  bool mag_hold = false;
  std::vector<double> t_s;
  std::vector<Vec3f> gyr_rads, acc_ms2, mag_uT;
  std::vector<Quatf> ref_q;
  std::vector<std::int8_t> moving;
  std::vector<std::uint8_t> mag_state;  // MagInput values
  std::vector<std::string> warnings;
};
AHRS_CORE_API bool read_recording(const std::string& path, Recording& out, std::string& error);

// BROAD's error metric of an estimate against a reference (both body -> ENU), RMSE in degrees over
// the samples with moving = 1 and a finite reference, as `ahrs replay` prints it.
struct BroadRmse {
  double total_deg = 0.0, heading_deg = 0.0, inclination_deg = 0.0;
  std::size_t n = 0;
};
AHRS_CORE_API BroadRmse broad_rmse(std::size_t n, const float* quat, const float* ref_q,
                                   const std::int8_t* moving) noexcept;

}  // namespace ahrs::lib
