// ahrs replay FILE [--estimator ekf|ekf+comp] [--params FILE] [--out EST.csv] [--json] ...
#include <CLI/CLI.hpp>

#include <unistd.h>
#include <cstdio>
#include <string>
#include "ahrs/firmware/cli_error.hpp"
#include "ahrs/firmware/io/shown.hpp"

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/firmware/commands.hpp"
#include "ahrs/firmware/tools/evaluation.hpp"
#include "ahrs/firmware/io/calibration_file.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/csv_writers.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "ahrs/firmware/tools/plot.hpp"
#include "ahrs/firmware/tools/report.hpp"

namespace ahrs::firmware {

namespace tools {
// Resolves --estimator / --params / --regulator into parameters (shared by replay and eval).
bool resolve_params(const std::string& params_path, const std::string& estimator, const std::string& regulator,
                    core::EstimatorParams& p, std::string& source, std::string& error) {
  if (params_path.empty()) {
    p = io::default_params();
    source = "built-in firmware/tools/default_params.toml";
  } else {
    p = io::default_params();  // keys absent from the file keep the built-in values
    if (!io::load_params_file(params_path, p, error)) return false;
    source = params_path;
  }
  if (!estimator.empty() && !core::parse_estimator_kind(estimator, p.kind)) {
    error = "--estimator: expected " + std::string(core::estimator_kind_names()) + ", found '" +
            io::shown(estimator) + "'";
    return false;
  }
  if (!regulator.empty() && !io::parse_regulator(regulator, p.comp.regulator)) {
    error = "--regulator: expected fixed|running|offline, found '" + io::shown(regulator) + "'";
    return false;
  }
  return true;
}

// --calibration FILE (shared by replay and eval): "" = the identity; otherwise the file's corrections
// and the line saying what they are. False with `error` ("calibration: FILE:line:col: key: what").
bool load_calibration_option(const std::string& path, core::Calibration& cal, std::string& note, std::string& error) {
  cal = core::Calibration{};
  note.clear();
  if (path.empty()) return true;
  io::CalibrationFile f;
  if (!io::load_calibration_file(path, f, error)) {
    error = "calibration: " + error;
    return false;
  }
  cal = f.cal;
  note = io::describe_calibration(path, f);
  if (f.has_gyro_temp)
    note +=
        "; its [gyro_temperature] model needs a temp_degC column (the BROAD files and `ahrs run --record` "
        "recordings have none: there it does nothing, the [gyro] bias, if any, is applied instead)";
  return true;
}
}  // namespace tools

namespace {

struct ReplayOptions {
  std::string plot_path;  // --plot
  std::string file, params_path, estimator, out_path, regulator;
  bool json = false, quiet = false, allow_truncated = false;
  std::size_t max_samples = 0, out_every = 1;
  std::string calibration_path, calibration_note;  // --calibration, io::describe_calibration of it
  core::Calibration calibration{};
  bool no_bias_learning = false;
};

std::string replay_help(const core::EstimatorParams& defaults) {
  return "Sample replay: runs the estimator over a recording in the replay CSV format (plain or gzip) as fast as\n"
         "possible, writes the estimates (--out) and prints BROAD's metrics (total, heading, inclination RMSE over\n"
         "moving samples with a finite reference) and the paper's roll/pitch/yaw RMSE before and after compensation.\n"
         "Without --params the built-in parameters are used: firmware/tools/default_params.toml compiled in\n"
         "(estimator \"" + std::string(core::to_string(defaults.kind)) + "\": gyro bias tracking, heading-only magnetometer,\n"
         "magnetic and acceleration disturbance rejection, parameters `ahrs tune --robust` searched on the 13 BROAD\n"
         "developer files; --estimator ekf runs the paper's EKF with the start-up gyro bias stage and its\n"
         "searched parameters, ekf+comp adds the compensator; see docs/accuracy.md for the figures on files not tuned\n"
         "on).\n"
         "The recording is read row by row (memory independent of its length) and the metrics accumulate as it\n"
         "goes; only --regulator offline (two passes over the record) loads the whole file. A malformed row found\n"
         "late ends the replay with its file:line:column and exit status 2; the estimates written before it are\n"
         "complete rows. The recording's `mag_hold` metadata (written by `ahrs run --record`) says whether a\n"
         "magnetometer value flagged stale is used (true, as `ahrs run` does) or skipped (false, or no such line).\n"
         "Exit status: 0 ok, 1 runtime failure, 2 usage or input error.";
}

void add_replay_options(CLI::App& app, ReplayOptions& o, const core::EstimatorParams& defaults) {
  app.add_option("FILE", o.file, "recording (replay CSV, .csv or .csv.gz)")->required();
  app.add_option("--estimator", o.estimator,
                 std::string(core::estimator_kind_names()) + " (default: the params file's `estimator`; built-in: " +
                     std::string(core::to_string(defaults.kind)) + ")");
  app.add_option("--params", o.params_path, "parameter file (TOML, as written by `ahrs tune`) instead of the built-in one");
  app.add_option("--calibration", o.calibration_path,
                 "calibration file (written by `ahrs calibrate`): its gyro bias, accelerometer and magnetometer "
                 "corrections are applied to every row before the estimator, as `ahrs run --calibration` does");
  app.add_flag("--no-bias-learning", o.no_bias_learning,
               "the estimator learns no gyro bias (as `ahrs run --no-bias-learning`: ekf no start-up rest window, "
               "robust no bias from rest or motion); the --calibration file's [gyro] bias is the only correction");
  app.add_option("--out", o.out_path, "write the estimate CSV here ('-' = stdout, not with --json)");
  app.add_option("--out-every", o.out_every, "write only every N-th estimate row (rows 0, N, 2N, ...)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--plot", o.plot_path,
                 "draw the estimate against the reference to OUT.png or OUT.svg: roll, pitch, yaw and their errors "
                 "over time, BROAD's total and inclination error, the moving phases shaded, before and after the "
                 "compensator with ekf+comp (python3 with matplotlib: Debian's python3-matplotlib; the script "
                 "plot_attitude.py from /usr/share/ahrs or the source tree; AHRS_PYTHON / AHRS_PLOT_SCRIPT name "
                 "others)");
  app.add_flag(
      "--json", o.json,
      "print a machine-readable summary (JSON) to stdout instead of the text summary; its metrics: "
      "broad_raw / euler_raw (the estimator's attitude) and, with ekf+comp, broad_comp / euler_comp (after "
      "the compensator)");
  app.add_option("--max-samples", o.max_samples, "replay only the first N rows (0 = all)")
      ->transform(kUnsignedDecimal);
  app.add_option("--regulator", o.regulator,
                 "override the compensator regulator: fixed (eps from the params) | running (causal mean) | "
                 "offline (Eq. 28 whole-record mean, two passes: loads the whole file into memory)");
  app.add_flag("--quiet,-q", o.quiet, "no progress or warnings on stderr");
  app.add_flag("--allow-truncated", o.allow_truncated, "drop a truncated last line (with a warning) instead of failing");
}

// Reads the recording and prints its warnings; 0, else the exit status.
int read_recording(const char* prog, const ReplayOptions& o, io::ReplayData& data) {
  io::ReadOptions ro;
  ro.max_rows = o.max_samples;
  ro.allow_truncated_last_line = o.allow_truncated;
  if (!o.quiet) std::fprintf(stderr, "reading %s ...\n", o.file.c_str());
  std::string error;
  if (!io::read_replay_csv(o.file, data, error, ro)) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(error).c_str());
    return 2;
  }
  if (!o.quiet)
    for (const auto& w : data.warnings) std::fprintf(stderr, "warning: %s\n", w.text.c_str());
  return 0;
}

