// ahrs::core::MagLearner: the magnetometer calibration learned in place while the vehicle moves
// (`ahrs run --learn-calibration FILE`, `[calibration] learn_mag = true`; docs/calibration.md).
//
// Per sample (float, a few hundred instructions): a fresh field sample that the estimator did not
// flag (rejected, disturbed, attitude not valid) is kept, at most every store_period_s, in a fixed
// store of kBins direction bins x kSlots points (the raw sensor-frame field and the accelerometer's
// direction; the oldest point of its bin is replaced). While the estimator rejects more than
// bootstrap_reject of the field over the last minute (its reference was learned from a distorted
// field, as at the first start with a hard iron) the disturbed samples are kept too, and the
// learner's own consistency tests decide.
//
// Every fit_period_s a fit runs over the store in chunks of kChunk points per sample (double: the
// normal equations of core::QuadricNormals, then one 9x9 solve on one sample): bounded cost per
// sample, no heap. The model is the one the motion supports:
//   Circle     the field's direction barely tilts (accelerometer spread below min_tilt_deg): the
//              centre in the heading plane; the vertical offset and the matrix stay as applied;
//   Sphere     the hard iron (offset), the matrix stays as applied;
//   Ellipsoid  with direction coverage >= ellipsoid_coverage: hard and soft iron (det 1).
// A fit is valid with at least min_points points, a field norm within [min_field_uT, max_field_uT]
// (and within +-field_tolerance of the applied calibration's known field), a residual (RMS of the
// corrected norm about its mean) below max_residual_ratio of the field, a dip steady within
// max_dip_std_deg, an offset below max_offset_uT and a matrix condition below max_condition.
// It is better when its relative residual is below margin x the applied calibration's on the same
// points and lower by min_gain_uT.
//
// A temporary disturbance is not learned: a better valid fit becomes a candidate; the candidate is
// replaced when a fit moves more than stable_tol_uT from it, and discarded when the field goes back
// to the applied calibration's consistency (no fit better than the applied). It is accepted only
// after stable_s of sample time with the vehicle turning at least min_turn_deg about the vertical
// (separate headings: a board magnet switched on for a minute, or a fit of one heading, never
// lasts). Accepting it replaces the applied calibration (take_update) and counts `accepted`; later
// valid fits within stable_tol_uT of it refine it (a running mean over about ten fits, `refined`).
//
// Fixed-size, allocation-free, OS-free, exception-free.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "ahrs/core/calibration_fit.hpp"
#include "ahrs/core/estimator.hpp"
#include "ahrs/core/sample_conditioner.hpp"

namespace ahrs::core {

struct MagLearnerParams {
  float store_period_s = 0.05f;  // at most one field sample kept per this time
  float bin_period_s = 0.5f;     // ... and per direction bin
  float max_age_s = 300.0f;      // older points are not fitted (a disturbance's points go)
  float fit_period_s = 5.0f;     // a fit starts this often
  float bootstrap_reject =
      0.25f;  // estimator rejection fraction (last minute) above which disturbed samples count
  std::size_t min_points = 200;     // points in the store for a fit
  float min_tilt_deg = 4.0f;        // RMS tilt of the accelerometer direction below: Circle
  float ellipsoid_coverage = 0.5f;  // direction coverage from which the Ellipsoid is fitted
  float min_field_uT = 15.0f;       // the earth's field is 22..67 uT
  float max_field_uT = 100.0f;
  float field_tolerance = 0.2f;      // vs the applied calibration's field norm, when known
  float max_residual_ratio = 0.05f;  // residual / field norm
  float max_dip_std_deg = 3.0f;
  float max_offset_uT = 1000.0f;
  float max_condition = 3.0f;   // largest / smallest singular value of the matrix
  float margin = 0.7f;          // better: relative residual below margin x the applied one's
  float min_gain_uT = 0.2f;     // ... and lower by at least this
  float stable_tol_uT = 1.5f;   // a fit this close to the candidate confirms it
  float stable_s = 150.0f;      // the candidate must hold this long
  float min_turn_deg = 270.0f;  // ... while the vehicle turns this much about the vertical
};

// Why p cannot be used (a static message naming the field), or "".
const char* validate_mag_learner_params(const MagLearnerParams& p) noexcept;

enum class MagModel : std::uint8_t { None, Circle, Sphere, Ellipsoid };
const char* mag_model_name(MagModel m) noexcept;

// One fit's quality (the last fit, or the applied calibration's on the same points).
struct MagFitQuality {
  MagModel model = MagModel::None;
  bool valid = false;        // passed the validity tests above
  const char* refused = "";  // why not (static text), "" when valid
  Vec3f offset_uT{};
  Mat3f matrix{{{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}};
  float field_uT = 0.0f;     // mean corrected norm
  float residual_uT = 0.0f;  // RMS of the corrected norm about field_uT
  float dip_deg = 0.0f;      // mean dip of the corrected field (positive: pointing down)
  float dip_std_deg = 0.0f;
  float coverage = 0.0f;  // fraction of kCoverageBins seen by the corrected directions
  std::uint32_t points = 0;
};

enum class MagLearnState : std::uint8_t { Collecting, Consistent, Candidate, Accepted };
const char* mag_learn_state_name(MagLearnState s) noexcept;

struct MagLearnerStatus {
  MagLearnState state = MagLearnState::Collecting;
  MagFitQuality fit{};       // the last fit
  MagFitQuality applied{};   // the applied calibration scored on the same points
  float tilt_deg = 0.0f;     // RMS tilt of the accelerometer direction over the store
  float candidate_s = 0.0f;  // how long the current candidate has held
  float candidate_turn_deg = 0.0f;
  float age_s = -1.0f;           // sample time since the applied calibration was learned (-1: not this run)
  float reject_fraction = 0.0f;  // the estimator's field rejection over the last minute
  std::uint32_t points = 0;      // points in the store
  std::uint32_t fits = 0;
  std::uint32_t candidates = 0;  // candidates started
  std::uint32_t discarded = 0;   // candidates dropped (the field went back, or moved)
  std::uint32_t accepted = 0;
  std::uint32_t refined = 0;  // fits close to the accepted one that refined it (applied too)
};

class MagLearner {
 public:
  static constexpr std::size_t kBins = kCoverageBins;
  static constexpr std::size_t kSlots = 32;
  static constexpr std::size_t kStore = kBins * kSlots;
  static constexpr std::size_t kChunk = 16;  // store points per sample in a fit

