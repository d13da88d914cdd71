// ahrs::core::AttitudeEstimator: the paper's 4-state quaternion EKF (METHOD.md sections 1-6)
// followed by the attitude error compensator (sections 7-8).
//
// Layout (STYLE.md): EstimatorParams (estimator.hpp: defaults; the tables below: units, ranges), Coefficients
// (derived in configure() only), State (everything that changes per sample; reset() touches only
// it). Fixed-size float, allocation-free, OS-free, exception-free.
//
// Typical use:
//   AttitudeEstimator est;          // default parameters
//   est.configure(params);          // optional; resets the state
//   Output o = est.step(sample);    // once per sample; o.q is sensor -> ENU, w >= 0
#pragma once

#include <Eigen/Core>
#include <string_view>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/estimator_iface.hpp"
#include "ahrs/core/estimator_registry.hpp"  // to_string / parse_estimator_kind
#include "ahrs/core/gyro_bias.hpp"
#include "ahrs/core/param_table.hpp"
#include "ahrs/core/rotation_eigen.hpp"

namespace ahrs::core {

// The EKF's parameter tables (param_table.hpp): the params file's [ekf], [compensator] and
// [gyro_bias] sections, the run config's [estimator] keys (no prefix, gyro_bias_*), `ahrs tune
// --ekf`'s search (tune = its order) and the docs table. Defaults: the members' initialisers.
inline constexpr ParamChoice kFrameChoices[] = {{"enu", static_cast<std::uint8_t>(NavFrame::Enu)},
                                                {"ned", static_cast<std::uint8_t>(NavFrame::Ned)}};
inline constexpr ParamChoice kVerticalChoices[] = {
    {"measured", static_cast<std::uint8_t>(Vertical::Measured)},
    {"predicted", static_cast<std::uint8_t>(Vertical::Predicted)}};
inline constexpr ParamChoice kRegulatorChoices[] = {
    {"fixed", static_cast<std::uint8_t>(Regulator::Fixed)},
    {"running", static_cast<std::uint8_t>(Regulator::Running)},
    {"offline", static_cast<std::uint8_t>(Regulator::Offline)}};
// clang-format off
inline constexpr ParamField<EkfParams> kEkfFields[] = {
    param_number("sigma_g_rads", &EkfParams::sigma_g_rads, "rad/s", {0.0, 10.0, true}, "per-sample gyro noise std incl. unmodelled bias (Q)", 1),
    param_number("kc", &EkfParams::kc, "-", {0.0, 1.0, true}, "constant part of the measurement variance U = kc + kr alpha (> 0)", 2),
    param_number("kr_per_rad", &EkfParams::kr_per_rad, "1/rad", {0.0, 10.0, false}, "alpha-proportional part of U", 3),
    param_number("c_mag", &EkfParams::c_mag, "-", {0.0, 1e6, true}, "magnetometer / accelerometer variance ratio", 4),
    param_number("sigma0_rad", &EkfParams::sigma0_rad, "rad", {0.0, 3.2, true}, "initial attitude std per axis", 5),
    param_number("init_window_s", &EkfParams::init_window_s, "s", {0.0, 60.0, false}, "TRIAD averaging window (0: the first sample only)"),
    param_number("dt_max_s", &EkfParams::dt_max_s, "s", {0.0, 10.0, true}, "a larger dt is a gap: no prediction, flagged"),
    param_choice<&EkfParams::frame>("frame", kFrameChoices, "navigation frame of the Euler angles"),
    param_choice<&EkfParams::vertical>("vertical", kVerticalChoices, "vertical of the accelerometer update (METHOD.md A4)"),
};
inline constexpr ParamField<CompensatorParams> kCompensatorFields[] = {
    param_vec3("kp", &CompensatorParams::kp, "deg/deg", {-100.0, 100.0, false}, "proportional gain per channel (roll, pitch, yaw)"),
    param_vec3("ki", &CompensatorParams::ki, "deg/(deg s)", {-100.0, 100.0, false}, "integral gain per channel"),
    param_vec3("eps_deg", &CompensatorParams::eps_deg, "deg", {-180.0, 180.0, false}, "regulator constant (regulator fixed)"),
    param_vec3("psi0_deg", &CompensatorParams::psi0_deg, "deg", {-180.0, 180.0, false}, "initial Psi; the gains are specific to it"),
    param_choice<&CompensatorParams::regulator>("regulator", kRegulatorChoices, "fixed: eps above; running: causal running mean; offline: Eq. 28 whole-record mean (tools only)"),
};
inline constexpr ParamField<GyroBiasParams> kGyroBiasFields[] = {
    param_number("window_s", &GyroBiasParams::window_s, "s", {0.0, 600.0, false}, "start-up rest to average (0: off, the paper's EKF)"),
    param_number("min_rest_s", &GyroBiasParams::min_rest_s, "s", {0.0, 600.0, false}, "a shorter rest before motion: no bias"),
    param_number("rest_gyr_rads", &GyroBiasParams::rest_gyr_rads, "rad/s", {0.0, 10.0, true}, "|gyr - running mean| above this is motion"),
    param_number("rest_acc_ms2", &GyroBiasParams::rest_acc_ms2, "m/s^2", {0.0, 100.0, true}, "| |acc| - running mean of |acc| | above this is motion"),
};
// clang-format on
static_assert(tune_order_valid<EkfParams>(kEkfFields),
              "kEkfFields: tune positions 1..n, each once, numbers only");
inline constexpr ParamSection<EkfParams> kEkfSection{"ekf", "", kEkfFields, "ekf, ekf+comp"};
inline constexpr ParamSection<CompensatorParams> kCompensatorSection{"compensator", "", kCompensatorFields,
                                                                     "ekf+comp"};
inline constexpr ParamSection<GyroBiasParams> kGyroBiasSection{"gyro_bias", "gyro_bias_", kGyroBiasFields,
                                                               "ekf, ekf+comp"};

// TRIAD (METHOD.md section 2, corrected): the rotation C_b^n that maps the measured specific force
// f to u_n (up) and the horizontal part of m to the horizontal part of n_n. Returns false (q left
// unchanged) when f is zero/non-finite or f and m are parallel.
bool triad(const V3& f_b, const V3& m_b, const V3& up_n, const V3& north_n, Quat4& q) noexcept;

// The compensator's linear part (METHOD.md section 8): p = kp o Psi + ki o I, per channel [deg].
Vec3f compensator_p(const CompensatorParams& comp, const Vec3f& psi_deg, const Vec3f& psi_int_degs) noexcept;
// Theta_comp = Theta_EKF - (p + eps), roll and yaw re-wrapped to (-180, 180] [deg]. This is what
// the estimator applies online; the tools use it for the offline regulator (Eq. 28) in a second
// pass with eps = -mean(p) over the record.
Vec3f compensate_euler(const Vec3f& euler_deg, const Vec3f& p_deg, const Vec3f& eps_deg) noexcept;

class AttitudeEstimator final : public Estimator {
 public:
  AttitudeEstimator() noexcept { configure(EstimatorParams{}); }
  explicit AttitudeEstimator(const EstimatorParams& p) noexcept { configure(p); }

