// ahrs::core::AttitudeReport: what every output (telemetry encoders, recorders, the web view,
// observers) reads about one sample. Built by make_attitude_report() and nowhere else: no encoder
// recomputes a frame.
//
// Frames: "body" is the frame the estimator ran in, i.e. the vehicle frame after the mount rotation
// (SampleConditioner; x forward, y right, z down with the default mount). ENU and NED are the
// earth frames. The estimator's own frame is relative to magnetic north (the magnetometer defines
// the heading); the report's quaternions, Euler angles and heading_deg are relative to `north`:
// true north when a declination is configured (ReportConfig), magnetic north otherwise.
// heading_mag_deg is always the magnetic heading.
#pragma once

#include <cstdint>
#include <string_view>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/sample_conditioner.hpp"

namespace ahrs::core {

// Which north the report's earth frames (ENU, NED, the yaw and the heading) point to.
enum class North : std::uint8_t { Magnetic, True };

struct AttitudeReport {
  std::int64_t t_ns = 0;              // sample time since the run's origin
  bool initialising = true;           // the estimator has no attitude yet (kFlagInitialising)
  North north = North::Magnetic;      // of q_enu_raw, q_enu, q_ned, rpy_raw_rad, rpy_rad, heading_deg
  float declination_deg = 0.0f;       // east positive; 0 with North::Magnetic (true = magnetic + this)
  Quatf q_enu_raw{1.0f, 0.0f, 0.0f, 0.0f};  // body -> ENU, the estimator's attitude (turned to `north`)
  Quatf q_enu{1.0f, 0.0f, 0.0f, 0.0f};      // body -> ENU, the attitude the outputs carry
  Quatf q_ned{1.0f, 0.0f, 0.0f, 0.0f};      // body -> NED of q_enu, w >= 0
  Vec3f rpy_raw_rad{};                // ZYX roll, pitch, yaw of the body in NED, of q_enu_raw
  Vec3f rpy_rad{};                    // the same of q_ned; yaw in (-pi, pi], clockwise from north
  float heading_deg = 0.0f;           // yaw of rpy_rad in [0, 360), relative to `north`
  float heading_mag_deg = 0.0f;       // the magnetic heading in [0, 360) (== heading_deg without a declination)
  Vec3f euler_raw_deg{};              // the estimator's ZYX Euler angles in its own nav frame (magnetic)
  Vec3f euler_comp_deg{};             //   ... after the compensator (== euler_raw_deg without one)
  Vec3f rate_rads{};                  // body-frame angular rate (calibrated, estimator bias not removed)
  Vec3f acc_ms2{};                    // body-frame specific force (+g up at rest: (0,0,-9.81) in FRD)
  Vec3f mag_uT{};                     // body-frame magnetic field
  float mag_norm_uT = 0.0f;           // |mag_uT|
  float mag_dip_deg = 0.0f;           // inclination of the field below the horizontal (of q_enu)
  float temp_degC = 0.0f;
  std::uint32_t est_flags = 0;        // OutputFlag bits
  std::uint32_t sample_flags = 0;     // the source's per-sample flags (drivers::SampleFlag bits)
  Vec3f gyro_bias_rads{};             // the estimator's gyro bias estimate
  float mag_age_s = 0.0f;             // since the last accepted magnetometer update
};

struct ReportConfig {
  NavFrame frame = NavFrame::Enu;  // the estimator's nav frame (of Output::euler_*)
  // true: the outputs carry the compensated attitude rebuilt from Output::euler_comp_deg (the
  // paper's compensator corrects Euler angles); false: the estimator's quaternion.
  bool carry_compensated = false;
  // The magnetic declination (east positive: true heading = magnetic heading + declination), when
  // one is configured; the report is then relative to true north. Set by report_config().
  bool has_declination = false;
  float declination_deg = 0.0f;
  float declination_rad = 0.0f;
  Quatf true_from_magnetic_ned{1.0f, 0.0f, 0.0f, 0.0f};  // rotation about down by +declination
  Quatf true_from_magnetic_enu{1.0f, 0.0f, 0.0f, 0.0f};  // rotation about up by -declination
};

// A magnetic declination setting: known (configured) or not.
struct Declination {
  bool known = false;
  double deg = 0.0;  // east positive, in [-180, 180]
};

// The ReportConfig for an estimator: carry the compensated attitude when the estimator has a
// compensator and `compensated` (the run's choice) is true; relative to true north when the
// declination is known (magnetic north otherwise).
[[nodiscard]] ReportConfig report_config(const EstimatorParams& params, bool compensated,
                                         const Declination& declination = {}) noexcept;

// One report from the estimator's output, the conditioned sample it stepped, and the time origin.
[[nodiscard]] AttitudeReport make_attitude_report(const Output& out, const ConditionedSample& s,
                                                  std::uint32_t sample_flags, std::int64_t origin_ns,
                                                  const ReportConfig& cfg) noexcept;

// Names of the OutputFlag bits, index = bit (for summaries and metadata).
inline constexpr std::string_view kOutputFlagNames[kOutputFlagCount] = {
    "initialising", "acc_rejected", "mag_rejected", "mag_stale", "gyro_invalid",
    "dt_clamped",   "rest",         "mag_disturbed", "mag_offset", "state_reset",
    "sensor_frozen", "stall",       "no_heading"};

}  // namespace ahrs::core
