// ahrs::core::RobustEstimator (`--estimator robust`): attitude + gyro bias with the inclination and
// the heading kept apart, for recordings with bias drift, fast translation and magnetic disturbances.
//
// Not the paper's method (that stays AttitudeEstimator). The design, argued with measurements in
// docs/estimators.md ("Estimator: robust"):
//
//   q = q_head (x) q_tilt (x) q_gyr
//
//   q_gyr   strapdown of the bias-corrected gyro only: an almost inertial frame I.
//   q_tilt  inclination correction. The specific force is low-passed as seen from I (second
//           order, 1/tau_acc_s rad/s, damping acc_lp_zeta; the state is kept in the pre-heading
//           earth frame, which is the same filter): translation averages out (its integral is a
//           velocity, which stays bounded), gravity does not. q_tilt makes the filtered vector
//           vertical, rotating about horizontal earth axes only.
//   q_head  a rotation about the earth's vertical only: the magnetometer's horizontal direction in
//           the earth frame corrects it with a first-order gain (tau_mag_s). The magnetometer can
//           therefore turn the attitude but never tilt it.
//
// Gyro bias: one shared variance P, three means. At rest (low-passed gyro and accelerometer steady
// for rest_min_s) the low-passed gyro is measured directly; in motion the tilt correction rate,
// mapped back into the body frame through the equally low-passed rotation, measures the bias
// (horizontal earth axes only). P grows with bias_forget_s, the estimate is clipped to
// +-bias_limit_rads, and it survives reinitialise() and can be seeded (seed_gyro_bias).
//
// Magnetic disturbance: a reference field norm and dip learned while the field is undisturbed; a
// sample outside +-mag_norm_th or +-mag_dip_th_deg of it is not used; after mag_reject_max_s
// without an accepted sample the gain comes back at mag_reject_gain; a new field that stays steady
// while the sensor rotates is accepted after mag_new_field_s. A field offset that moves with the
// sensor (a magnet on the board) is estimated while the field is disturbed and, once it explains
// the field (norm and dip back at the reference), the offset-corrected field steers the heading.
// A weak magnet keeps the field inside the gate: the same tracker then runs on accepted samples
// while the sensor turns (an earth-frame error turns in the body frame and averages out, a
// body-fixed offset does not), once the heading has settled, and a steady offset above
// mag_offset_gate_min_uT corrects the field (mag_offset_gate; docs/weak-magnets.md).
//
// A stall (dt above dt_max_s: the loop stopped while the chip kept sampling) re-initialises the
// attitude from that sample (kFlagStall); the bias learned before the gap is kept, and none is
// learned from motion for 2 tau_acc_s after it (the tilt correction then is the re-initialisation
// converging, not a bias).
//
// Inputs beyond the chip's largest full scales (+15 %) are rejected like non-finite ones; a state
// found non-finite starts again (kFlagStateReset, state_resets()). output_lead_s (off by default)
// lets q_gyr run ahead by that time at the current rate (the sensor's delay).
//
// Fixed-size float, allocation-free, OS-free, exception-free.
#pragma once

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/estimator_iface.hpp"
#include "ahrs/core/param_table.hpp"
#include "ahrs/core/rotation.hpp"

#include <string_view>

