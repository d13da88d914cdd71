#include "ahrs/firmware/tools/evaluation.hpp"
#include "ahrs/firmware/tools/progress.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <thread>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/estimator_registry.hpp"

namespace ahrs::firmware::tools {
namespace {

// Every row of `data` through a RowRunner.
bool run_once(const io::ReplayData& data, const core::EstimatorParams& params, const RunOptions& opt, RunResult& r,
              std::string& error) {
  bool hold = false;
  if (!io::recording_mag_hold(data, hold, error)) return false;
  RowRunner runner(params, opt, data.has_ref && data.has_moving, hold);
  const std::size_t n = opt.max_samples != 0 ? std::min(opt.max_samples, data.rows.size()) : data.rows.size();
  const std::size_t step = std::max<std::size_t>(1, n / 50);
  for (std::size_t i = 0; i < n; ++i) {
    if (!runner.step(data.rows[i], error)) return false;
    if (opt.progress && (i % step == 0 || i + 1 == n)) opt.progress(i + 1, n);
  }
  return runner.finish(data.path, r, error);
}

}  // namespace

RowRunner::RowRunner(const core::EstimatorParams& params, const RunOptions& options, bool scored, bool mag_hold)
    : params_(params), opt_(options), scored_(scored), est_(params) {
  r_.params = params;
  // The recording's own frame (identity mount), its magnetometer policy.
  core::ConditionerConfig cc;
  cc.mag_hold = mag_hold;
  cc.calibration = options.calibration;
  // The file reader refuses what the conditioner would (a singular matrix, a non-finite value) first;
  // should one come through anyway, the identity is used rather than a half-configured conditioner.
  if (*conditioner_.configure(cc) != '\0') {
    cc.calibration = core::Calibration{};
    (void)conditioner_.configure(cc);
  }
  if (options.learn_mag) {
    learner_ = std::make_unique<core::MagLearner>();
    if (*learner_->configure(core::MagLearnerParams{}, cc.calibration, 0.0f) != '\0') learner_.reset();
  }
}

bool RowRunner::step(const io::ReplayRow& row, std::string& error) {
  const std::size_t i = i_++;
  if (i == 0) t0_ = row.t_s;
  core::ConditionedSample cs;
  if (conditioner_.condition(io::sensor_sample(row), cs) != core::Conditioned::Step) {
    error = "row " + std::to_string(i + 1) + ": t_s " + std::to_string(row.t_s) +
            " s is within 1 ns of the previous row's";
    return false;
  }
  const core::NavFrame frame = params_.ekf.frame;
  const core::Output o = est_.step(cs.in);
  if (learner_) {
    const core::SensorSample raw = io::sensor_sample(row);
    learner_->step(row.t_s - t0_, cs.first ? 0.0f : cs.in.dt_s, raw.mag_uT, raw.mag == core::MagState::Fresh,
                   raw.acc_ms2, raw.gyr_rads, o.flags);
    core::Vec3f off{};
    core::Mat3f m{};
    if (learner_->take_update(off, m) && conditioner_.set_mag_calibration(off, m)) ++r_.mag_accepted;
  }
  for (std::size_t b = 0; b < r_.flag_counts.size(); ++b)
    if ((o.flags & (1u << b)) != 0) ++r_.flag_counts[b];
  const bool init = (o.flags & core::kFlagInitialising) != 0;
  if (init) ++r_.initialising;
  if (!init) {
    const core::Vec3f p = core::compensator_p(params_.comp, o.psi_deg, o.psi_int_degs);
    for (std::size_t c = 0; c < 3; ++c) p_sum_[c] += static_cast<double>(p[c]);
    ++p_n_;
  }
  if (opt_.estimates != nullptr && (opt_.estimates_every <= 1 || i % opt_.estimates_every == 0) &&
      !opt_.estimates->write_row(row.t_s, o)) {
    error = "cannot write the estimate file (disk full?) at row " + std::to_string(i + 1);
    return false;
  }
  if (opt_.on_row && !opt_.on_row(i, row, o)) {
    error = "cannot write the plot data (disk full?) at row " + std::to_string(i + 1);
    return false;
  }
  if (!scored_) return true;
  const bool moving = row.moving == 1;
  r_.raw.add(o.q, o.euler_deg, row.ref_q, moving, frame);
  if (opt_.placebo != nullptr) {
    const double t = row.t_s - t0_;
    core::Vec3f e{};
    for (std::size_t c = 0; c < 3; ++c) {
      const auto& k = (*opt_.placebo)[c];
      e[c] = static_cast<float>(core::wrap_deg(static_cast<double>(o.euler_deg[c]) - (k[0] * t + k[1] * t * t + k[2])));
    }
    r_.comp.add(core::enu_quat_from_euler_deg(e, frame), e, row.ref_q, moving, frame);
  } else if (params_.kind == core::EstimatorKind::EkfComp) {
    r_.comp.add(core::enu_quat_from_euler_deg(o.euler_comp_deg, frame), o.euler_comp_deg, row.ref_q, moving, frame);
  } else {
    r_.comp.add(o.q, o.euler_deg, row.ref_q, moving, frame);
  }
  if (opt_.collect_fit && moving && core::all_finite(row.ref_q)) {
    core::Vec3d e{};
    if (core::euler_error_deg(o.euler_deg, row.ref_q, frame, e)) {
      const double t = row.t_s - t0_;
      for (std::size_t c = 0; c < 3; ++c) {
        r_.fit[c].add({static_cast<double>(o.psi_deg[c]), static_cast<double>(o.psi_int_degs[c]), 1.0}, e[c]);
        r_.fit_time[c].add({t, t * t, 1.0}, e[c]);
      }
    }
  }
  return true;
}

bool RowRunner::finish(const std::string& path, RunResult& out, std::string& error) {
  r_.samples = i_;
  if (learner_) r_.mag_status = learner_->status();
  if (p_n_ != 0)
    for (std::size_t c = 0; c < 3; ++c) r_.p_mean[c] = p_sum_[c] / static_cast<double>(p_n_);
  out = r_;
  if (r_.raw.estimate_nan() != 0 || r_.comp.estimate_nan() != 0) {
    error = path + ": " + std::to_string(std::max(r_.raw.estimate_nan(), r_.comp.estimate_nan())) +
            " scored samples have a non-finite estimate";
    return false;
  }
  return true;
}

bool run_estimator(const io::ReplayData& data, const core::EstimatorParams& params, const RunOptions& options,
                   RunResult& result, std::string& error) {
  if (params.kind == core::EstimatorKind::EkfComp && params.comp.regulator == core::Regulator::Offline) {
    // Eq. 28: eps = -(1/N) sum p over the whole record, then the same record again with it.
    core::EstimatorParams first = params;
    first.comp.regulator = core::Regulator::Fixed;
    first.comp.eps_deg = {0.0f, 0.0f, 0.0f};
    RunOptions quiet = options;
    quiet.estimates = nullptr;
    quiet.on_row = nullptr;
    quiet.collect_fit = false;
    RunResult r1;
    if (!run_once(data, first, quiet, r1, error)) return false;
    core::EstimatorParams second = first;
    for (std::size_t c = 0; c < 3; ++c) second.comp.eps_deg[c] = static_cast<float>(-r1.p_mean[c]);
    return run_once(data, second, options, result, error);
  }
  return run_once(data, params, options, result, error);
}

void parallel_for(std::size_t n, unsigned threads, const std::function<void(std::size_t)>& fn) {
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  threads = static_cast<unsigned>(std::min<std::size_t>(threads, n));
  if (threads <= 1) {
    for (std::size_t i = 0; i < n; ++i) fn(i);
    return;
  }
  std::atomic<std::size_t> next{0};
  std::vector<std::thread> pool;
  pool.reserve(threads);
  for (unsigned t = 0; t < threads; ++t)
    pool.emplace_back([&] {
      for (std::size_t i = next++; i < n; i = next++) fn(i);
    });
  for (auto& th : pool) th.join();
}

bool load_all(const std::vector<std::string>& paths, std::vector<io::ReplayData>& out, const io::ReadOptions& options,
              unsigned threads, bool quiet, std::string& error) {
  out.assign(paths.size(), io::ReplayData{});
  std::vector<std::string> errors(paths.size());
  std::vector<char> ok(paths.size(), 0);
  Progress progress("load", paths.size(), quiet);
  parallel_for(paths.size(), threads, [&](std::size_t i) {
    ok[i] = io::read_replay_csv(paths[i], out[i], errors[i], options) ? 1 : 0;
    progress.step(paths[i] + ": " + std::to_string(out[i].rows.size()) + " rows");
  });
  progress.finish();
  for (std::size_t i = 0; i < paths.size(); ++i) {
    if (!ok[i]) {
      error = errors[i];
      return false;
    }
    if (!quiet)
      for (const auto& w : out[i].warnings) std::fprintf(stderr, "warning: %s\n", w.text.c_str());
  }
  return true;
}

bool load_scored(const std::vector<std::string>& paths, std::vector<io::ReplayData>& out, std::size_t max_rows,
                 unsigned threads, bool quiet, std::string& error) {
  io::ReadOptions ro;
  ro.max_rows = max_rows;
  ro.require_reference = true;
  if (!load_all(paths, out, ro, threads, quiet, error)) return false;
  for (const auto& d : out)
    if (!d.has_moving) {
      error = d.path + ": no `moving` column: cannot be scored";
      return false;
    }
  return true;
}

bool expand_inputs(const std::vector<std::string>& args, std::vector<std::string>& files, std::string& error) {
  namespace fs = std::filesystem;
  files.clear();
  for (const std::string& a : args) {
    std::error_code ec;
    if (fs::is_directory(a, ec)) {
      std::vector<std::string> found;
      for (const auto& e : fs::directory_iterator(a, ec)) {
        const std::string name = e.path().filename().string();
        auto ends = [&](const std::string& s) {
          return name.size() > s.size() && name.compare(name.size() - s.size(), s.size(), s) == 0;
        };
        if (e.is_regular_file() && (ends(".csv") || ends(".csv.gz"))) found.push_back(e.path().string());
      }
      if (ec) {
        error = a + ": cannot list: " + ec.message();
        return false;
      }
      if (found.empty()) {
        error = a + ": no .csv or .csv.gz files in this folder";
        return false;
      }
      std::sort(found.begin(), found.end());
      files.insert(files.end(), found.begin(), found.end());
    } else if (fs::exists(a, ec)) {
      files.push_back(a);
    } else {
      error = a + ": no such file or folder";
      return false;
    }
  }
  if (files.empty()) {
    error = "no input files";
    return false;
  }
  return true;
}

bool fit_compensator(const std::array<core::LeastSquares3, 3>& fit, core::CompensatorParams& comp,
                     std::string& error) {
  static const char* const kChannel[3] = {"roll", "pitch", "yaw"};
  for (std::size_t c = 0; c < 3; ++c) {
    core::LeastSquares3::Vec b{};
    if (!fit[c].solve(b)) {
      error = std::string("least squares for the ") + kChannel[c] + " channel is singular (" +
              std::to_string(fit[c].count()) + " scored samples; Psi constant or too few samples)";
      return false;
    }
    comp.kp[c] = static_cast<float>(b[0]);
    comp.ki[c] = static_cast<float>(b[1]);
    comp.eps_deg[c] = static_cast<float>(b[2]);  // u = p + eps is fitted to e
  }
  comp.regulator = core::Regulator::Fixed;
  return true;
}

std::string trial_name(const io::ReplayInfo& d) {
  if (const std::string* s = d.meta("source")) {
    std::string v = *s;
    if (v.rfind("BROAD ", 0) == 0) v = v.substr(6);
    const std::size_t sp = v.find(' ');
    if (sp != std::string::npos) v = v.substr(0, sp);
    if (!v.empty()) return v;
  }
  std::string name = std::filesystem::path(d.path).filename().string();
  for (const char* ext : {".gz", ".csv"}) {
    const std::string e(ext);
    if (name.size() > e.size() && name.compare(name.size() - e.size(), e.size(), e) == 0)
      name.resize(name.size() - e.size());
  }
  return name;
}

}  // namespace ahrs::firmware::tools

