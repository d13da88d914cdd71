// ahrs eval DIR|FILES... [--estimator ekf|ekf+comp] [--params FILE] [--regulator R] [--markdown] [--json]
#include <CLI/CLI.hpp>

#include "ahrs/firmware/cli_error.hpp"
#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/robust_estimator.hpp"
#include "ahrs/firmware/commands.hpp"
#include "ahrs/firmware/tools/evaluation.hpp"
#include "ahrs/firmware/io/calibration_file.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/tools/plot.hpp"
#include "ahrs/firmware/tools/report.hpp"

namespace ahrs::firmware {
namespace tools {
bool resolve_params(const std::string& params_path, const std::string& estimator, const std::string& regulator,
                    core::EstimatorParams& p, std::string& source, std::string& error);
bool load_calibration_option(const std::string& path, core::Calibration& cal, std::string& note, std::string& error);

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

struct EvalOptions {
  std::vector<std::string> inputs;
  std::string plots_dir;  // --plots
  PlotScript plot_script;  // found before the evaluation runs
  std::string params_path, estimator, regulator = "fixed";
  std::string calibration_path, calibration_note;  // --calibration, io::describe_calibration of it
  core::Calibration calibration{};
  bool learn_mag = false;  // --learn-mag
  bool no_bias_learning = false;
  bool json = false, markdown = false, quiet = false, placebo = false, ablation = false;
  unsigned threads = 0;
  std::size_t max_samples = 0;
};

constexpr const char* kEvalHelp =
    "Evaluates every recording of a folder (or the given files): per file and as the mean over files, BROAD's\n"
    "metrics (total / heading / inclination RMSE, degrees, moving samples) and the paper's roll / pitch / yaw\n"
    "RMSE (Tables 3 and 6), for the estimator (built-in default: robust) and, with --estimator ekf+comp, the\n"
    "paper's compensator with gains fitted in-sample (on the same file, as the paper does) and cross-validated\n"
    "(fitted on all the other files, leave-one-file-out). Parameters: --params, else the built-in\n"
    "firmware/tools/default_params.toml; the compensator gains of the params file are not used here (they\n"
    "are fitted). The robust estimator's leave-one-file-out figure needs a parameter search per left-out\n"
    "file: `ahrs tune --robust --cross-validate` (docs/accuracy.md).\n"
    "Every recording is loaded into memory (the cross-validation replays each file several times); `ahrs\n"
    "replay` streams.";

void add_eval_options(CLI::App& app, EvalOptions& o) {
  app.add_option("DIR", o.inputs, "folder of .csv/.csv.gz recordings, or files")->required();
  app.add_option("--estimator", o.estimator,
                 "robust | ekf (EKF table only) | ekf+comp (EKF, and the compensator fitted in-sample and "
                 "cross-validated); default: the params file's `estimator` (built-in: " +
                     std::string(core::to_string(io::default_params().kind)) + ")");
  app.add_option("--params", o.params_path, "EKF parameters (TOML) instead of the built-in ones");
  app.add_option("--calibration", o.calibration_path,
                 "calibration file (written by `ahrs calibrate`) applied to every row of every file before the "
                 "estimator (one board's calibration for all the recordings)");
  app.add_flag(
      "--learn-mag", o.learn_mag,
      "learn the magnetometer calibration in place on each file (as `ahrs run --learn-calibration`, from "
      "the --calibration file or the identity); an accepted fit corrects the rows after it "
      "(docs/calibration.md)");
  app.add_flag("--no-bias-learning", o.no_bias_learning,
               "the estimator learns no gyro bias (as `ahrs run --no-bias-learning`); the --calibration file's "
               "[gyro] bias is the only correction");
  app.add_option("--regulator", o.regulator,
                 "regulator of the evaluated compensator: fixed (fitted eps) | running (causal mean of p) | "
                 "offline (Eq. 28, whole-record mean of p)")
      ->capture_default_str();
  app.add_flag("--placebo", o.placebo,
               "also fit the placebo regressors [t, t^2, 1] instead of [Psi, int Psi, 1] (METHOD.md section 10), "
               "in-sample and cross-validated (text output only)");
  app.add_flag("--ablation", o.ablation,
               "robust estimator: the mean total / inclination RMSE with each mechanism switched off alone "
               "(the [robust] switches: bias_rest, bias_motion, heading_only, mag_gating, mag_offset, "
               "mag_offset_gate, acc_lowpass; and output_lead_s = 0), as a Markdown table, beside all on");
  app.add_option("--plots", o.plots_dir,
                 "also draw the figures into this folder (created if missing): per file NAME.png and NAME.svg "
                 "(roll, pitch, yaw against the reference over time and their errors, BROAD's total and "
                 "inclination error, the moving phases shaded; with ekf+comp before and after the compensator "
                 "fitted in-sample and cross-validated) and summary.png / summary.svg (total and inclination "
                 "RMSE per file beside the anchors of ANCHORS.md); python3 with matplotlib (Debian's "
                 "python3-matplotlib) and plot_attitude.py from /usr/share/ahrs or the source tree");
  app.add_flag("--markdown", o.markdown, "print Markdown tables (for docs/accuracy.md) instead of the text tables");
  app.add_flag(
      "--json", o.json,
      "print a JSON summary to stdout instead of the tables: \"estimator\" (the one that ran), per file and "
      "the mean \"raw\" (the estimator's attitude) and, with ekf+comp, \"in_sample\" and "
      "\"cross_validated\" (after the compensator)");
  app.add_option("--threads", o.threads, "worker threads over files (0 = all cores)")
      ->transform(kUnsignedDecimal);
  app.add_option("--max-samples", o.max_samples, "use only the first N rows of each file (0 = all)")
      ->transform(kUnsignedDecimal);
  app.add_flag("--quiet,-q", o.quiet, "no progress on stderr");
}

int fail(const char* prog, const std::string& error, int code) {
  std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(error).c_str());
  return code;
}

// --ablation: the robust estimator with each of its switches off alone, as a Markdown table.
int print_ablation(const char* prog, const EvalOptions& o, const std::vector<io::ReplayData>& data,
                   const core::EstimatorParams& base, const std::string& source) {
  if (base.kind != core::EstimatorKind::Robust) {
    std::fprintf(stderr, "%s: --ablation switches the robust estimator's mechanisms: use --estimator robust\n", prog);
    return 2;
  }
  std::vector<const io::ReplayData*> scored;
  for (const auto& d : data) scored.push_back(&d);
  std::string error;
  MeanRmse all_on;
  if (!mean_rmse(scored, base, o.threads, o.max_samples, all_on, error, o.calibration)) return fail(prog, error, 1);
  const double t0 = all_on.total_deg;
  std::printf("Robust estimator, parameters: %s; mean over %zu files, BROAD RMSE [deg]\n\n", source.c_str(),
              data.size());
  std::printf("| mechanism switched off | total | inclination | change of the total | worst file (total) |\n");
  std::printf("|---|---|---|---|---|\n");
  std::printf("| (none: all on) | %.2f | %.2f | – | %.2f |\n", t0, all_on.inclination_deg,
              *std::max_element(all_on.per_file_total_deg.begin(), all_on.per_file_total_deg.end()));
  for (const auto& f : core::kRobustFields) {
    if (f.type != core::ParamType::Flag) continue;
    core::EstimatorParams p = base;
    if (!(p.robust.*f.flag)) continue;
    p.robust.*f.flag = false;
    MeanRmse m;
    if (!mean_rmse(scored, p, o.threads, o.max_samples, m, error, o.calibration)) return fail(prog, error, 1);
    const double t = m.total_deg;
    std::printf("| %s = false (%s) | %.2f | %.2f | %+.0f %% | %.2f |\n", f.key, f.help, t, m.inclination_deg,
                100.0 * (t - t0) / t0,
                *std::max_element(m.per_file_total_deg.begin(), m.per_file_total_deg.end()));
  }
  if (base.robust.output_lead_s > 0.0f) {  // the output lead, a number: off is 0
    core::EstimatorParams p = base;
    p.robust.output_lead_s = 0.0f;
    MeanRmse m;
    if (!mean_rmse(scored, p, o.threads, o.max_samples, m, error, o.calibration)) return fail(prog, error, 1);
    const double t = m.total_deg;
    std::printf("| output_lead_s = 0 (the output turned ahead by the sensor's delay) | %.2f | %.2f | %+.0f %% | %.2f |\n",
                t, m.inclination_deg, 100.0 * (t - t0) / t0,
                *std::max_element(m.per_file_total_deg.begin(), m.per_file_total_deg.end()));
  }
  return 0;
}

// What the tables show: the files' evaluations and their means.
struct EvalReport {
  std::vector<FileEval> ev;
  bool comp = false;     // the compensator, in-sample
  bool cv = false;       // and cross-validated
  bool placebo = false;  // the placebo regressors too
  std::string label, source, estimator;
  std::string calibration, calibration_note;  // --calibration and what it applies ("" = none)
  const char* reg = "";
  core::NavFrame frame{};
  Row m0{}, m1{}, m2{}, m3{}, m4{};  // means: estimator, in-sample, cross-validated, placebo in, placebo cv
};

void compute_means(EvalReport& r) {
  for (const auto& f : r.ev) {
    if (r.placebo) {
      add(r.m3, row(f.placebo_in.comp));
      if (r.cv) add(r.m4, row(f.placebo_cv.comp));
    }
    add(r.m0, row(f.ekf.raw));
    if (r.comp) add(r.m1, row(f.in_sample.comp));
    if (r.cv) add(r.m2, row(f.cv.comp));
  }
  const double k = 1.0 / static_cast<double>(r.ev.size());
  r.m0 = scale(r.m0, k);
  r.m1 = scale(r.m1, k);
  r.m2 = scale(r.m2, k);
  r.m3 = scale(r.m3, k);
  r.m4 = scale(r.m4, k);
}

void print_json(const EvalReport& r) {
  std::string s = "{\"params\":" + json_string(r.source) + ",\"estimator\":" + json_string(r.estimator) +
                  ",\"regulator\":\"" + r.reg + "\",\"calibration\":" +
                  (r.calibration.empty() ? std::string("null") : json_string(r.calibration)) + ",\"files\":[";
  for (std::size_t i = 0; i < r.ev.size(); ++i) {
    const auto& f = r.ev[i];
    s += std::string(i ? "," : "") + "{\"trial\":" + json_string(f.trial) +
         ",\"n\":" + std::to_string(f.ekf.raw.broad().n) + ",\"raw\":" + jrow(row(f.ekf.raw));
    if (r.comp) s += ",\"in_sample\":" + jrow(row(f.in_sample.comp));
    if (r.cv) s += ",\"cross_validated\":" + jrow(row(f.cv.comp));
    s += "}";
  }
  s += "],\"mean\":{\"raw\":" + jrow(r.m0);
  if (r.comp) s += ",\"in_sample\":" + jrow(r.m1);
  if (r.cv) s += ",\"cross_validated\":" + jrow(r.m2);
  s += "}}\n";
  std::fputs(s.c_str(), stdout);
}

// One Markdown table: a row per file and the mean, cells from `cell_of`.
void print_markdown_table(const EvalReport& r, const char* first, const char* in, const char* both,
                          std::string (*cell_of)(const Row&)) {
  std::printf("| trial | %s |%s\n", first, r.comp ? (r.cv ? both : in) : "");
  std::printf("|---|---|%s\n", r.comp ? (r.cv ? "---|---|" : "---|") : "");
  for (const auto& f : r.ev) {
    std::printf("| %s | %s |", f.trial.c_str(), cell_of(row(f.ekf.raw)).c_str());
    if (r.comp) std::printf(" %s |", cell_of(row(f.in_sample.comp)).c_str());
    if (r.cv) std::printf(" %s |", cell_of(row(f.cv.comp)).c_str());
    std::printf("\n");
  }
  std::printf("| **mean** | **%s** |", cell_of(r.m0).c_str());
  if (r.comp) std::printf(" **%s** |", cell_of(r.m1).c_str());
  if (r.cv) std::printf(" **%s** |", cell_of(r.m2).c_str());
}

void print_markdown(const EvalReport& r) {
  if (!r.calibration_note.empty()) std::printf("%s\n\n", r.calibration_note.c_str());
  std::printf("BROAD metric, total / heading / inclination RMSE [deg] over moving samples%s\n\n",
              r.comp ? (std::string("; compensator regulator: ") + r.reg).c_str() : "");
  print_markdown_table(r, r.label.c_str(), " comp. in-sample |", " comp. in-sample | comp. cross-validated |", cell);
  std::printf("\n\nPaper's metric, roll / pitch / yaw RMSE [deg] (Euler ZYX in %s, differences wrapped)\n\n",
              io::to_string(r.frame));
  print_markdown_table(r, (r.label + " (before)").c_str(), " after, in-sample |",
                       " after, in-sample | after, cross-validated |", cell_euler);
  std::printf("\n");
  if (r.comp)
    std::printf("\nMean total RMSE change vs the EKF: in-sample %s%s\n", pct(r.m1.b.total_deg, r.m0.b.total_deg).c_str(),
                r.cv ? (", cross-validated " + pct(r.m2.b.total_deg, r.m0.b.total_deg)).c_str() : "");
}

void print_text(const EvalReport& r) {
  std::printf("estimator: %s, parameters: %s; compensator regulator: %s\n", r.estimator.c_str(),
              r.source.c_str(), r.comp ? r.reg : "(none)");
  if (!r.calibration_note.empty()) std::printf("%s\n", r.calibration_note.c_str());
  std::printf("  %-22s %7s %7s %7s   %7s %7s %7s\n", "RMSE [deg]", "total", "heading", "incl.", "roll", "pitch", "yaw");
  for (const auto& f : r.ev) {
    std::printf("%s (%zu scored samples)\n", f.trial.c_str(), f.ekf.raw.broad().n);
    print_row(r.label.c_str(), row(f.ekf.raw));
    if (r.comp) print_row("comp. in-sample", row(f.in_sample.comp));
    if (r.cv) print_row("comp. cross-validated", row(f.cv.comp));
    if (r.placebo) print_row("placebo in-sample", row(f.placebo_in.comp));
    if (r.placebo && r.cv) print_row("placebo cross-valid.", row(f.placebo_cv.comp));
  }
  std::printf("mean over %zu files\n", r.ev.size());
  print_row(r.label.c_str(), r.m0);
  if (r.comp) print_row("comp. in-sample", r.m1);
  if (r.cv) print_row("comp. cross-validated", r.m2);
  if (r.placebo) print_row("placebo in-sample", r.m3);
  if (r.placebo && r.cv) print_row("placebo cross-valid.", r.m4);
  if (!r.comp) return;
  std::printf("total RMSE change vs the EKF: in-sample %s", pct(r.m1.b.total_deg, r.m0.b.total_deg).c_str());
  if (r.cv) std::printf(", cross-validated (files not tuned on) %s", pct(r.m2.b.total_deg, r.m0.b.total_deg).c_str());
  std::printf("\n");
  if (r.placebo) {
    std::printf("placebo [t, t^2, 1] total RMSE change vs the EKF: in-sample %s", pct(r.m3.b.total_deg, r.m0.b.total_deg).c_str());
    if (r.cv) std::printf(", cross-validated %s", pct(r.m4.b.total_deg, r.m0.b.total_deg).c_str());
    std::printf("\n");
  }
}

// --learn-mag: what the online magnetometer fit did per file (stderr: the tables stay as they are).
void print_learning(const std::vector<FileEval>& ev) {
  for (const FileEval& f : ev) {
    const core::MagLearnerStatus& s = f.ekf.mag_status;
    std::fprintf(stderr,
                 "mag learning %s: %s after %u fits, last %s%s%s (coverage %.0f %%, residual %.2f uT, "
                 "applied %.2f uT), "
                 "%u candidates, %u accepted, %u refinements\n",
                 f.trial.c_str(), core::mag_learn_state_name(s.state), s.fits,
                 core::mag_model_name(s.fit.model), s.fit.valid ? "" : " refused: ", s.fit.refused,
                 100.0 * static_cast<double>(s.fit.coverage), static_cast<double>(s.fit.residual_uT),
                 static_cast<double>(s.applied.residual_uT), s.candidates, s.accepted, s.refined);
  }
}

// Evaluates the files (and fits the compensator) and prints the tables of the chosen output.
int evaluate_and_print(const char* prog, const EvalOptions& o, const std::vector<io::ReplayData>& data,
                       const core::EstimatorParams& base, const std::string& source) {
  EvalReport r;
  r.comp = base.kind == core::EstimatorKind::EkfComp;
  r.label = base.kind == core::EstimatorKind::Robust ? "robust" : "EKF";
  SetEvalOptions so;
  so.threads = o.threads;
  so.quiet = o.quiet;
  so.compensate = r.comp;
  so.regulator = base.comp.regulator;
  so.placebo = o.placebo && r.comp;
  so.calibration = o.calibration;
  so.learn_mag = o.learn_mag;
  if (o.placebo && (o.json || o.markdown || !r.comp)) {
    std::fprintf(stderr, "%s: --placebo needs --estimator ekf+comp and the text output\n", prog);
    return 2;
  }
  core::CompensatorParams pooled;
  std::string error;
  if (!evaluate_set(data, base, so, r.ev, pooled, error)) return fail(prog, error, 1);
  if (o.learn_mag) print_learning(r.ev);
  r.cv = r.comp && r.ev.size() >= 2;
  r.placebo = so.placebo;
  r.source = source;
  r.estimator = std::string(core::to_string(base.kind));  // what ran (--estimator, else the params file's)
  r.calibration = o.calibration_path;
  r.calibration_note = o.calibration_note;
  r.reg = io::to_string(base.comp.regulator);
  r.frame = base.ekf.frame;
  compute_means(r);
  if (o.json) print_json(r);
  else if (o.markdown) print_markdown(r);
  else print_text(r);
  if (o.plots_dir.empty()) return 0;
  EvalPlotOptions po;
  po.out_dir = o.plots_dir;
  po.source = source;
  po.threads = o.threads;
  po.quiet = o.quiet;
  po.run.max_samples = o.max_samples;
  po.run.calibration = o.calibration;  // the rows as the evaluation saw them
  if (!write_eval_plots(data, r.ev, base, po, o.plot_script, error)) return fail(prog, "--plots: " + error, 1);
  return 0;
}

}  // namespace
}  // namespace tools