namespace ahrs::core {

// What the table's ranges cannot say (one field against another), or "" (estimator_params.hpp).
std::string_view robust_param_rules(const RobustParams& p) noexcept;

// The robust estimator's parameter table (param_table.hpp): the params file's [robust] section, the
// run config's robust_<key> under [estimator], `ahrs tune --robust`'s default search (tune = its
// order) and the docs table. Defaults: the members' initialisers (estimator.hpp).
// clang-format off
inline constexpr ParamField<RobustParams> kRobustFields[] = {
    param_number("tau_acc_s", &RobustParams::tau_acc_s, "s", kPositive, "low-pass of the specific force in I: 1 / natural frequency", 1),
    param_number("acc_lp_zeta", &RobustParams::acc_lp_zeta, "-", {0.0, 10.0, true}, "its damping (1: two equal first-order stages; 0.707: Butterworth)", 2),
    param_number("tau_mag_s", &RobustParams::tau_mag_s, "s", kPositive, "heading correction time constant", 3),
    param_number("dt_max_s", &RobustParams::dt_max_s, "s", kPositive, "a larger dt is a gap: no prediction, flagged"),
    param_number("output_lead_s", &RobustParams::output_lead_s, "s", {0.0, 0.1, false}, "the output turned this far ahead at the current rate (the sensor's delay; 0: off)", 15),
    param_number("gyr_max_rads", &RobustParams::gyr_max_rads, "rad/s", {0.0, 1000.0, true}, "gyro samples beyond this are rejected (the EKF's limit too)"),
    param_number("acc_max_ms2", &RobustParams::acc_max_ms2, "m/s^2", {0.0, 10000.0, true}, "accelerometer samples beyond this are rejected (the EKF's too)"),
    param_number("mag_max_uT", &RobustParams::mag_max_uT, "uT", {0.0, 1e5, true}, "magnetometer samples beyond this are rejected (the EKF's too)"),
    param_number("rest_tau_s", &RobustParams::rest_tau_s, "s", kPositive, "rest detector low-pass"),
    param_number("rest_gyr_rads", &RobustParams::rest_gyr_rads, "rad/s", kPositive, "rest: |gyr - lp| and |lp| below this", 4),
    param_number("rest_acc_ms2", &RobustParams::rest_acc_ms2, "m/s^2", kPositive, "rest: |acc - lp| below this", 5),
    param_number("rest_min_s", &RobustParams::rest_min_s, "s", kNonNegative, "rest: for this long"),
    param_number("bias_sigma0_rads", &RobustParams::bias_sigma0_rads, "rad/s", {0.0, 1.0, true}, "initial gyro bias std"),
    param_number("bias_sigma_rest_rads", &RobustParams::bias_sigma_rest_rads, "rad/s", {0.0, 1.0, true}, "rest measurement std, per rest_tau_s", 6),
    param_number("bias_sigma_motion_rads", &RobustParams::bias_sigma_motion_rads, "rad/s", {0.0, 1.0, true}, "motion measurement std, per tau_acc_s", 7),
    param_number("bias_forget_s", &RobustParams::bias_forget_s, "s", kPositive, "time for the bias variance to grow back to sigma0^2", 8),
    param_number("bias_limit_rads", &RobustParams::bias_limit_rads, "rad/s", {0.0, 1.0, true}, "|bias| per axis is clipped here"),
    param_number("mag_norm_th", &RobustParams::mag_norm_th, "-", {0.0, 1.0, true, true}, "accepted |B| within +-th * reference", 9),
    param_number("mag_dip_th_deg", &RobustParams::mag_dip_th_deg, "deg", {0.0, 90.0, true}, "accepted dip within +-th of the reference", 10),
    param_number("mag_ref_tau_s", &RobustParams::mag_ref_tau_s, "s", kPositive, "reference norm / dip learning", 11),
    param_number("mag_undisturbed_s", &RobustParams::mag_undisturbed_s, "s", kNonNegative, "time inside the gate before samples are used again"),
    param_number("mag_reject_max_s", &RobustParams::mag_reject_max_s, "s", kNonNegative, "gyro-only at most this long, then ...", 12),
    param_number("mag_reject_gain", &RobustParams::mag_reject_gain, "-", {0.0, 1.0, false}, "... the heading gain is scaled by this"),
    param_number("mag_new_field_s", &RobustParams::mag_new_field_s, "s", kNonNegative, "a steady new field (with rotation) is accepted after", 13),
    param_number("mag_new_field_first_s", &RobustParams::mag_new_field_first_s, "s", kNonNegative, "the same before any field was confirmed"),
    param_number("mag_new_field_rate_rads", &RobustParams::mag_new_field_rate_rads, "rad/s", kNonNegative, "rotation needed for that time to count"),
    param_number("mag_offset_tau_s", &RobustParams::mag_offset_tau_s, "s", kPositive, "sensor-frame field offset low-pass", 14),
    param_number("mag_rate_max_hz", &RobustParams::mag_rate_max_hz, "Hz", kNonNegative, "fresh field samples used at most this often (0: every one)"),
    param_number("mag_offset_min_uT", &RobustParams::mag_offset_min_uT, "uT", kNonNegative, "smaller offsets are not used"),
    param_number("mag_offset_gate_min_uT", &RobustParams::mag_offset_gate_min_uT, "uT", kNonNegative, "a steady offset above this, tracked inside the gate, corrects the field (a weak magnet)"),
    param_flag("bias_rest", &RobustParams::bias_rest, "gyro bias from rest phases"),
    param_flag("bias_motion", &RobustParams::bias_motion, "gyro bias from the tilt correction in motion"),
    param_flag("heading_only", &RobustParams::heading_only, "the magnetometer turns the heading only"),
    param_flag("mag_gating", &RobustParams::mag_gating, "magnetic disturbance gating against the learned norm and dip"),
    param_flag("mag_offset", &RobustParams::mag_offset, "sensor-frame field offset tracking"),
    param_flag("mag_offset_gate", &RobustParams::mag_offset_gate, "the offset tracked while the field is inside the gate too (a weak magnet on the board)"),
    param_flag("acc_lowpass", &RobustParams::acc_lowpass, "second-order low-pass of the specific force in the gyro frame (off: first order, a complementary filter)"),
    param_vec3("bias_seed_rads", &RobustParams::bias_seed_rads, "rad/s", {-1.0, 1.0, false}, "start value of the gyro bias (within +-bias_limit_rads)"),
};
// clang-format on
static_assert(tune_order_valid<RobustParams>(kRobustFields),
              "kRobustFields: tune positions 1..n, each once, numbers only");
inline constexpr ParamSection<RobustParams> kRobustSection{"robust", "robust_", kRobustFields, "robust"};

class RobustEstimator final : public Estimator {
 public:
  RobustEstimator() noexcept { configure(EstimatorParams{}); }
  explicit RobustEstimator(const EstimatorParams& p) noexcept { configure(p); }

