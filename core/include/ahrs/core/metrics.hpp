// Accuracy metrics against a reference orientation (evaluation tools only; not on the hot path,
// so double precision is used throughout).
//
// BROAD's metric (Laidig et al. 2021, calculateRMSE of broad_utils.py; REPLAY_FORMAT.md):
//   q_err = q_est * conj(q_ref) (both normalised, error in the earth frame, ENU);
//   total = 2 acos|w|, heading = 2 atan|z/w|, inclination = 2 acos sqrt(w^2 + z^2);
//   RMSE over samples with moving = 1 and a finite reference.
// The paper's metric (Farhangian & Landry 2020, Tables 3 and 6): RMSE of the ZYX Euler angle
// differences (estimate - reference, both in the estimator's navigation frame), each difference
// wrapped to (-180, 180] degrees, over the same samples.
#pragma once

#include <array>
#include <cstddef>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/rotation.hpp"  // Vec3d, Quatd and the templates these wrap

namespace ahrs::core {

struct BroadError {
  double total_rad = 0.0;
  double heading_rad = 0.0;
  double inclination_rad = 0.0;
};

// Per-sample BROAD errors of an estimate against a reference, both sensor -> ENU. Either may be
// unnormalised; returns false (and leaves `e` alone) when either is non-finite or zero.
[[nodiscard]] bool broad_error(const Quatf& est_enu, const Quatf& ref_enu, BroadError& e) noexcept;

// Wraps an angle difference to (-180, 180] degrees.
[[nodiscard]] double wrap_deg(double a) noexcept;

// The double versions of rotation.hpp's euler_zyx_deg, quat_from_euler_zyx_deg, nav_to_enu and
// enu_to_nav (thin wrappers, kept so that a braced list argument, e.g. nav_to_enu({1, 0, 0, 0},
// frame), still means double where this header is included; a Quatd / Vec3d argument gives the same
// function through either name).
//   euler_zyx_deg: ZYX [roll, pitch, yaw] in degrees of q = q_nb (body -> nav), METHOD.md section 6.
//   quat_from_euler_zyx_deg: the inverse, q_nb = Rz(yaw) Ry(pitch) Rx(roll), unit, w >= 0.
//   nav_to_enu / enu_to_nav: frame change of an orientation sensor -> nav, q_ENU = q_EN (x) q_NED
//   with q_EN = [0, 1/sqrt2, 1/sqrt2, 0] (METHOD.md section 0), and its inverse; identity for ENU.
[[nodiscard]] Vec3d euler_zyx_deg(const Quatd& q) noexcept;
[[nodiscard]] Quatd quat_from_euler_zyx_deg(const Vec3d& rpy_deg) noexcept;
[[nodiscard]] Quatd nav_to_enu(const Quatd& q_nav, NavFrame frame) noexcept;
[[nodiscard]] Quatd enu_to_nav(const Quatd& q_enu, NavFrame frame) noexcept;

[[nodiscard]] Quatd to_quatd(const Quatf& q) noexcept;
[[nodiscard]] bool all_finite(const Quatf& q) noexcept;

// Root mean square of added values.
class Rms {
 public:
  void add(double v) noexcept {
    sum_sq_ += v * v;
    ++n_;
  }
  void merge(const Rms& o) noexcept {
    sum_sq_ += o.sum_sq_;
    n_ += o.n_;
  }
  [[nodiscard]] double value() const noexcept;  // nan when empty
  [[nodiscard]] std::size_t count() const noexcept { return n_; }

 private:
  double sum_sq_ = 0.0;
  std::size_t n_ = 0;
};

struct BroadRmse {
  double total_deg = 0.0;
  double heading_deg = 0.0;
  double inclination_deg = 0.0;
  std::size_t n = 0;  // samples scored
};

struct EulerRmse {
  Vec3d rpy_deg{};  // roll, pitch, yaw RMSE
  std::size_t n = 0;
};

// Accumulates both metrics over a record. Samples with moving != 1 or a non-finite reference are
// not scored; samples scored but with a non-finite estimate are counted in estimate_nan() (and
// not scored: BROAD's nanmean behaviour; the tools treat a non-zero count as an error).
class AccuracyMetric {
 public:
  // est_enu: estimate sensor -> ENU; euler_est_deg: its ZYX Euler angles in `frame` (as the
  // estimator reports them); ref_enu: reference sensor -> ENU.
  void add(const Quatf& est_enu, const Vec3f& euler_est_deg, const Quatf& ref_enu, bool moving,
           NavFrame frame) noexcept;
  void merge(const AccuracyMetric& o) noexcept;
  [[nodiscard]] BroadRmse broad() const noexcept;
  [[nodiscard]] EulerRmse euler() const noexcept;
  [[nodiscard]] std::size_t estimate_nan() const noexcept { return est_nan_; }

 private:
  Rms total_, heading_, incl_;
  std::array<Rms, 3> euler_{};
  std::size_t est_nan_ = 0;
};

// The reference's Euler error of one sample: wrap(euler_est - euler(ref in frame)), degrees.
// Returns false if the reference or estimate is non-finite.
[[nodiscard]] bool euler_error_deg(const Vec3f& euler_est_deg, const Quatf& ref_enu, NavFrame frame,
                                   Vec3d& err_deg) noexcept;

// The orientation sensor -> ENU whose ZYX Euler angles in `frame` are `euler_deg` (used to score
// the compensated Euler output with BROAD's quaternion metric), computed in double, w >= 0.
[[nodiscard]] Quatf enu_quat_from_euler_deg(const Vec3f& euler_deg, NavFrame frame) noexcept;

}  // namespace ahrs::core
