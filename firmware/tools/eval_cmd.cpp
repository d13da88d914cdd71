// ahrs eval DIR|FILES... [--estimator ekf|ekf+comp] [--params FILE] [--regulator R] [--markdown] [--json]
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/robust_estimator.hpp"
#include "ahrs/firmware/commands.hpp"
#include "ahrs/firmware/tools/evaluation.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/tools/report.hpp"

namespace ahrs::firmware {
namespace tools {
bool resolve_params(const std::string& params_path, const std::string& estimator, const std::string& regulator,
                    core::EstimatorParams& p, std::string& source, std::string& error);

namespace {
struct Row {
  core::BroadRmse b;
  core::EulerRmse e;
};
Row row(const core::AccuracyMetric& m) { return {m.broad(), m.euler()}; }

void add(Row& acc, const Row& r) {
  acc.b.total_deg += r.b.total_deg;
  acc.b.heading_deg += r.b.heading_deg;
  acc.b.inclination_deg += r.b.inclination_deg;
  for (std::size_t c = 0; c < 3; ++c) acc.e.rpy_deg[c] += r.e.rpy_deg[c];
}
Row scale(Row r, double k) {
  r.b.total_deg *= k;
  r.b.heading_deg *= k;
  r.b.inclination_deg *= k;
  for (double& v : r.e.rpy_deg) v *= k;
  return r;
}
void print_row(const char* label, const Row& r) {
  std::printf("  %-22s %7s %7s %7s   %7s %7s %7s\n", label, fmt(r.b.total_deg).c_str(), fmt(r.b.heading_deg).c_str(),
              fmt(r.b.inclination_deg).c_str(), fmt(r.e.rpy_deg[0]).c_str(), fmt(r.e.rpy_deg[1]).c_str(),
              fmt(r.e.rpy_deg[2]).c_str());
}
std::string cell(const Row& r) {
  return fmt(r.b.total_deg, 2) + " / " + fmt(r.b.heading_deg, 2) + " / " + fmt(r.b.inclination_deg, 2);
}
std::string cell_euler(const Row& r) {
  return fmt(r.e.rpy_deg[0], 2) + " / " + fmt(r.e.rpy_deg[1], 2) + " / " + fmt(r.e.rpy_deg[2], 2);
}
std::string pct(double after, double before) {
  char b[32];
  std::snprintf(b, sizeof b, "%+.1f %%", 100.0 * (after - before) / before);
  return b;
}
std::string jrow(const Row& r) {
  auto n = [](double v) { return fmt(v, 6) == "nan" ? std::string("null") : fmt(v, 6); };
  return "{\"total_deg\":" + n(r.b.total_deg) + ",\"heading_deg\":" + n(r.b.heading_deg) + ",\"inclination_deg\":" +
         n(r.b.inclination_deg) + ",\"roll_deg\":" + n(r.e.rpy_deg[0]) + ",\"pitch_deg\":" + n(r.e.rpy_deg[1]) +
         ",\"yaw_deg\":" + n(r.e.rpy_deg[2]) + "}";
}
}  // namespace
}  // namespace tools

int cmd_eval(int argc, char** argv) {
  using namespace tools;
  CLI::App app{
      "Evaluates every recording of a folder (or the given files): per file and as the mean over files, BROAD's\n"
      "metrics (total / heading / inclination RMSE, degrees, moving samples) and the paper's roll / pitch / yaw\n"
      "RMSE (Tables 3 and 6), for the estimator (built-in default: robust) and, with --estimator ekf+comp, the\n"
      "paper's compensator with gains fitted in-sample (on the same file, as the paper does) and cross-validated\n"
      "(fitted on all the other files, leave-one-file-out). Parameters: --params, else the built-in\n"
      "firmware/tools/default_params.toml; the compensator gains of the params file are not used here (they\n"
      "are fitted). The robust estimator's leave-one-file-out figure needs a parameter search per left-out\n"
      "file: `ahrs tune --robust --cross-validate` (README).",
      argv[0]};
  std::vector<std::string> inputs;
  std::string params_path, estimator, regulator = "fixed";
  bool json = false, markdown = false, quiet = false, placebo = false, ablation = false;
  unsigned threads = 0;
  std::size_t max_samples = 0;
  app.add_option("DIR", inputs, "folder of .csv/.csv.gz recordings, or files")->required();
  app.add_option("--estimator", estimator,
                 "robust | ekf (EKF table only) | ekf+comp (EKF, and the compensator fitted in-sample and "
                 "cross-validated); default: the params file's `estimator` (built-in: " +
                     std::string(core::to_string(io::default_params().kind)) + ")");
  app.add_option("--params", params_path, "EKF parameters (TOML) instead of the built-in ones");
  app.add_option("--regulator", regulator,
                 "regulator of the evaluated compensator: fixed (fitted eps) | running (causal mean of p) | "
                 "offline (Eq. 28, whole-record mean of p)")
      ->capture_default_str();
  app.add_flag("--placebo", placebo,
               "also fit the placebo regressors [t, t^2, 1] instead of [Psi, int Psi, 1] (METHOD.md section 10), "
               "in-sample and cross-validated (text output only)");
  app.add_flag("--ablation", ablation,
               "robust estimator: the mean total / inclination RMSE with each mechanism switched off alone "
               "(the [robust] switches: bias_rest, bias_motion, heading_only, mag_gating, mag_offset, "
               "acc_lowpass), as a Markdown table, beside all on");
  app.add_flag("--markdown", markdown, "print Markdown tables (for the README) instead of the text tables");
  app.add_flag("--json", json, "print a JSON summary to stdout instead of the tables");
  app.add_option("--threads", threads, "worker threads over files (0 = all cores)");
  app.add_option("--max-samples", max_samples, "use only the first N rows of each file (0 = all)");
  app.add_flag("--quiet,-q", quiet, "no progress on stderr");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  core::EstimatorParams base;
  std::string source, error;
  if (!resolve_params(params_path, estimator, regulator, base, source, error)) {
    std::fprintf(stderr, "%s: %s\n", argv[0], error.c_str());
    return 2;
  }
  std::vector<std::string> files;
  if (!expand_inputs(inputs, files, error)) {
    std::fprintf(stderr, "%s: %s\n", argv[0], error.c_str());
    return 2;
  }
  std::vector<io::ReplayData> data;
  if (!load_scored(files, data, max_samples, threads, quiet, error)) {
    std::fprintf(stderr, "%s: %s\n", argv[0], error.c_str());
    return 2;
  }
  if (ablation) {
    if (base.kind != core::EstimatorKind::Robust) {
      std::fprintf(stderr, "%s: --ablation switches the robust estimator's mechanisms: use --estimator robust\n", argv[0]);
      return 2;
    }
    std::vector<const io::ReplayData*> scored;
    for (const auto& d : data) scored.push_back(&d);
    auto mean_of = [&](const core::EstimatorParams& p, double& t, double& in, std::vector<double>& per) {
      MeanRmse m;
      if (!mean_rmse(scored, p, threads, max_samples, m, error)) return false;
      t = m.total_deg;
      in = m.inclination_deg;
      per = m.per_file_total_deg;
      return true;
    };
    double t0 = 0.0, i0 = 0.0;
    std::vector<double> per0;
    if (!mean_of(base, t0, i0, per0)) {
      std::fprintf(stderr, "%s: %s\n", argv[0], error.c_str());
      return 1;
    }
    std::printf("Robust estimator, parameters: %s; mean over %zu files, BROAD RMSE [deg]\n\n", source.c_str(),
                data.size());
    std::printf("| mechanism switched off | total | inclination | change of the total | worst file (total) |\n");
    std::printf("|---|---|---|---|---|\n");
    std::printf("| (none: all on) | %.2f | %.2f | – | %.2f |\n", t0, i0, *std::max_element(per0.begin(), per0.end()));
    for (const auto& f : core::kRobustBoolFields) {
      core::EstimatorParams p = base;
      if (!(p.robust.*f.member)) continue;
      p.robust.*f.member = false;
      double t = 0.0, in = 0.0;
      std::vector<double> per;
      if (!mean_of(p, t, in, per)) {
        std::fprintf(stderr, "%s: %s\n", argv[0], error.c_str());
        return 1;
      }
      std::printf("| %s = false (%s) | %.2f | %.2f | %+.0f %% | %.2f |\n", f.key, f.what, t, in, 100.0 * (t - t0) / t0,
                  *std::max_element(per.begin(), per.end()));
    }
    return 0;
  }
  const bool comp = base.kind == core::EstimatorKind::EkfComp;
  const std::string label = base.kind == core::EstimatorKind::Robust ? "robust" : "EKF";
  SetEvalOptions so;
  so.threads = threads;
  so.quiet = quiet;
  so.compensate = comp;
  so.regulator = base.comp.regulator;
  so.placebo = placebo && comp;
  if (placebo && (json || markdown || !comp)) {
    std::fprintf(stderr, "%s: --placebo needs --estimator ekf+comp and the text output\n", argv[0]);
    return 2;
  }
  std::vector<FileEval> ev;
  core::CompensatorParams pooled;
  if (!evaluate_set(data, base, so, ev, pooled, error)) {
    std::fprintf(stderr, "%s: %s\n", argv[0], error.c_str());
    return 1;
  }
  const bool cv = comp && ev.size() >= 2;
  Row m0{}, m1{}, m2{}, m3{}, m4{};
  for (const auto& f : ev) {
    if (so.placebo) {
      add(m3, row(f.placebo_in.comp));
      if (cv) add(m4, row(f.placebo_cv.comp));
    }
    add(m0, row(f.ekf.raw));
    if (comp) add(m1, row(f.in_sample.comp));
    if (cv) add(m2, row(f.cv.comp));
  }
  const double k = 1.0 / static_cast<double>(ev.size());
  m0 = scale(m0, k);
  m1 = scale(m1, k);
  m2 = scale(m2, k);
  m3 = scale(m3, k);
  m4 = scale(m4, k);
  const char* reg = io::to_string(base.comp.regulator);

  if (json) {
    std::string s = "{\"params\":" + json_string(source) + ",\"estimator\":" + json_string(estimator) +
                    ",\"regulator\":\"" + reg + "\",\"files\":[";
    for (std::size_t i = 0; i < ev.size(); ++i) {
      const auto& f = ev[i];
      s += std::string(i ? "," : "") + "{\"trial\":" + json_string(f.trial) + ",\"n\":" + std::to_string(f.ekf.raw.broad().n) +
           ",\"ekf\":" + jrow(row(f.ekf.raw));
      if (comp) s += ",\"in_sample\":" + jrow(row(f.in_sample.comp));
      if (cv) s += ",\"cross_validated\":" + jrow(row(f.cv.comp));
      s += "}";
    }
    s += "],\"mean\":{\"ekf\":" + jrow(m0);
    if (comp) s += ",\"in_sample\":" + jrow(m1);
    if (cv) s += ",\"cross_validated\":" + jrow(m2);
    s += "}}\n";
    std::fputs(s.c_str(), stdout);
    return 0;
  }
  if (markdown) {
    std::printf("BROAD metric, total / heading / inclination RMSE [deg] over moving samples%s\n\n",
                comp ? (std::string("; compensator regulator: ") + reg).c_str() : "");
    std::printf("| trial | %s |%s\n", label.c_str(), comp ? (cv ? " comp. in-sample | comp. cross-validated |" : " comp. in-sample |") : "");
    std::printf("|---|---|%s\n", comp ? (cv ? "---|---|" : "---|") : "");
    for (const auto& f : ev) {
      std::printf("| %s | %s |", f.trial.c_str(), cell(row(f.ekf.raw)).c_str());
      if (comp) std::printf(" %s |", cell(row(f.in_sample.comp)).c_str());
      if (cv) std::printf(" %s |", cell(row(f.cv.comp)).c_str());
      std::printf("\n");
    }
    std::printf("| **mean** | **%s** |", cell(m0).c_str());
    if (comp) std::printf(" **%s** |", cell(m1).c_str());
    if (cv) std::printf(" **%s** |", cell(m2).c_str());
    std::printf("\n\nPaper's metric, roll / pitch / yaw RMSE [deg] (Euler ZYX in %s, differences wrapped)\n\n",
                io::to_string(base.ekf.frame));
    std::printf("| trial | %s (before) |%s\n", label.c_str(), comp ? (cv ? " after, in-sample | after, cross-validated |" : " after, in-sample |") : "");
    std::printf("|---|---|%s\n", comp ? (cv ? "---|---|" : "---|") : "");
    for (const auto& f : ev) {
      std::printf("| %s | %s |", f.trial.c_str(), cell_euler(row(f.ekf.raw)).c_str());
      if (comp) std::printf(" %s |", cell_euler(row(f.in_sample.comp)).c_str());
      if (cv) std::printf(" %s |", cell_euler(row(f.cv.comp)).c_str());
      std::printf("\n");
    }
    std::printf("| **mean** | **%s** |", cell_euler(m0).c_str());
    if (comp) std::printf(" **%s** |", cell_euler(m1).c_str());
    if (cv) std::printf(" **%s** |", cell_euler(m2).c_str());
    std::printf("\n");
    if (comp)
      std::printf("\nMean total RMSE change vs the EKF: in-sample %s%s\n", pct(m1.b.total_deg, m0.b.total_deg).c_str(),
                  cv ? (", cross-validated " + pct(m2.b.total_deg, m0.b.total_deg)).c_str() : "");
    return 0;
  }
  std::printf("EKF parameters: %s; compensator regulator: %s\n", source.c_str(), comp ? reg : "(none)");
  std::printf("  %-22s %7s %7s %7s   %7s %7s %7s\n", "RMSE [deg]", "total", "heading", "incl.", "roll", "pitch", "yaw");
  for (const auto& f : ev) {
    std::printf("%s (%zu scored samples)\n", f.trial.c_str(), f.ekf.raw.broad().n);
    print_row(label.c_str(), row(f.ekf.raw));
    if (comp) print_row("comp. in-sample", row(f.in_sample.comp));
    if (cv) print_row("comp. cross-validated", row(f.cv.comp));
    if (so.placebo) print_row("placebo in-sample", row(f.placebo_in.comp));
    if (so.placebo && cv) print_row("placebo cross-valid.", row(f.placebo_cv.comp));
  }
  std::printf("mean over %zu files\n", ev.size());
  print_row(label.c_str(), m0);
  if (comp) print_row("comp. in-sample", m1);
  if (cv) print_row("comp. cross-validated", m2);
  if (so.placebo) print_row("placebo in-sample", m3);
  if (so.placebo && cv) print_row("placebo cross-valid.", m4);
  if (comp) {
    std::printf("total RMSE change vs the EKF: in-sample %s", pct(m1.b.total_deg, m0.b.total_deg).c_str());
    if (cv) std::printf(", cross-validated (files not tuned on) %s", pct(m2.b.total_deg, m0.b.total_deg).c_str());
    std::printf("\n");
    if (so.placebo) {
      std::printf("placebo [t, t^2, 1] total RMSE change vs the EKF: in-sample %s", pct(m3.b.total_deg, m0.b.total_deg).c_str());
      if (cv) std::printf(", cross-validated %s", pct(m4.b.total_deg, m0.b.total_deg).c_str());
      std::printf("\n");
    }
  }
  return 0;
}

}  // namespace ahrs::firmware