  void configure(const EstimatorParams& params) noexcept override;
  void reset() noexcept override;         // everything, the bias estimate included
  void reinitialise() noexcept override;  // attitude only: the bias and the field reference stay
  Output step(const Sample& s) noexcept override;
  const EstimatorParams& params() const noexcept override { return params_; }
  Vec3f gyro_bias() const noexcept override { return {st_.bias[0], st_.bias[1], st_.bias[2]}; }
  void seed_gyro_bias(const Vec3f& b) noexcept override;

  // Diagnostics.
  bool initialised() const noexcept { return st_.initialised; }
  float bias_sigma_rads() const noexcept;  // the gyro bias's standard deviation [rad/s]
  bool resting() const noexcept { return st_.rest_s >= params_.robust.rest_min_s; }
  Vec3f mag_offset_uT() const noexcept { return {st_.off[0], st_.off[1], st_.off[2]}; }
  float mag_ref_norm_uT() const noexcept { return st_.ref_norm; }
  // Times the state was found non-finite and started again (kFlagStateReset) since configure().
  std::uint32_t state_resets() const noexcept { return state_resets_; }

 private:
  struct Coefficients {  // derived from params and the sample period (configure / on a rate change)
    float dt = 0.0f;          // period the gains below are for [s]
    float k_acc = 0.0f;       // first-order low-pass of the specific force (acc_lowpass off)
    float lp_a = 0.0f;        // second order: (w dt)^2
    float lp_b = 0.0f;        // second order: 2 zeta w dt
    float k_rest = 0.0f;      // rest detector low-pass
    float p_walk = 0.0f;      // bias variance growth per step [rad^2/s^2]
    float r_rest = 0.0f;      // rest measurement variance per step
    float r_motion = 0.0f;    // motion measurement variance per step
    float sin_dip_th = 0.0f;  // sin(mag_dip_th_deg)
    float mag_min_dt = 0.0f;  // field samples closer than this are not used [s]
    float gyr_max2 = 0.0f, acc_max2 = 0.0f, mag_max2 = 0.0f;  // squared range limits
    float rest_g2 = 0.0f, rest_a2 = 0.0f;  // squared rest thresholds
    float p0 = 0.0f;                       // bias_sigma0^2
    float dt_tol = 0.0f;                   // a dt further than this from dt recomputes the gains
    float lead_k = 0.0f;                   // output_lead_s / dt
    float new_field_rate2 = 0.0f;          // mag_new_field_rate_rads^2: the sensor turns
    float off_gate_min2 = 0.0f;            // mag_offset_gate_min_uT^2
    float inv_off_tau = 0.0f;              // 1 / mag_offset_tau_s
    float settle_s = 0.0f;                 // 3 tau_mag_s: the heading has settled after this much field
    float inv_dt = 0.0f;                   // 1 / dt
    std::uint32_t bm_steps = 1;            // the in-motion bias update every bm_steps-th step
    float k_acc_b = 0.0f, lp_a_b = 0.0f, lp_b_b = 0.0f;  // k_acc, lp_a, lp_b for bm_steps * dt
  };
  // Vectors are 4 lanes [x, y, z, 0]; quaternions [w, x, y, z] (rotation.hpp's v4).
  struct State {
    bool initialised = false;
    bool stalled = false;       // re-initialising after a stall (a gap longer than dt_max_s)
    float bias_hold_s = 0.0f;   // no bias from motion for this long (after a stall) [s]
    float gyr_invalid_s = 0.0f;  // length of the current stretch of invalid gyro samples [s]
    bool mag_dead = false;      // the last fresh field sample was exactly 0, 0, 0: no heading
    v4::f4 g_last{};            // the last finite gyro sample (held over a non-finite one)
    std::uint32_t steps = 0;    // steps with a prediction (renormalisation every 16th)
    bool g_last_valid = false;
    v4::f4 qg = {1.0f, 0.0f, 0.0f, 0.0f};  // q_gyr
    v4::f4 qt = {1.0f, 0.0f, 0.0f, 0.0f};  // q_tilt
    float qh[2] = {1.0f, 0.0f};             // q_head = (w, 0, 0, z)
    v4::f4 s1{}, s2{};                      // low-passed specific force in I and dt times its rate
    v4::f4 r1x{}, r2x{}, r1y{}, r2y{};      // the same for rows x, y of R(q_tilt q_gyr) (every bm_steps-th step)
    float bm_cx = 0.0f, bm_cy = 0.0f;       // tilt corrections summed since the last in-motion bias update
    std::uint32_t bm_n = 0;                 // steps in that sum
    std::uint32_t bm_left = 1;              // steps to the next in-motion bias update
    // gyro bias
    v4::f4 bias{};
    float p_bias = 0.0f;
    // rest detector
    v4::f4 gyr_lp{}, acc_lp{};
    float rest_s = 0.0f;
    bool rest_lp_started = false;
    // magnetometer
    std::uint32_t mag_n = 0;  // accepted updates since initialisation (start-up 1/n gain)
    float ref_norm = 0.0f, ref_sdip = 0.0f, ref_cdip = 1.0f;  // reference |B| [uT], sin and cos of its dip
    bool ref_valid = false;
    bool ref_confirmed = false;  // a reference was accepted as undisturbed at least once
    float undisturbed_s = 0.0f;  // continuous time inside the reference gate
    float mag_age_s = 0.0f;      // since the last accepted update
    float good_age_s = 0.0f;     // since the last update from an undisturbed (or offset-corrected) field
    float mag_dt_s = 0.0f;       // since the previous fresh field sample [s]
    float cand_norm = 0.0f, cand_sdip = 0.0f, cand_cdip = 1.0f, cand_s = 0.0f;  // a new field, steady time
    bool cand_valid = false;
    v4::f4 off{};                // body-frame offset estimate [uT]
    float off_var = 0.0f;        // low-passed |residual - off|^2 [uT^2]
    bool off_started = false;
    bool off_in_gate = false;  // the last offset update was from a field inside the gate
    bool off_in_use = false;   // the offset corrects the field inside the gate
    float off_dt = 0.0f;       // field time since the last offset update inside the gate [s]
    float settle_s = 0.0f;     // accepted field time since the (re)initialisation, up to 3 tau_mag_s [s]
  };

  void set_rate(float dt) noexcept;
  void init_from(v4::f4 a, v4::f4 m, bool mag_ok) noexcept;
  void track_offset(v4::f4 m, v4::f4 rx, v4::f4 ry, v4::f4 rz, float dtm, bool jump) noexcept;

  EstimatorParams params_{};
  Coefficients c_{};
  State st_{};
  std::uint32_t state_resets_ = 0;
};

}  // namespace ahrs::core