// --out: opens the estimate CSV with its metadata; 0, else the exit status.
int open_estimates(const char* prog, const ReplayOptions& o, const core::EstimatorParams& p,
                   const std::string& source, io::EstimateCsvWriter& writer, tools::RunOptions& opt) {
  if (o.out_path.empty()) return 0;
  std::string error;
  if (!writer.open(o.out_path, error)) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(error).c_str());
    return 1;
  }
  if (!writer.standard_metadata(p, o.file.c_str()) || !writer.metadata("params", source.c_str())) {
    std::fprintf(stderr, "%s: %s: write failed\n", prog, o.out_path.c_str());
    return 1;
  }
  opt.estimates = &writer;
  opt.estimates_every = o.out_every;
  return 0;
}

// Progress on stderr for long recordings: a line updated in place on a terminal, every 10 % in logs.
void set_progress(const ReplayOptions& o, const io::ReplayData& data, tools::RunOptions& opt) {
  const bool tty = isatty(STDERR_FILENO) != 0;
  if (o.quiet || data.rows.size() <= 20000) return;
  opt.progress = [tty, last = std::size_t{0}](std::size_t done, std::size_t total) mutable {
    const std::size_t decile = done * 10 / total;
    if (!tty && decile == last && done != total) return;  // logs: every 10 %
    last = decile;
    std::fprintf(stderr, tty ? "\rreplay: %zu / %zu samples (%3.0f %%)" : "replay: %zu / %zu samples (%3.0f %%)\n",
                 done, total, 100.0 * static_cast<double>(done) / static_cast<double>(total));
    if (tty && done == total) std::fputc('\n', stderr);
  };
}

