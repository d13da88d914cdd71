// Calibration fits (off the hot path: they may allocate): gyro bias from a rest period,
// accelerometer offset and scale from static poses, magnetometer hard and soft iron from a free
// rotation. Their results fill core::Calibration (sample_conditioner.hpp), which the conditioner
// applies allocation-free:
//   gyr = gyr_raw - gyro_bias;  acc = acc_matrix (acc_raw - acc_offset);  mag = mag_matrix (mag_raw - mag_offset)
//
// Every fit says whether it succeeded and, when it refuses, why (in `reason`, for the user).
#pragma once

#include <array>
#include <cstdint>
#include <cstddef>
#include <string>
#include <vector>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/rotation.hpp"

namespace ahrs::core {

// ---- gyro bias from a rest period -------------------------------------------------------------

struct RestFitOptions {
  double max_gyr_std_rads = 0.02;  // per-axis standard deviation above this: the device moved
  double max_acc_std_ms2 = 0.1;    // per-axis standard deviation of the specific force
  std::size_t min_samples = 200;   // at least this many samples (1 s at 200 Hz)
};

struct GyroBiasFit {
  bool ok = false;
  Vec3f bias_rads{};        // mean gyro rate over the rest period
  double gyr_std_rads = 0;  // largest per-axis standard deviation of the gyro
  double acc_std_ms2 = 0;   // largest per-axis standard deviation of the accelerometer
  double acc_norm_ms2 = 0;  // |mean specific force| (about 9.81 at rest)
  std::size_t n = 0;
  std::string reason;       // why the fit was refused (empty when ok)
};

// Accumulates samples of a rest period (Welford, double) and fits the bias.
class RestAccumulator {
 public:
  void add(const Vec3f& gyr_rads, const Vec3f& acc_ms2) noexcept;
  [[nodiscard]] GyroBiasFit fit(const RestFitOptions& opt = {}) const;
  [[nodiscard]] std::size_t count() const noexcept { return n_; }

 private:
  std::size_t n_ = 0;
  std::array<double, 6> mean_{};
  std::array<double, 6> m2_{};
};

// ---- ellipsoid fit -------------------------------------------------------------------------------

struct EllipsoidFit {
  bool ok = false;
  Vec3f offset{};             // centre of the ellipsoid (hard iron / accelerometer offset)
  Mat3f matrix{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};  // symmetric: maps (v - offset) onto the sphere
  double radius = 0;          // |matrix (v - offset)| after the fit (the field norm; g for the accelerometer)
  double residual_rms = 0;    // RMS of |matrix (v - offset)| - radius over the points
  double coverage = 0;        // fraction of the direction bins (kCoverageBins over the sphere) seen
  std::size_t n = 0;
  std::string reason;         // why the fit was refused (empty when ok)
};

// Number of equal-area direction bins used for EllipsoidFit::coverage (12 longitude x 8 latitude
// bands of equal height in z).
inline constexpr std::size_t kCoverageBins = 96;

// The fraction of kCoverageBins that the directions of `v - offset` fall into.
[[nodiscard]] double direction_coverage(const std::vector<Vec3d>& points, const Vec3d& offset);

struct MagFitOptions {
  double min_coverage = 0.5;        // refuse below (a free rotation over most of the sphere)
  std::size_t min_points = 100;
  double max_residual_ratio = 0.05; // refuse when residual_rms > this x radius
};

// Hard iron + symmetric soft iron from magnetometer samples of a free rotation: the general
// quadric through the points (least squares), its centre and shape. The matrix has determinant 1
// (it corrects the shape, not the size), so `radius` is the field norm after the fit.
[[nodiscard]] EllipsoidFit fit_magnetometer(const std::vector<Vec3d>& points, const MagFitOptions& opt = {});

// ---- the quadric normal equations (shared by fit_magnetometer and the online MagLearner) ---------

// What solve_quadric fits through the accumulated points u (centred and scaled by the caller):
//   Ellipsoid  u^T Q u + 2 g^T u = 1, Q symmetric (9 unknowns: hard and soft iron)
//   Diagonal   the same with Q diagonal (6 unknowns)
//   Sphere     a |u|^2 + 2 g^T u = 1 (4 unknowns: a hard iron, no shape)
//   Circle     a (x^2 + y^2) + 2 (gx x + gy y) = 1 (3 unknowns: the centre in the x-y plane only,
//              for a field that turns about z; the caller puts z along the vertical)
enum class QuadricModel : std::uint8_t { Ellipsoid, Diagonal, Sphere, Circle };

// Accumulated normal equations of the Ellipsoid design [x^2, y^2, z^2, 2xy, 2xz, 2yz, 2x, 2y, 2z]
// = 1 (double, fixed size, allocation-free): every model's equations are a projection of these.
class QuadricNormals {
 public:
  static constexpr std::size_t kTerms = 9;
  void add(const Vec3d& u) noexcept;
  void clear() noexcept { *this = QuadricNormals{}; }
  [[nodiscard]] std::size_t count() const noexcept { return n_; }
  [[nodiscard]] const std::array<double, kTerms * kTerms>& ata() const noexcept { return ata_; }
  [[nodiscard]] const std::array<double, kTerms>& atb() const noexcept { return atb_; }