  // `applied`: the calibration in use (its mag offset and matrix); `applied_field_uT` its field
  // norm when known (the file's [mag] field_uT), 0 otherwise. "" or why p is not usable.
  const char* configure(const MagLearnerParams& p, const Calibration& applied,
                        float applied_field_uT) noexcept;
  // One stepped sample: `mag_raw_uT` the sensor-frame field before calibration (fresh or not),
  // `acc_ms2` and `gyr_rads` the sensor's (any common frame), `flags` the estimator's output flags.
  void step(double t_s, float dt_s, const Vec3f& mag_raw_uT, bool mag_fresh, const Vec3f& acc_ms2,
            const Vec3f& gyr_rads, std::uint32_t flags) noexcept;
  // True once after a candidate was accepted: its offset and matrix (to apply from the next sample).
  [[nodiscard]] bool take_update(Vec3f& offset_uT, Mat3f& matrix) noexcept;
  [[nodiscard]] const MagLearnerStatus& status() const noexcept { return st_; }
  // The calibration in use now (the accepted fit after an acceptance) and its field norm.
  [[nodiscard]] const Vec3f& applied_offset() const noexcept { return applied_off_; }
  [[nodiscard]] const Mat3f& applied_matrix() const noexcept { return applied_m_; }
  [[nodiscard]] float applied_field_uT() const noexcept { return applied_field_; }

 private:
  struct Point {
    Vec3f mag{};
    Vec3f up{};        // unit accelerometer direction
    float t_s = 0.0f;  // when it was kept
    bool used = false;
  };
  enum class Phase : std::uint8_t { Idle, Accumulate, Solve, Score, Decide };
  struct Accum {  // one fit in progress
    QuadricNormals nq{};
    Vec3d c0{};
    double scale = 50.0;
    Mat3d level{};  // rows: the level frame's axes in the sensor frame (z up)
    std::array<double, 3> up_sum{};
    std::size_t n = 0;
    MagModel model = MagModel::Sphere;
    Vec3d offset{};
    Mat3d matrix{};
    const char* why = nullptr;
    // scoring sums: [0] the fit, [1] the applied calibration
    std::array<double, 2> ns{}, s1{}, s2{}, d1{}, d2{};
    std::array<std::array<bool, kBins>, 2> seen{};
  };
  void intake(double t_s, const Vec3f& mag, const Vec3f& up) noexcept;
  void advance(double t_s) noexcept;
  void begin_fit() noexcept;
  void accumulate_chunk() noexcept;
  [[nodiscard]] bool current(const Point& pt) const noexcept {
    return pt.used && static_cast<double>(pt.t_s) >= fit_t_ - static_cast<double>(p_.max_age_s);
  }
  void solve() noexcept;
  void score_chunk() noexcept;
  void decide(double t_s) noexcept;
  void refine(const MagFitQuality& fit) noexcept;
  void finish_quality(std::size_t which, MagFitQuality& q) const noexcept;

  MagLearnerParams p_{};
  std::array<Point, kStore> store_{};
  std::array<std::uint8_t, kBins> next_slot_{};
  std::array<double, kBins> bin_t_{};  // sample time of each bin's last point
  Vec3f applied_off_{};
  Mat3f applied_m_{{{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}};
  float applied_field_ = 0.0f;
  Vec3f up_mean_{0.0f, 0.0f, 1.0f};  // the store's mean accelerometer direction at the last fit
  Mat3d applied_inv_{};              // applied_m_ inverted (configure / on an acceptance)
  double last_store_t_ = -1e30;
  double next_fit_t_ = 0.0;
  double fit_t_ = 0.0;  // sample time the fit in progress started
  double accepted_t_ = 0.0;
  double candidate_since_ = 0.0;
  float last_disturbed_ = 0.0f;
  bool learned_ = false;
  Phase phase_ = Phase::Idle;
  std::size_t cursor_ = 0;
  Accum acc_{};
  MagFitQuality candidate_{};
  bool have_candidate_ = false;
  std::uint32_t cand_n_ = 0;  // fits that confirmed the candidate
  Vec3d cand_off_{};          // their mean offset and matrix
  Mat3d cand_m_{};
  bool update_ = false;
  MagLearnerStatus st_{};
};

}  // namespace ahrs::core