// Progress of a streamed replay on stderr (files over 2 MB): by the bytes read, every 2 %; in logs
// every 10 %.
class StreamProgress {
 public:
  StreamProgress(const ReplayOptions& o, const io::ReplayStream& s)
      : s_(s), on_(!o.quiet && s.file_bytes() > (2u << 20)), tty_(isatty(STDERR_FILENO) != 0) {}
  void update(bool done) {
    if (!on_ || (!done && (s_.rows() & 0xfffu) != 0)) return;
    const double pct = done ? 100.0 : 100.0 * static_cast<double>(s_.bytes_read()) / static_cast<double>(s_.file_bytes());
    const int step = static_cast<int>(pct) / (tty_ ? 2 : 10);
    if (!done && step == last_) return;
    last_ = step;
    std::fprintf(stderr, tty_ ? "\rreplay: %zu samples (%3.0f %% of the file)" : "replay: %zu samples (%3.0f %% of the file)\n",
                 s_.rows(), pct);
    if (tty_ && done) std::fputc('\n', stderr);
  }

 private:
  const io::ReplayStream& s_;
  bool on_, tty_;
  int last_ = -1;
};

// --plot: the plot data in a temporary folder, drawn by plot_attitude.py at the end.
struct ReplayPlot {
  tools::PlotScript script;
  tools::TempDir tmp;
  tools::PlotDataWriter writer;
  std::string data_path;
  bool comp = false;
  core::NavFrame frame = core::NavFrame::Enu;
  tools::PlotSample s[2]{};
};