namespace ahrs::firmware::tools {

namespace {
core::EstimatorParams ekf_pass_params(const core::EstimatorParams& base) {
  core::EstimatorParams p = base;
  if (base.kind == core::EstimatorKind::Robust) return p;  // no compensator on top of it
  p.kind = core::EstimatorKind::EkfComp;  // Psi and its integral are needed for the fit
  p.comp.kp = {0.0f, 0.0f, 0.0f};
  p.comp.ki = {0.0f, 0.0f, 0.0f};
  p.comp.eps_deg = {0.0f, 0.0f, 0.0f};
  p.comp.regulator = core::Regulator::Fixed;
  return p;
}
}  // namespace

namespace {
using Fits = std::array<core::LeastSquares3, 3>;

// The first failure of a parallel pass into error.
bool all_ok(const std::vector<char>& ok, const std::vector<std::string>& errs, std::string& error) {
  for (std::size_t i = 0; i < ok.size(); ++i)
    if (!ok[i]) {
      error = errs[i];
      return false;
    }
  return true;
}

// The first pass: the estimator over every file, collecting the fit sums.
bool ekf_pass(const std::vector<io::ReplayData>& data, const core::EstimatorParams& p1, const SetEvalOptions& o,
              std::vector<FileEval>& out, std::string& error) {
  const std::size_t n = data.size();
  std::vector<std::string> errs(n);
  std::vector<char> ok(n, 1);
  Progress progress("estimate", n, o.quiet);
  parallel_for(n, o.threads, [&](std::size_t i) {
    RunOptions ro;
    ro.max_samples = o.max_samples;
    ro.collect_fit = true;
    ro.calibration = o.calibration;
    ro.learn_mag = o.learn_mag;
    out[i].trial = trial_name(data[i]);
    if (!data[i].has_ref || !data[i].has_moving) {
      errs[i] = data[i].path + ": no ref_q*/moving columns: cannot be scored";
      ok[i] = 0;
      return;
    }
    ok[i] = run_estimator(data[i], p1, ro, out[i].ekf, errs[i]) ? 1 : 0;
    progress.step(out[i].trial);
  });
  progress.finish();
  return all_ok(ok, errs, error);
}

// The placebo regressors [t, t^2, 1] of one file, fitted in-sample and on the other files.
bool placebo_runs(const io::ReplayData& d, const core::EstimatorParams& p1, const RunOptions& ro,
                  const Fits& all_time, std::size_t n, FileEval& f, std::string& err) {
  Fits others_t = all_time;
  std::array<core::LeastSquares3::Vec, 3> kin{}, kcv{};
  for (std::size_t c = 0; c < 3; ++c) {
    others_t[c].subtract(f.ekf.fit_time[c]);
    if (!f.ekf.fit_time[c].solve(kin[c]) || (n >= 2 && !others_t[c].solve(kcv[c]))) {
      err = f.trial + ": placebo fit is singular";
      return false;
    }
  }
  RunOptions rp = ro;
  rp.placebo = &kin;
  if (!run_estimator(d, p1, rp, f.placebo_in, err)) return false;
  rp.placebo = &kcv;
  return !(n >= 2 && !run_estimator(d, p1, rp, f.placebo_cv, err));
}

// One file with the compensator: gains fitted in-sample and on the other files (n >= 2), run.
bool compensate_file(const io::ReplayData& d, const core::EstimatorParams& base, const core::EstimatorParams& p1,
                     const SetEvalOptions& o, const Fits& all, const Fits& all_time, std::size_t n, FileEval& f,
                     std::string& err) {
  RunOptions ro;
  ro.max_samples = o.max_samples;
  ro.calibration = o.calibration;
  ro.learn_mag = o.learn_mag;
  Fits others = all;
  for (std::size_t c = 0; c < 3; ++c) others[c].subtract(f.ekf.fit[c]);
  f.gains_in = base.comp;
  f.gains_cv = base.comp;
  std::string e;
  if (!fit_compensator(f.ekf.fit, f.gains_in, e)) {
    err = f.trial + ": in-sample fit: " + e;
    return false;
  }
  if (n >= 2 && !fit_compensator(others, f.gains_cv, e)) {
    err = f.trial + ": leave-one-out fit: " + e;
    return false;
  }
  core::EstimatorParams pin = base, pcv = base;
  pin.kind = pcv.kind = core::EstimatorKind::EkfComp;
  pin.comp = f.gains_in;
  pcv.comp = f.gains_cv;
  pin.comp.regulator = pcv.comp.regulator = o.regulator;
  if (!run_estimator(d, pin, ro, f.in_sample, err)) return false;
  if (n >= 2 && !run_estimator(d, pcv, ro, f.cv, err)) return false;
  return !o.placebo || placebo_runs(d, p1, ro, all_time, n, f, err);
}
}  // namespace

bool evaluate_set(const std::vector<io::ReplayData>& data, const core::EstimatorParams& base, const SetEvalOptions& o,
                  std::vector<FileEval>& out, core::CompensatorParams& pooled, std::string& error) {
  const std::size_t n = data.size();
  out.assign(n, FileEval{});
  const core::EstimatorParams p1 = ekf_pass_params(base);
  if (!ekf_pass(data, p1, o, out, error)) return false;
  Fits all{}, all_time{};
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t c = 0; c < 3; ++c) {
      all[c].merge(out[i].ekf.fit[c]);
      all_time[c].merge(out[i].ekf.fit_time[c]);
    }
  pooled = base.comp;
  if (base.kind == core::EstimatorKind::Robust) return true;  // no Psi: nothing to fit
  if (!fit_compensator(all, pooled, error)) {
    error = "pooled fit over " + std::to_string(n) + " files: " + error;
    return false;
  }
  if (!o.compensate) return true;
  std::vector<std::string> errs(n);
  std::vector<char> ok(n, 1);
  Progress progress("compensator", n, o.quiet);
  parallel_for(n, o.threads, [&](std::size_t i) {
    if (!compensate_file(data[i], base, p1, o, all, all_time, n, out[i], errs[i])) {
      ok[i] = 0;
      return;
    }
    progress.step(out[i].trial);
  });
  progress.finish();
  return all_ok(ok, errs, error);
}