  // Sets the parameters, derives the coefficients and resets the state.
  void configure(const EstimatorParams& params) noexcept override;
  // Back to "not initialised": the next sample(s) start TRIAD again, the start-up gyro bias stage
  // too, and no bias is carried. Parameters are kept.
  void reset() noexcept override;
  // As reset(), but the bias found so far (start-up stage + seed) is carried and subtracted.
  void reinitialise() noexcept override;
  // One sample. Never produces NaN from bad input: see OutputFlag. Gyro, accel and magnetometer
  // beyond RobustParams' gyr_max_rads / acc_max_ms2 / mag_max_uT (or non-finite) are rejected and
  // flagged (gyro: no prediction). The state is checked after every update (q finite and unit,
  // P finite, symmetric, positive diagonal); when it is not, the filter starts again from TRIAD on
  // the next sample (kFlagStateReset | kFlagInitialising, state_resets()). A dt above dt_max_s
  // once initialised is a stall: reinitialise() and TRIAD again from that sample (kFlagStall). With
  // params.gyro_bias.window_s > 0 the start-up gyro bias (gyro_bias.hpp) is subtracted first.
  Output step(const Sample& s) noexcept override;
  const EstimatorParams& params() const noexcept override { return params_; }
  // The carried bias plus the start-up stage's.
  Vec3f gyro_bias() const noexcept override;
  void seed_gyro_bias(const Vec3f& b) noexcept override { carry_ = b; }
  const StartupGyroBias& startup_bias() const noexcept { return gyro_bias_; }
  const Vec3f& carried_bias() const noexcept { return carry_; }
  // Times the state was found broken and started again (reset() and configure() zero it).
  std::uint32_t state_resets() const noexcept { return state_resets_; }

  // Introspection for tests and diagnostics (nav-frame quaternion and covariance, a posteriori).
  bool initialised() const noexcept { return state_.initialised; }
  const Quat4& nav_quaternion() const noexcept { return state_.q; }
  M4 covariance() const noexcept;  // P of the 4-state EKF (the state holds it in another basis)
  // The compensator's Psi [deg].
  V3 psi_deg() const noexcept { return state_.psi.tail<3>(); }

