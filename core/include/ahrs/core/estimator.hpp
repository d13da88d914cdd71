// The estimator facade that firmware/ and the tools step: the paper's quaternion EKF
// (METHOD.md sections 1-6) followed by the error compensator (sections 7-8).
//
// CONTRACT shared by core/, firmware/ and host_tests/: add members freely, but do not change or
// remove what is here without updating every user.
//
// Everything here is fixed-size float, allocation-free, OS-free and exception-free.
#pragma once

#include <array>
#include <cstdint>

#include "ahrs/core/param_table.hpp"  // Vec3f, ParamRange

namespace ahrs::core {

using Quatf = std::array<float, 4>;  // Hamilton, scalar first: {w, x, y, z}

enum class NavFrame : std::uint8_t { Ned, Enu };
enum class Vertical : std::uint8_t { Measured, Predicted };  // METHOD.md A4
enum class EstimatorKind : std::uint8_t {
  Ekf,      // the paper's 4-state EKF alone
  EkfComp,  // EKF + error prediction filter + PI + regulator
  Robust,   // RobustEstimator: tilt/heading split, gyro bias tracking, disturbance rejection
};
enum class Regulator : std::uint8_t {
  Fixed,    // eps taken from the parameters (e.g. fitted by `ahrs tune`)
  Running,  // causal running mean: eps_k = -(1/k) sum_{j<=k} p_j
  Offline,  // the paper's Eq. 28 whole-record mean: needs two passes (tools only)
};

// Output flags (a bit set; written to the estimate CSV, whose flags metadata line names each bit).
enum OutputFlag : std::uint32_t {
  kFlagInitialising = 1u << 0,  // still collecting the TRIAD window; q not valid yet
  kFlagAccRejected = 1u << 1,   // accelerometer unusable (|f| ~ 0 or non-finite): no update
  kFlagMagRejected = 1u << 2,   // magnetometer unusable (parallel to f, zero, non-finite)
  kFlagMagStale = 1u << 3,      // no fresh magnetometer sample this step (input said so)
  kFlagGyroInvalid = 1u << 4,   // non-finite gyro: the EKF skips the prediction, robust holds the last rate
  kFlagDtClamped = 1u << 5,     // dt outside (0, dt_max_s]: step treated as a gap
  kFlagRest = 1u << 6,          // robust: the rest detector says the sensor is still
  kFlagMagDisturbed = 1u << 7,  // robust: a fresh field outside the reference norm/dip: not used
  kFlagMagOffset = 1u << 8,     // robust: the heading was corrected from the offset-corrected field
  kFlagStateReset = 1u << 9,    // the state was found broken (non-finite, ...) and started again
  kFlagSensorFrozen = 1u << 10,  // the sensor's data stopped changing (identical reads): not used, attitude invalid
  kFlagStall = 1u << 11,         // a gap in the samples longer than the stall limit: attitude re-initialised
  kFlagNoHeading = 1u << 12,     // no heading: the magnetometer has not initialised one (or runs 6-axis)
};
// Number of OutputFlag bits (for per-bit counters).
inline constexpr unsigned kOutputFlagCount = 13;

// The attitude of an output with these flags may be reported as valid (outputs that carry an
// attitude send it only then; others say it is invalid, e.g. MAVLink MAV_STATE_CRITICAL). A stall's
// sample (the attitude just re-initialised from it, or not yet) counts as invalid too.
[[nodiscard]] constexpr bool attitude_valid(std::uint32_t flags) noexcept {
  return (flags & (kFlagInitialising | kFlagSensorFrozen | kFlagGyroInvalid | kFlagStall)) == 0;
}
// The heading of an output with these flags may be reported (attitude valid and a heading known).
[[nodiscard]] constexpr bool heading_valid(std::uint32_t flags) noexcept {
  return attitude_valid(flags) && (flags & kFlagNoHeading) == 0;
}

// The parameter blocks. Every default here is the shipped value (firmware/tools/default_params.toml,
// what `ahrs run`, `replay` and `eval` use; host_tests check that the two agree): a default-
// constructed estimator is the one the program runs. Each block's table (key, unit, range, help)
// is next to its estimator: kEkfFields, kCompensatorFields, kGyroBiasFields in
// attitude_estimator.hpp, kRobustFields in robust_estimator.hpp; estimator_params.hpp validates
// them. The paper's method exactly: firmware/tools/paper_params.toml.

// AttitudeEstimator's EKF (`ahrs tune --ekf` on the BROAD files from tune_start.toml).
struct EkfParams {
  float sigma_g_rads = 0.00125f;  // per-sample gyro noise std incl. unmodelled bias [rad/s]
  float kc = 1.2e-5f;             // constant part of U [dimensionless variance]
  float kr_per_rad = 2.5e-4f;     // alpha-proportional part of U [1/rad]
  float c_mag = 30.0f;            // magnetometer / accelerometer variance ratio [-]
  float sigma0_rad = 0.1f;        // initial attitude std per axis [rad]
  float init_window_s = 0.0f;     // TRIAD averaging window [s]; 0 = first sample only
  float dt_max_s = 0.1f;          // a larger dt is a gap: no prediction, flag set [s]
  NavFrame frame = NavFrame::Enu;
  Vertical vertical = Vertical::Measured;
};

// The compensator of ekf+comp (gains fitted by `ahrs tune` on the EKF above).
struct CompensatorParams {
  // proportional gain per channel (roll, pitch, yaw) [deg/deg]
  Vec3f kp = {0.0407782644f, 0.00710212067f, 0.496833742f};
  Vec3f ki = {0.0029625101f, -0.00454998808f, -0.0353863128f};  // integral gain per channel [deg/(deg s)]
  Vec3f eps_deg = {-0.0934256613f, 0.568306208f, 0.41789794f};  // regulator constant (Regulator::Fixed) [deg]
  Vec3f psi0_deg = {1.0f, 1.0f, 1.0f};  // initial Psi [deg]; gains are specific to it
  Regulator regulator = Regulator::Fixed;
};

// The gyro bias estimated over the rest at start-up (gyro_bias.hpp); not in the paper (whose EKF
// has no bias state): window_s = 0 runs the paper's method exactly.
struct GyroBiasParams {
  float window_s = 5.0f;        // rest to average [s]; 0 = off (no bias is subtracted)
  float min_rest_s = 1.0f;      // shorter rest before motion: no bias (stays 0) [s]
  float rest_gyr_rads = 0.05f;  // |gyr - running mean| above this is motion [rad/s]
  float rest_acc_ms2 = 0.5f;    // | |acc| - running mean of |acc| | above this is motion [m/s^2]
};

// RobustEstimator (robust_estimator.hpp): the values `ahrs tune --robust` found on the 13 BROAD
// developer files and their register-path twins, from the design values of robust_start.toml.
struct RobustParams {
  float tau_acc_s = 2.12132025f;     // low-pass of the specific force in I: 1 / natural frequency [s]
  float acc_lp_zeta = 0.353549987f;  // its damping (1: two equal first-order stages; 0.707: Butterworth) [-]
  float tau_mag_s = 9.0f;   // heading correction time constant [s]
  float dt_max_s = 0.1f;    // a larger dt is a gap: no prediction, flag set [s]
  // The output (only: not the frames the samples are compared in) is turned this far ahead at the
  // current rate, to make up for the sensor's own delay (the MPU-9250's gyro DLPF: 2.9 ms at
  // 184 Hz, 5.9 ms at 41 Hz; BROAD's IMU lags its optical reference by about one 3.5 ms sample).
  // 0 = off [s]
  float output_lead_s = 0.00212132046f;
  // Samples beyond these are rejected (flagged), like non-finite ones: the MPU-9250's largest full
  // scales (2000 deg/s, 16 g) and the AK8963's (4912 uT), each + 15 %.
  // The EKF (AttitudeEstimator) applies the same three limits.
  float gyr_max_rads = 40.0f;
  float acc_max_ms2 = 180.0f;
  float mag_max_uT = 5650.0f;
  // rest detector: low-passed gyro and accelerometer, deviations below the thresholds for rest_min_s
  float rest_tau_s = 0.5f;
  float rest_gyr_rads = 0.14f;   // |gyr - lp| and |lp| limit [rad/s] (8 deg/s)
  float rest_acc_ms2 = 0.5f;     // |acc - lp| limit [m/s^2]
  float rest_min_s = 1.5f;
  // gyro bias (one variance shared by the three axes)
  float bias_sigma0_rads = 0.0087f;              // initial std [rad/s] (0.5 deg/s)
  float bias_sigma_rest_rads = 2.5e-4f;          // rest measurement std, per rest_tau_s [rad/s]
  float bias_sigma_motion_rads = 0.0226274189f;  // motion measurement std, per tau_acc_s [rad/s]
  float bias_forget_s = 100.0f;          // time for the variance to grow back to sigma0^2 [s]
  float bias_limit_rads = 0.035f;        // |bias| per axis is clipped here [rad/s] (2 deg/s)
  Vec3f bias_seed_rads{};                // start value of the bias (e.g. from a calibration) [rad/s]
  // Initial std of the bias when > 0 (in place of bias_sigma0_rads; the variance still grows back
  // to sigma0^2 over bias_forget_s): `ahrs run` sets it when a gyro temperature model corrects the
  // gyro, whose residual bias is then known to be small. 0 = bias_sigma0_rads. Not in the parameter
  // tables: it follows the calibration, not the estimator's tuning [rad/s].
  float bias_sigma_start_rads = 0.0f;
  // magnetometer
  float mag_norm_th = 0.1f;        // accepted |B| within +-th * reference [-]
  float mag_dip_th_deg = 10.0f;    // accepted dip within +-th of the reference [deg]
  float mag_ref_tau_s = 20.0f;     // reference norm/dip learning [s]
  float mag_undisturbed_s = 0.5f;  // time inside the gate before samples are used again [s]
  float mag_reject_max_s = 60.0f;  // gyro-only at most this long [s] ...
  float mag_reject_gain = 0.5f;    // ... then the heading gain is scaled by this [-]
  float mag_new_field_s = 20.0f;   // a steady new field (with rotation) is accepted after [s]
  float mag_new_field_first_s = 5.0f;  // the same before any field was confirmed [s]
  float mag_new_field_rate_rads = 0.35f;  // rotation needed for that time to count [rad/s]
  float mag_offset_tau_s = 5.0f;   // sensor-frame offset estimate low-pass [s]
  float mag_offset_min_uT = 5.0f;  // smaller offsets are not used [uT]
  // A weak magnet on the board (its field inside the norm/dip gate): while the field is accepted
  // and the sensor turns faster than mag_new_field_rate_rads, the offset tracker keeps running;
  // an offset larger than this that stays steady corrects the field that steers the heading [uT]
  float mag_offset_gate_min_uT = 2.5f;
  float mag_rate_max_hz = 150.0f;  // fresh field samples are used at most this often (0: all) [Hz]
  // mechanisms (off = the ablation of docs/accuracy.md)
  bool bias_rest = true;       // bias from rest phases
  bool bias_motion = true;     // bias from the tilt correction in motion
  bool heading_only = true;    // false: the field corrects the whole attitude (tilt too)
  bool mag_gating = true;      // false: every fresh field sample is used
  bool mag_offset = true;      // sensor-frame offset tracking
  bool mag_offset_gate = true;  // the offset tracked inside the gate too, while turning (weak magnets)
  bool acc_lowpass = true;     // false: first order with tau_acc_s (a complementary filter)
};

// The estimator kind and its parameters. The params file holds every block (an `--estimator`
// option may select another kind than the file): kinds ekf and ekf+comp read ekf, comp and
// gyro_bias; robust reads robust (its input limits gyr/acc/mag_max are the EKF's too).
struct EstimatorParams {
  EstimatorKind kind = EstimatorKind::Robust;
  EkfParams ekf{};
  CompensatorParams comp{};
  GyroBiasParams gyro_bias{};
  RobustParams robust{};
};

// Gyro bias learning off (`--no-bias-learning`: robots that cannot sit still at start-up): the EKF's
// start-up rest window (gyro_bias.window_s = 0) and the robust estimator's bias updates from rest
// and from motion (bias_rest, bias_motion; its bias stays at robust.bias_seed_rads). The gyro bias
// corrected is then the calibration file's, which the SampleConditioner subtracts (plus that seed).
inline void disable_gyro_bias_learning(EstimatorParams& p) noexcept {
  p.gyro_bias.window_s = 0.0f;
  p.robust.bias_rest = false;
  p.robust.bias_motion = false;
}

// One input sample in SI units, sensor frame (mag already in the accel/gyro axes).
struct Sample {
  float dt_s = 0.0f;  // time since the previous sample [s]; ignored on the first
  Vec3f gyr_rads{};
  Vec3f acc_ms2{};
  Vec3f mag_uT{};
  bool mag_fresh = true;  // false: mag holds an old value (or none); no mag update
  // false: the sensor said the value is unusable (the driver's saturation flag: an axis at the
  // configured full scale). Flagged kFlagGyroInvalid / kFlagAccRejected; never used or learned from.
  bool gyr_valid = true;
  bool acc_valid = true;
};

struct Output {
  Quatf q{1.0f, 0.0f, 0.0f, 0.0f};  // body -> ENU (always ENU here), unit, w >= 0
  Vec3f euler_deg{};                // ZYX roll, pitch, yaw of the EKF, in the nav frame of params
  Vec3f euler_comp_deg{};           // after the compensator (== euler_deg for EstimatorKind::Ekf)
  Vec3f psi_deg{};                  // error prediction filter state Psi_k [deg]
  Vec3f psi_int_degs{};             // integral of Psi [deg s]
  std::uint32_t flags = 0;          // OutputFlag bits
  Vec3f gyro_bias_rads{};           // the gyro bias subtracted from this sample [rad/s]
  float mag_age_s = 0.0f;           // robust: time since the last accepted magnetometer update [s]
};

}  // namespace ahrs::core