bool mean_rmse(const std::vector<const io::ReplayData*>& data, const core::EstimatorParams& base, unsigned threads,
               std::size_t max_samples, MeanRmse& out, std::string& error, const core::Calibration& calibration) {
  const std::size_t n = data.size();
  std::vector<double> t(n, 0.0), in(n, 0.0);
  std::vector<std::string> errs(n);
  std::vector<char> ok(n, 1);
  core::EstimatorParams p = base;
  if (p.kind == core::EstimatorKind::EkfComp) p.kind = core::EstimatorKind::Ekf;  // the EKF's own error
  parallel_for(n, threads, [&](std::size_t i) {
    RunOptions ro;
    ro.max_samples = max_samples;
    ro.calibration = calibration;
    RunResult r;
    ok[i] = run_estimator(*data[i], p, ro, r, errs[i]) ? 1 : 0;
    t[i] = r.raw.broad().total_deg;
    in[i] = r.raw.broad().inclination_deg;
  });
  out = MeanRmse{};
  double st = 0.0, si = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!ok[i]) {
      error = errs[i];
      return false;
    }
    st += t[i];
    si += in[i];
  }
  out.total_deg = n != 0 ? st / static_cast<double>(n) : 0.0;
  out.inclination_deg = n != 0 ? si / static_cast<double>(n) : 0.0;
  out.per_file_total_deg = t;
  return true;
}

bool mean_total_rmse(const std::vector<const io::ReplayData*>& data, const core::EstimatorParams& base, unsigned threads,
                     std::size_t max_samples, double& cost, std::string& error) {
  MeanRmse m;
  if (!mean_rmse(data, base, threads, max_samples, m, error)) return false;
  cost = m.total_deg;
  return true;
}

}  // namespace ahrs::firmware::tools