// Opens the plot data with its metadata and hooks it into the run; 0, else the exit status.
int plot_begin(const char* prog, const ReplayOptions& o, const core::EstimatorParams& p, const std::string& source,
               const io::ReplayInfo& info, ReplayPlot& pl, tools::RunOptions& opt) {
  std::string error;
  if (!pl.tmp.create(error) || !pl.writer.open(pl.data_path = pl.tmp.path() + "/plot.csv", error)) {
    std::fprintf(stderr, "%s: --plot: %s\n", prog, io::shown_message(error).c_str());
    return 1;
  }
  pl.comp = p.kind == core::EstimatorKind::EkfComp;
  pl.frame = p.ekf.frame;
  const std::string kind(core::to_string(p.kind));
  pl.writer.metadata("trial", tools::trial_name(info));
  pl.writer.metadata("file", o.file);
  pl.writer.metadata("estimator", kind + (pl.comp ? std::string(", regulator ") + io::to_string(p.comp.regulator) : ""));
  pl.writer.metadata("params", source);
  pl.writer.metadata("euler_frame", tools::frame_name(pl.frame));
  if (pl.comp)
    pl.writer.header({{"ekf", "EKF (before the compensator)"}, {"comp", "after the compensator (gains of the params)"}});
  else
    pl.writer.header({{"est", p.kind == core::EstimatorKind::Robust ? "robust" : "EKF"}});
  opt.on_row = [&pl](std::size_t, const io::ReplayRow& row, const core::Output& out) {
    pl.s[0] = tools::plot_sample_of(out, false, row.ref_q, pl.frame);
    if (pl.comp) pl.s[1] = tools::plot_sample_of(out, true, row.ref_q, pl.frame);
    pl.writer.row(row.t_s, row.moving == 1, tools::reference_euler_deg(row.ref_q, pl.frame), pl.s, pl.comp ? 2 : 1);
    return true;
  };
  return 0;
}

// The RMSE (known at the end) after the rows, then the figure; 0, else the exit status.
int plot_end(const char* prog, const ReplayOptions& o, ReplayPlot& pl, const tools::RunResult& r) {
  pl.writer.metadata(pl.comp ? "rmse_ekf" : "rmse_est", tools::rmse_metadata(r.raw));
  if (pl.comp) pl.writer.metadata("rmse_comp", tools::rmse_metadata(r.comp));
  std::string error;
  if (!pl.writer.close(error) || !pl.script.run({"recording", "--data", pl.data_path, "--out", o.plot_path}, error)) {
    std::fprintf(stderr, "%s: --plot: %s\n", prog, io::shown_message(error).c_str());
    return 1;
  }
  if (!o.quiet) std::fprintf(stderr, "plot: %s (drawn by %s)\n", o.plot_path.c_str(), pl.script.script().c_str());
  return 0;
}

// --plot: the path and the drawing tools checked before the replay runs; 0, else the exit status.
int plot_prepare(const char* prog, const ReplayOptions& o, ReplayPlot& pl) {
  if (o.plot_path.empty()) return 0;
  if (const std::string e = tools::check_plot_file(o.plot_path); !e.empty()) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(e).c_str());
    return 2;
  }
  std::string error;
  if (!pl.script.find(error)) {
    std::fprintf(stderr, "%s: --plot: %s\n", prog, io::shown_message(error).c_str());
    return 1;
  }
  return 0;
}

void print_json(const ReplayOptions& o, const io::ReplayInfo& data, const tools::RunResult& r,
                const std::string& source) {
  using tools::json_string;
  const bool scored = data.has_ref && data.has_moving;
  std::string s = "{\"file\":" + json_string(o.file) + ",\"trial\":" + json_string(tools::trial_name(data)) +
                  ",\"estimator\":\"" + std::string(core::to_string(r.params.kind)) + "\",\"regulator\":\"" +
                  io::to_string(r.params.comp.regulator) + "\",\"params\":" + json_string(source) + ",\"samples\":" +
                  std::to_string(r.samples) + ",\"initialising\":" + std::to_string(r.initialising) +
                  ",\"gaps\":" + std::to_string(data.gap_count) + ",\"scored\":" + (scored ? "true" : "false");
  s += ",\"calibration\":" + (o.calibration_path.empty() ? std::string("null") : json_string(o.calibration_path));
  s += std::string(",\"bias_learning\":") + (o.no_bias_learning ? "false" : "true");
  if (scored) s += ",\"metrics\":" + tools::metrics_json(r);
  s += "}\n";
  std::fputs(s.c_str(), stdout);
}