 private:
  std::array<double, kTerms * kTerms> ata_{};  // row-major
  std::array<double, kTerms> atb_{};
  std::size_t n_ = 0;
};

// The centre `uo` and shape `m` of the model through the accumulated points: m (u - uo) lies on the
// unit sphere (Circle: uo[2] = 0 and m = the scale of the x-y circle times the identity). nullptr
// on success, else why not (a static message): singular equations (the points lie on a plane or a
// curve), a degenerate quadric, not an ellipsoid, or a non-finite result. Allocation-free.
[[nodiscard]] const char* solve_quadric(const QuadricNormals& nq, QuadricModel model, Vec3d& uo,
                                        Mat3d& m) noexcept;

// The kCoverageBins direction bin of `d` (as direction_coverage counts it); kCoverageBins when d is
// zero or not finite.
[[nodiscard]] std::size_t direction_bin(const Vec3d& d) noexcept;

// ---- accelerometer from static poses -------------------------------------------------------------

struct AccelFitOptions {
  double gravity_ms2 = 9.80665;
  std::size_t min_poses = 6;
  std::size_t full_matrix_poses = 12;  // from this many poses on, cross-axis terms are fitted too
  double min_pose_angle_deg = 20.0;    // two poses closer than this count as one
  double max_residual_ms2 = 0.1;       // refuse when the RMS residual is larger
};

// Offset and scale (diagonal with fewer than full_matrix_poses poses; symmetric with them) such that
// |matrix (pose - offset)| = g for every pose mean. Refuses poses that are too few or not distinct
// enough: at least min_poses directions min_pose_angle_deg apart, each axis seen pointing both up
// and down (|component| > g/2).
[[nodiscard]] EllipsoidFit fit_accelerometer(const std::vector<Vec3d>& pose_means, const AccelFitOptions& opt = {});

// Finds static poses in a stream of samples: a pose is a run of at least `min_samples` samples
// with |gyro| below `max_gyr_rads` whose specific force stays within `max_acc_dev_ms2` of the run's
// first sample; its mean is kept when it is at least min_pose_angle_deg from every pose kept.
class PoseCollector {
 public:
  struct Options {
    double max_gyr_rads = 0.05;
    double max_acc_dev_ms2 = 0.3;
    std::size_t min_samples = 200;
    double min_pose_angle_deg = 20.0;
  };
  PoseCollector() = default;
  explicit PoseCollector(const Options& o) : opt_(o) {}
  // True when this sample completed a new distinct pose.
  bool add(const Vec3f& gyr_rads, const Vec3f& acc_ms2);
  // Ends the current run (e.g. at the end of a recording); true when it made a new pose.
  bool finish();
  [[nodiscard]] const std::vector<Vec3d>& poses() const noexcept { return poses_; }

 private:
  bool close_run();
  Options opt_{};
  std::vector<Vec3d> poses_;
  Vec3d first_{};
  Vec3d sum_{};
  std::size_t run_ = 0;
  bool committed_ = false;  // the current run was already kept as a pose
};

}  // namespace ahrs::core
