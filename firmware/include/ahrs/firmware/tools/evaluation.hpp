// Running the estimator over a loaded recording and scoring it: the engine of `ahrs replay`,
// `ahrs tune` and `ahrs eval` (tools only; start-up heap is fine here, the per-sample loop itself
// allocates nothing).
#pragma once

#include <array>
#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/lsq.hpp"
#include "ahrs/core/mag_learner.hpp"
#include "ahrs/core/metrics.hpp"
#include "ahrs/core/sample_conditioner.hpp"
#include "ahrs/firmware/io/csv_writers.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"

namespace ahrs::firmware::tools {

struct RunOptions {
  std::size_t max_samples = 0;                  // 0 = every row
  io::EstimateCsvWriter* estimates = nullptr;       // optional per-row output
  std::size_t estimates_every = 1;              // write every N-th row only (row 0, N, 2N, ...)
  std::function<void(std::size_t done, std::size_t total)> progress;  // called every ~2 % of rows
  bool collect_fit = false;                     // fill RunResult::fit and RunResult::fit_time
  // Placebo (METHOD.md section 10): when set, RunResult::comp scores Theta_EKF - u(t) with
  // u_c = a t + b t^2 + c, t from the first row [s], per channel {a, b, c}, instead of the estimator's
  // compensated output.
  const std::array<core::LeastSquares3::Vec, 3>* placebo = nullptr;
  // Sensor corrections (a calibration file's, `--calibration`) the conditioner applies to every row
  // before the estimator; the identity by default.
  core::Calibration calibration{};
  // `ahrs eval --learn-mag`: core::MagLearner runs on the rows (as in `ahrs run --learn-calibration`,
  // starting from `calibration`) and its accepted fits correct the following rows.
  bool learn_mag = false;
  // Called for every row once the estimator has stepped it (i: 0-based row index): the per-row data
  // of the plots (tools/plot.hpp). Returning false ends the run with a write error.
  std::function<bool(std::size_t i, const io::ReplayRow& row, const core::Output& out)> on_row;
};

struct RunResult {
  core::AccuracyMetric raw;   // EKF output (Output::q and Output::euler_deg)
  core::AccuracyMetric comp;  // compensated Euler angles (as a quaternion for BROAD's metric)
  // Per channel (roll, pitch, yaw): least squares of the raw wrapped Euler error on
  // [Psi, integral Psi, 1] over the scored rows (only with RunOptions::collect_fit).
  std::array<core::LeastSquares3, 3> fit{};
  std::array<core::LeastSquares3, 3> fit_time{};  // the same error on the placebo [t, t^2, 1]
  core::Vec3d p_mean{};           // mean of p = kp o Psi + ki o I over the initialised rows (Eq. 28)
  std::size_t samples = 0;
  std::size_t initialising = 0;   // rows with kFlagInitialising
  std::array<std::size_t, core::kOutputFlagCount> flag_counts{};  // rows with OutputFlag bit i set
  std::uint32_t mag_accepted = 0;       // RunOptions::learn_mag: fits the learner accepted
  core::MagLearnerStatus mag_status{};  // ... and its state at the last row
  core::EstimatorParams params{}; // what was actually run (after the offline regulator's pass)
};

// One estimator run fed row by row, the metrics accumulated as the rows come (no row is kept):
// run_estimator's engine and `ahrs replay`'s streaming loop. The estimator input is built by
// core::SampleConditioner in the recording's own frame, with options.calibration, the magnetometer
// policy `mag_hold` (the recording's, io::recording_mag_hold). `scored`: the recording has ref_q* and moving columns.
class RowRunner {
 public:
  RowRunner(const core::EstimatorParams& params, const RunOptions& options, bool scored, bool mag_hold);
  // One row (the i-th, 0-based, in file order). False with `error` (the estimate file cannot be
  // written, a time step under 1 ns).
  [[nodiscard]] bool step(const io::ReplayRow& row, std::string& error);
  // The result; false with `error` ("path: ...") when a scored sample has a non-finite estimate.
  [[nodiscard]] bool finish(const std::string& path, RunResult& out, std::string& error);