void print_text(const ReplayOptions& o, const io::ReplayInfo& data, const tools::RunResult& r,
                const std::string& source) {
  using tools::fmt;
  const bool comp = r.params.kind == core::EstimatorKind::EkfComp;
  std::FILE* f = o.out_path == "-" ? stderr : stdout;
  std::fprintf(f, "file:       %s (%zu samples, %.3f Hz, %zu time gaps)\n", o.file.c_str(), r.samples, data.rate_hz,
               data.gap_count);
  std::fprintf(f, "estimator:  %s, regulator %s, params: %s\n", std::string(core::to_string(r.params.kind)).c_str(),
               io::to_string(r.params.comp.regulator), source.c_str());
  if (!o.calibration_note.empty()) std::fprintf(f, "%s\n", o.calibration_note.c_str());
  if (!(data.has_ref && data.has_moving)) {
    std::fprintf(f, "metrics:    none (the file has no ref_q*/moving columns)\n");
    return;
  }
  const auto b0 = r.raw.broad(), b1 = r.comp.broad();
  const auto e0 = r.raw.euler(), e1 = r.comp.euler();
  std::fprintf(f, "scored:     %zu samples (moving = 1, finite reference)\n", b0.n);
  std::fprintf(f, "BROAD RMSE [deg]     total  heading  inclination\n");
  std::fprintf(f, "  %-16s %7s  %7s  %7s\n", r.params.kind == core::EstimatorKind::Robust ? "robust" : "EKF",
               fmt(b0.total_deg).c_str(), fmt(b0.heading_deg).c_str(), fmt(b0.inclination_deg).c_str());
  if (comp)
    std::fprintf(f, "  compensated      %7s  %7s  %7s\n", fmt(b1.total_deg).c_str(), fmt(b1.heading_deg).c_str(),
                 fmt(b1.inclination_deg).c_str());
  std::fprintf(f, "paper RMSE [deg]      roll    pitch      yaw   (Euler ZYX in %s)\n", io::to_string(r.params.ekf.frame));
  std::fprintf(f, "  before           %7s  %7s  %7s\n", fmt(e0.rpy_deg[0]).c_str(), fmt(e0.rpy_deg[1]).c_str(),
               fmt(e0.rpy_deg[2]).c_str());
  if (comp)
    std::fprintf(f, "  after            %7s  %7s  %7s\n", fmt(e1.rpy_deg[0]).c_str(), fmt(e1.rpy_deg[1]).c_str(),
                 fmt(e1.rpy_deg[2]).c_str());
}

}  // namespace

namespace {

// --regulator offline: the whole file in memory (two passes).
int replay_loaded(const char* prog, const ReplayOptions& o, const core::EstimatorParams& p, const std::string& source,
                  ReplayPlot* plot) {
  io::ReplayData data;
  if (const int rc = read_recording(prog, o, data); rc != 0) return rc;
  io::EstimateCsvWriter writer;
  tools::RunOptions opt;
  if (const int rc = open_estimates(prog, o, p, source, writer, opt); rc != 0) return rc;
  opt.calibration = o.calibration;
  if (plot != nullptr)
    if (const int rc = plot_begin(prog, o, p, source, data, *plot, opt); rc != 0) return rc;
  set_progress(o, data, opt);
  tools::RunResult r;
  std::string error;
  if (!tools::run_estimator(data, p, opt, r, error)) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(error).c_str());
    return 1;
  }
  if (!writer.close()) {
    std::fprintf(stderr, "%s: %s: write failed\n", prog, o.out_path.c_str());
    return 1;
  }
  if (o.json) print_json(o, data, r, source);
  else print_text(o, data, r, source);
  return plot != nullptr ? plot_end(prog, o, *plot, r) : 0;
}