 private:
  struct Coefficients {
    V3 up_n = V3(0.0f, 0.0f, 1.0f);     // u_n: direction of the specific force at rest (nav)
    V3 north_n = V3(0.0f, 1.0f, 0.0f);  // n_n: horizontal magnetic north (nav)
    float q_scale = 0.0f;               // sigma_g^2 / 4 [rad^2/s^2]; Q = q_scale dt^2 Xi Xi^T
    float p0_scale = 0.0f;              // sigma0^2 / 4 [rad^2]
    float kc = 0.0f;                    // U = kc + kr alpha
    float kr = 0.0f;                    // [1/rad]
    float c_mag = 0.0f;                 // R_mag = c_mag U
    float w_acc = 0.0f;                 // c / (1 + c): weight of the accel innovation on shared rows
    float w_mag = 0.0f;                 // 1 / (1 + c): weight of the mag innovation on shared rows
    float r_shared = 0.0f;              // c / (1 + c): variance of a shared row / U
    float dt_max_s = 0.0f;
    float gyr_max2 = 0.0f;  // input limits, squared (RobustParams' gyr/acc/mag_max)
    float acc_max2 = 0.0f;
    float mag_max2 = 0.0f;
    float init_window_s = 0.0f;
    bool ned = false;
    bool predicted_vertical = false;
    bool compensate = true;
    Regulator regulator = Regulator::Fixed;
    V3 kp = V3::Zero();
    V3 ki = V3::Zero();
    V3 eps = V3::Zero();
    Quat4 psi0 = Quat4::Zero();  // [0, Psi_0] [deg]
    // The 4-row update (the .cpp) as lane-wise vectors over the basis axes [q, e1, e2, e3] (x) q:
    // y/2 = y_acc (.) [s_z s_y s_x 0] + y_mag (.) (shuffled m_bar) + y_off, R/4 = U r_mag.
    Quat4 y_acc = Quat4::Zero();    // weights of the accelerometer innovations (with magnetometer)
    Quat4 y_mag = Quat4::Zero();    // weights of the magnetometer innovations
    Quat4 y_off = Quat4::Zero();    // constant part (-w_acc - w_mag on the q row)
    Quat4 y_acc1 = Quat4::Zero();   // accelerometer-only weights (magnetometer not used)
    Quat4 r_mag = Quat4::Zero();    // R / U per row (with magnetometer)
    Quat4 kp4 = Quat4::Zero();      // [0, kp]
    Quat4 ki4 = Quat4::Zero();      // [0, ki]
    Quat4 eps4 = Quat4::Zero();     // [0, eps]
  };
  struct State {
    M4 p = M4::Zero();         // B(q)^T P B(q): the covariance of q in the basis of the .cpp
    Quat4 q = Quat4(1.0f, 0.0f, 0.0f, 0.0f);  // q_nb, a posteriori, unit (sign free)
    bool initialised = false;
    // TRIAD window accumulators
    V3 acc_sum = V3::Zero();
    V3 mag_sum = V3::Zero();
    float window_s = 0.0f;
    bool window_started = false;
    // compensator, as [0, x, y, z] (the layout of a quaternion's vector part)
    Quat4 psi = Quat4::Zero();      // Psi_k [deg]
    Quat4 psi_int = Quat4::Zero();  // integral of Psi [deg s]
    Quat4 wn_prev = Quat4::Zero();  // omega^n_{k-1} [rad/s]; 0 on the first step after init: Psi_dot_0 = 0
    Quat4 p_mean = Quat4::Zero();   // running mean of p (Regulator::Running)
    std::uint32_t p_count = 0;
  };

  Output step_corrected(const Sample& s) noexcept;  // bias correction (carried, start-up), then step_ekf
  void after_invalid_gyro(const Sample& s, Output& o) noexcept;  // a long invalid stretch ends: a stall
  Output step_ekf(const Sample& s) noexcept;  // the paper's EKF + compensator on s as given
  Output init_step(const Sample& s, bool acc_ok, bool mag_ok) noexcept;
  Output state_reset(std::uint32_t flags) noexcept;  // the state is broken: start again, say so
  friend struct EstimatorKernel;  // predict / update / normalise, in the .cpp
  // Compensator step (when compensate), Euler angles and the Output of the current state.
  // s: the sample (gyro and dt for the compensator), nullptr during initialisation.
  Output finish(std::uint32_t flags, const Sample* s, bool compensate, bool propagate) noexcept;

  EstimatorParams params_{};
  Coefficients coef_{};
  State state_{};
  StartupGyroBias gyro_bias_{};
  Vec3f carry_{};  // subtracted before everything (seed, or carried over reinitialise())
  std::uint32_t state_resets_ = 0;
  bool stalled_ = false;  // re-initialising after a stall (dt above dt_max_s): kFlagStall until initialised
  float gyro_invalid_s_ = 0.0f;  // length of the current stretch of invalid gyro samples [s]
  bool mag_dead_ = false;  // the last fresh field sample was exactly 0, 0, 0: 6-axis, kFlagNoHeading
};

}  // namespace ahrs::core