int cmd_eval(int argc, char** argv) {
  using namespace tools;
  CLI::App app{kEvalHelp, argv[0]};
  EvalOptions o;
  add_eval_options(app, o);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli_parse_error(app, e, argv[0]);
  }
  const char* prog = argv[0];
  core::EstimatorParams base;
  std::string source, error;
  if (!resolve_params(o.params_path, o.estimator, o.regulator, base, source, error)) return fail(prog, error, 2);
  if (!load_calibration_option(o.calibration_path, o.calibration, o.calibration_note, error)) return fail(prog, error, 2);
  if (o.no_bias_learning) {
    core::disable_gyro_bias_learning(base);
    o.calibration_note += (o.calibration_note.empty() ? "" : "\n") + io::bias_learning_off_note(o.calibration);
  }
  std::vector<std::string> files;
  if (!expand_inputs(o.inputs, files, error)) return fail(prog, error, 2);
  if (!o.plots_dir.empty()) {  // before the evaluation runs
    if (o.ablation) return fail(prog, "--plots draws the evaluation's figures; not with --ablation", 2);
    if (const std::string e = prepare_plot_dir(o.plots_dir); !e.empty()) return fail(prog, e, 2);
    if (!o.plot_script.find(error)) return fail(prog, "--plots: " + error, 1);
  }
  std::vector<io::ReplayData> data;
  if (!load_scored(files, data, o.max_samples, o.threads, o.quiet, error)) return fail(prog, error, 2);
  if (o.ablation && o.learn_mag)
    return fail(prog, "--learn-mag is not applied by --ablation: leave one of them out", 2);
  if (o.learn_mag)
    o.calibration_note += std::string(o.calibration_note.empty() ? "" : "\n") +
                          "magnetometer calibration learned in place on each file (--learn-mag)";
  if (o.ablation) return print_ablation(prog, o, data, base, source);
  return evaluate_and_print(prog, o, data, base, source);
}

}  // namespace ahrs::firmware