// The estimator over the recording as it is read: one row in memory at a time.
int replay_streamed(const char* prog, const ReplayOptions& o, const core::EstimatorParams& p, const std::string& source,
                    ReplayPlot* plot) {
  io::ReadOptions ro;
  ro.max_rows = o.max_samples;
  ro.allow_truncated_last_line = o.allow_truncated;
  if (!o.quiet) std::fprintf(stderr, "reading %s ...\n", o.file.c_str());
  io::ReplayStream stream;
  std::string error;
  bool hold = false;
  if (!stream.open(o.file, error, ro) || !io::recording_mag_hold(stream.info(), hold, error)) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(error).c_str());
    return 2;
  }
  io::EstimateCsvWriter writer;
  tools::RunOptions opt;
  if (const int rc = open_estimates(prog, o, p, source, writer, opt); rc != 0) return rc;
  opt.calibration = o.calibration;
  if (plot != nullptr)
    if (const int rc = plot_begin(prog, o, p, source, stream.info(), *plot, opt); rc != 0) return rc;
  tools::RowRunner runner(p, opt, stream.info().has_ref && stream.info().has_moving, hold);
  StreamProgress progress(o, stream);
  io::ReplayRow row;
  io::ReplayStream::Next n;
  while ((n = stream.next(row)) == io::ReplayStream::Next::Row) {
    if (!runner.step(row, error)) {
      (void)writer.close();
      std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(error).c_str());
      return 1;
    }
    progress.update(false);
  }
  const bool closed = writer.close();
  if (n == io::ReplayStream::Next::Error) {
    std::fprintf(stderr, "%s: %s (%zu rows replayed before it%s)\n", prog, stream.error().c_str(), stream.rows(),
                 o.out_path.empty() ? "" : ", their estimates written");
    return 2;
  }
  progress.update(true);
  if (!o.quiet)
    for (const auto& w : stream.info().warnings) std::fprintf(stderr, "warning: %s\n", w.text.c_str());
  if (!closed) {
    std::fprintf(stderr, "%s: %s: write failed\n", prog, o.out_path.c_str());
    return 1;
  }
  tools::RunResult r;
  if (!runner.finish(o.file, r, error)) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(error).c_str());
    return 1;
  }
  if (o.json) print_json(o, stream.info(), r, source);
  else print_text(o, stream.info(), r, source);
  return plot != nullptr ? plot_end(prog, o, *plot, r) : 0;
}

}  // namespace

int cmd_replay(int argc, char** argv) {
  const core::EstimatorParams defaults = io::default_params();
  CLI::App app{replay_help(defaults), argv[0]};
  ReplayOptions o;
  add_replay_options(app, o, defaults);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli_parse_error(app, e, argv[0]);
  }
  const char* prog = argv[0];
  if (o.json && o.out_path == "-") {
    std::fprintf(stderr, "%s: --json and --out - both write to stdout; choose one\n", prog);
    return 2;
  }
  if (const std::string e = io::check_distinct_paths({{"FILE", o.file, false},
                                                      {"--params", o.params_path, false},
                                                      {"--calibration", o.calibration_path, false},
                                                      {"--out", o.out_path, true}, {"--plot", o.plot_path, true}});
      !e.empty()) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(e).c_str());
    return 2;
  }
  core::EstimatorParams p;
  std::string source, error;
  if (!tools::resolve_params(o.params_path, o.estimator, o.regulator, p, source, error)) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(error).c_str());
    return 2;
  }
  if (!tools::load_calibration_option(o.calibration_path, o.calibration, o.calibration_note, error)) {
    std::fprintf(stderr, "%s: %s\n", prog, io::shown_message(error).c_str());
    return 2;
  }
  if (o.no_bias_learning) {
    core::disable_gyro_bias_learning(p);
    o.calibration_note += (o.calibration_note.empty() ? "" : "\n") + io::bias_learning_off_note(o.calibration);
  }
  ReplayPlot plot;
  if (const int rc = plot_prepare(prog, o, plot); rc != 0) return rc;
  ReplayPlot* pl = o.plot_path.empty() ? nullptr : &plot;
  const bool whole_file = p.kind == core::EstimatorKind::EkfComp && p.comp.regulator == core::Regulator::Offline;
  const int rc = whole_file ? replay_loaded(prog, o, p, source, pl) : replay_streamed(prog, o, p, source, pl);
  return rc;
}

}  // namespace ahrs::firmware