 private:
  core::EstimatorParams params_;
  const RunOptions& opt_;
  bool scored_;
  core::AnyEstimator est_;
  core::SampleConditioner conditioner_;
  std::unique_ptr<core::MagLearner> learner_;  // RunOptions::learn_mag
  RunResult r_;
  core::Vec3d p_sum_{};
  std::size_t p_n_ = 0;
  std::size_t i_ = 0;
  double t0_ = 0.0;
};

// Runs `params` over `data` (the magnetometer policy from its metadata). Regulator::Offline runs two passes (the first finds -mean(p), the
// second applies it as a fixed eps). Returns false with `error` when the output has a non-finite
// estimate on a scored sample or the estimate file cannot be written.
[[nodiscard]] bool run_estimator(const io::ReplayData& data, const core::EstimatorParams& params,
                                 const RunOptions& options, RunResult& result, std::string& error);

// Runs fn(i) for i in [0, n) on `threads` threads (0 = hardware concurrency, at most n).
void parallel_for(std::size_t n, unsigned threads, const std::function<void(std::size_t)>& fn);

// Loads every file (in parallel). Returns false with the first error.
[[nodiscard]] bool load_all(const std::vector<std::string>& paths, std::vector<io::ReplayData>& out,
                            const io::ReadOptions& options, unsigned threads, bool quiet, std::string& error);
// load_all for scoring (tune, eval): a reference and a `moving` column required in every file;
// max_rows as ReadOptions::max_rows.
[[nodiscard]] bool load_scored(const std::vector<std::string>& paths, std::vector<io::ReplayData>& out,
                               std::size_t max_rows, unsigned threads, bool quiet, std::string& error);

// The files of a folder ending in .csv or .csv.gz, sorted; or the arguments themselves when they
// are files. Returns false with `error` when a path is missing or a folder has no such file.
[[nodiscard]] bool expand_inputs(const std::vector<std::string>& args, std::vector<std::string>& files,
                                 std::string& error);

// Fits the compensator (kp, ki, eps per channel) from accumulated least squares; regulator Fixed.
// Returns false with `error` if a channel is singular.
[[nodiscard]] bool fit_compensator(const std::array<core::LeastSquares3, 3>& fit, core::CompensatorParams& comp,
                                   std::string& error);

// Short name of a recording for tables: the `source` metadata without "BROAD ", else the file name.
[[nodiscard]] std::string trial_name(const io::ReplayInfo& d);

// ---- the compensator's evaluation over a set of files (ahrs tune --cross-validate, ahrs eval) ----

struct FileEval {
  std::string trial;
  RunResult ekf;        // the EKF alone (base EKF parameters)
  RunResult in_sample;  // compensator fitted on this file only (what the paper does)
  RunResult cv;         // compensator fitted on all the other files (leave-one-file-out)
  RunResult placebo_in; // placebo fit on [t, t^2, 1], same file (only with SetEvalOptions::placebo)
  RunResult placebo_cv; // placebo fit on the other files
  core::CompensatorParams gains_in{};
  core::CompensatorParams gains_cv{};
};

struct SetEvalOptions {
  unsigned threads = 0;
  bool quiet = false;
  std::size_t max_samples = 0;
  bool compensate = true;  // false: only the EKF pass
  bool placebo = false;    // also the placebo fit on [t, t^2, 1] (in-sample and leave-one-out)
  // Regulator of the evaluated compensator: Fixed uses the fitted eps; Running / Offline replace it.
  core::Regulator regulator = core::Regulator::Fixed;
  core::Calibration calibration{};  // applied to every file's rows (RunOptions::calibration)
  bool learn_mag = false;           // RunOptions::learn_mag
};

// Pass 1: the EKF (base.ekf) over every file, collecting the per-file least squares. Pass 2 (if
// options.compensate and there are >= 2 files): per file the in-sample and the leave-one-out fits
// applied through the estimator. `pooled` receives the fit over all files. Deterministic for any
// thread count (each file is independent; sums are taken in file order).
[[nodiscard]] bool evaluate_set(const std::vector<io::ReplayData>& data, const core::EstimatorParams& base,
                                const SetEvalOptions& options, std::vector<FileEval>& out,
                                core::CompensatorParams& pooled, std::string& error);

// Means over files of the raw estimate's BROAD total and inclination RMSE (ekf+comp runs as ekf:
// the EKF's own error), and the per-file totals, in file order. The cost of the parameter searches
// and the rows of `ahrs eval --ablation`.
struct MeanRmse {
  double total_deg = 0.0;
  double inclination_deg = 0.0;
  std::vector<double> per_file_total_deg;
};
[[nodiscard]] bool mean_rmse(const std::vector<const io::ReplayData*>& data, const core::EstimatorParams& base,
                             unsigned threads, std::size_t max_samples, MeanRmse& out, std::string& error,
                             const core::Calibration& calibration = core::Calibration{});
// mean_rmse's total only (the cost of the EKF search).
[[nodiscard]] bool mean_total_rmse(const std::vector<const io::ReplayData*>& data, const core::EstimatorParams& base,
                                   unsigned threads, std::size_t max_samples, double& cost, std::string& error);

}  // namespace ahrs::firmware::tools
