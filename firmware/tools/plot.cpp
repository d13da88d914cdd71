// The plot data of `ahrs replay --plot` / `ahrs eval --plots` and the run of the drawing script.
#include "ahrs/firmware/tools/plot.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <utility>

#include "ahrs/core/metrics.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/shown.hpp"

#ifndef AHRS_SOURCE_SCRIPTS_DIR
#define AHRS_SOURCE_SCRIPTS_DIR ""
#endif

namespace ahrs::firmware::tools {

namespace fs = std::filesystem;

namespace {
constexpr float kNan = std::numeric_limits<float>::quiet_NaN();
constexpr double kRad2Deg = 180.0 / 3.14159265358979323846;
constexpr const char* kScriptName = "plot_attitude.py";
constexpr int kExitNoMatplotlib = 3;  // plot_attitude.py: matplotlib or numpy cannot be imported
constexpr const char* kInstall = "install Debian's python3-matplotlib (sudo apt-get install python3-matplotlib)";

void put(std::FILE* f, float v) {
  if (std::isnan(v)) std::fputs(",nan", f);
  else std::fprintf(f, ",%.4f", static_cast<double>(v));
}
}  // namespace

// ---- per-row values ----------------------------------------------------------------------------

core::Vec3f reference_euler_deg(const core::Quatf& ref_enu, core::NavFrame frame) noexcept {
  core::Quatd r = core::to_quatd(ref_enu);
  if (!core::all_finite(ref_enu) || !core::quat_normalise(r)) return {kNan, kNan, kNan};
  const core::Vec3d e = core::euler_zyx_deg(core::enu_to_nav(r, frame));
  return {static_cast<float>(e[0]), static_cast<float>(e[1]), static_cast<float>(e[2])};
}

PlotSample plot_sample(const core::Quatf& est_enu, const core::Vec3f& euler_deg, const core::Quatf& ref_enu,
                       core::NavFrame frame) noexcept {
  PlotSample s{};
  core::Vec3d de{};
  const bool euler_ok = core::euler_error_deg(euler_deg, ref_enu, frame, de);
  for (std::size_t c = 0; c < 3; ++c) {
    s.rpy_deg[c] = euler_deg[c];
    s.err_deg[c] = euler_ok ? static_cast<float>(de[c]) : kNan;
  }
  core::BroadError be;
  const bool broad_ok = core::broad_error(est_enu, ref_enu, be);
  s.total_err_deg = broad_ok ? static_cast<float>(be.total_rad * kRad2Deg) : kNan;
  s.incl_err_deg = broad_ok ? static_cast<float>(be.inclination_rad * kRad2Deg) : kNan;
  return s;
}

PlotSample plot_sample_of(const core::Output& o, bool comp, const core::Quatf& ref_enu, core::NavFrame frame) noexcept {
  if (!comp) return plot_sample(o.q, o.euler_deg, ref_enu, frame);
  // Scored as the metrics score it: the compensated Euler angles as an orientation.
  return plot_sample(core::enu_quat_from_euler_deg(o.euler_comp_deg, frame), o.euler_comp_deg, ref_enu, frame);
}

const char* frame_name(core::NavFrame frame) noexcept { return frame == core::NavFrame::Ned ? "NED" : "ENU"; }

std::string rmse_metadata(const core::AccuracyMetric& m) {
  const core::BroadRmse b = m.broad();
  const core::EulerRmse e = m.euler();
  char v[256];
  std::snprintf(v, sizeof v, "total=%.4f heading=%.4f inclination=%.4f roll=%.4f pitch=%.4f yaw=%.4f n=%zu",
                b.total_deg, b.heading_deg, b.inclination_deg, e.rpy_deg[0], e.rpy_deg[1], e.rpy_deg[2], b.n);
  return v;
}

// ---- the plot-data file -------------------------------------------------------------------------

PlotDataWriter::~PlotDataWriter() {
  if (f_ != nullptr) (void)std::fclose(f_);
}

bool PlotDataWriter::open(const std::string& path, std::string& error) {
  f_ = std::fopen(path.c_str(), "we");
  if (f_ == nullptr) {
    error = path + ": cannot open for writing: " + std::strerror(errno);
    return false;
  }
  path_ = path;
  return true;
}

void PlotDataWriter::metadata(const std::string& key, const std::string& value) {
  std::string v = value;
  for (char& ch : v)
    if (ch == '\n' || ch == '\r') ch = ' ';
  std::fprintf(f_, "# %s: %s\n", key.c_str(), v.c_str());
}

void PlotDataWriter::header(const std::vector<PlotSeries>& series) {
  std::string s;
  for (const auto& x : series) s += (s.empty() ? "" : ";") + x.key + "=" + x.label;
  metadata("series", s);
  std::fputs("t_s,moving,ref_roll_deg,ref_pitch_deg,ref_yaw_deg", f_);
  for (const auto& x : series) {
    const char* k = x.key.c_str();
    std::fprintf(f_, ",%s_roll_deg,%s_pitch_deg,%s_yaw_deg,%s_err_roll_deg,%s_err_pitch_deg,%s_err_yaw_deg", k, k, k, k,
                 k, k);
    std::fprintf(f_, ",%s_total_err_deg,%s_incl_err_deg", k, k);
  }
  std::fputc('\n', f_);
}

void PlotDataWriter::row(double t_s, bool moving, const core::Vec3f& ref_rpy_deg, const PlotSample* samples,
                         std::size_t n) {
  std::fprintf(f_, "%.6f,%d", t_s, moving ? 1 : 0);
  for (float v : ref_rpy_deg) put(f_, v);
  for (std::size_t i = 0; i < n; ++i) {
    for (float v : samples[i].rpy_deg) put(f_, v);
    for (float v : samples[i].err_deg) put(f_, v);
    put(f_, samples[i].total_err_deg);
    put(f_, samples[i].incl_err_deg);
  }
  std::fputc('\n', f_);
}

bool PlotDataWriter::close(std::string& error) {
  if (f_ == nullptr) return true;
  const bool failed = std::ferror(f_) != 0;
  const int saved = errno;
  const bool closed = std::fclose(f_) == 0;
  f_ = nullptr;
  if (failed || !closed) {
    error = path_ + ": write failed: " + std::strerror(failed ? saved : errno);
    return false;
  }
  return true;
}

// ---- the script ---------------------------------------------------------------------------------

namespace {

enum class Output { ToStderr, Silent };

// Runs argv (PATH searched) and waits: its exit status, 128 + signal, or -1 with `err` (errno of
// the start, e.g. ENOENT).
int spawn_wait(const std::vector<std::string>& argv, Output out, int& err) {
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  if (out == Output::Silent) {
    posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&fa, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  } else {
    posix_spawn_file_actions_adddup2(&fa, STDERR_FILENO, STDOUT_FILENO);
  }
  std::vector<char*> args;
  args.reserve(argv.size() + 1);
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  std::fflush(stdout);
  std::fflush(stderr);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, args[0], &fa, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) {
    err = rc;
    return -1;
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) {
      err = errno;
      return -1;
    }
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
}

std::vector<std::string> script_candidates() {
  std::vector<std::string> c;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) c.push_back((exe.parent_path().parent_path() / "share" / "ahrs" / kScriptName).string());
  if (std::strlen(AHRS_SOURCE_SCRIPTS_DIR) != 0) c.push_back(std::string(AHRS_SOURCE_SCRIPTS_DIR) + "/" + kScriptName);
  c.push_back(std::string("/usr/share/ahrs/") + kScriptName);
  return c;
}

bool find_script(std::string& script, std::string& error) {
  if (const char* env = std::getenv("AHRS_PLOT_SCRIPT"); env != nullptr && *env != '\0') {
    std::error_code ec;
    if (!fs::is_regular_file(env, ec)) {
      error = std::string("AHRS_PLOT_SCRIPT='") + env + "': no such file";
      return false;
    }
    script = env;
    return true;
  }
  std::string tried;
  for (const auto& c : script_candidates()) {
    std::error_code ec;
    if (fs::is_regular_file(c, ec)) {
      script = c;
      return true;
    }
    tried += (tried.empty() ? "" : ", ") + c;
  }
  error = std::string("the drawing script ") + kScriptName + " was not found (looked for " + tried +
          "; the .deb installs it in /usr/share/ahrs; AHRS_PLOT_SCRIPT=PATH names another)";
  return false;
}

}  // namespace

bool PlotScript::find(std::string& error) {
  if (!find_script(script_, error)) return false;
  std::vector<std::string> pythons;
  if (const char* env = std::getenv("AHRS_PYTHON"); env != nullptr && *env != '\0') pythons.emplace_back(env);
  else pythons = {"python3", "/usr/bin/python3"};
  std::string none, without;
  for (const auto& py : pythons) {
    int err = 0;
    const int rc = spawn_wait({py, script_, "check"}, Output::Silent, err);
    if (rc == 0) {
      python_ = py;
      return true;
    }
    std::string& list = rc == kExitNoMatplotlib ? without : none;
    list += (list.empty() ? "" : ", ") + py + (rc < 0 ? std::string(" (") + std::strerror(err) + ")"
                                                      : rc == kExitNoMatplotlib ? "" : " (exit " + std::to_string(rc) + ")");
  }
  if (!without.empty())
    error = "matplotlib (or numpy) cannot be imported by " + without + ": " + kInstall;
  else
    error = "no usable python3 (tried " + none + "): " + kInstall + "; AHRS_PYTHON=PATH names an interpreter";
  return false;
}

bool PlotScript::run(const std::vector<std::string>& args, std::string& error) const {
  std::vector<std::string> argv{python_, script_};
  argv.insert(argv.end(), args.begin(), args.end());
  int err = 0;
  const int rc = spawn_wait(argv, Output::ToStderr, err);
  if (rc == 0) return true;
  if (rc < 0) error = python_ + ": cannot start: " + std::strerror(err);
  else if (rc == kExitNoMatplotlib) error = script_ + ": matplotlib cannot be imported: " + kInstall;
  else error = script_ + " failed (exit " + std::to_string(rc) + "; its message is above)";
  return false;
}

// ---- folders and names ----------------------------------------------------------------------------

TempDir::~TempDir() {
  if (path_.empty()) return;
  std::error_code ec;
  fs::remove_all(path_, ec);
}

bool TempDir::create(std::string& error) {
  const char* base = std::getenv("TMPDIR");
  std::string tmpl = std::string(base != nullptr && *base != '\0' ? base : "/tmp") + "/ahrs-plot-XXXXXX";
  std::vector<char> buf(tmpl.begin(), tmpl.end());
  buf.push_back('\0');
  if (::mkdtemp(buf.data()) == nullptr) {
    error = tmpl + ": cannot create a temporary folder: " + std::strerror(errno);
    return false;
  }
  path_ = buf.data();
  return true;
}

namespace {
bool ends_with_ci(const std::string& s, const char* suffix) {
  const std::size_t n = std::strlen(suffix);
  if (s.size() <= n) return false;
  for (std::size_t i = 0; i < n; ++i)
    if (std::tolower(static_cast<unsigned char>(s[s.size() - n + i])) != suffix[i]) return false;
  return true;
}

std::string writable_folder(const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) return "folder '" + io::shown(dir.string()) + "' does not exist";
  if (!fs::is_directory(dir, ec)) return "'" + io::shown(dir.string()) + "' is not a folder";
  if (::access(dir.c_str(), W_OK | X_OK) != 0)
    return "folder '" + io::shown(dir.string()) + "' is not writable: " + std::strerror(errno);
  return {};
}
}  // namespace

std::string check_plot_file(const std::string& path) {
  const std::string what = "--plot '" + io::shown(path) + "': ";
  if (!ends_with_ci(path, ".png") && !ends_with_ci(path, ".svg"))
    return what + "expected a file name ending in .png or .svg";
  std::error_code ec;
  if (fs::is_directory(path, ec)) return what + "is a folder";
  const fs::path parent = fs::path(path).parent_path();
  const std::string e = writable_folder(parent.empty() ? fs::path(".") : parent);
  return e.empty() ? e : what + e;
}

std::string prepare_plot_dir(const std::string& dir) {
  const std::string what = "--plots '" + io::shown(dir) + "': ";
  std::error_code ec;
  if (dir.empty()) return "--plots: expected a folder";
  if (fs::exists(dir, ec)) {
    const std::string e = writable_folder(dir);
    return e.empty() ? e : what + e;
  }
  const fs::path parent = fs::path(dir).parent_path();
  if (const std::string e = writable_folder(parent.empty() ? fs::path(".") : parent); !e.empty())
    return what + "cannot be created: " + e;
  if (!fs::create_directory(dir, ec)) return what + "cannot be created: " + ec.message();
  return {};
}

std::string plot_file_stem(const std::string& trial, std::vector<std::string>& used) {
  std::string s;
  for (const char ch : trial) {
    const bool keep = std::isalnum(static_cast<unsigned char>(ch)) != 0 || ch == '.' || ch == '_' || ch == '-';
    s += keep ? ch : '_';
  }
  if (s.empty() || s[0] == '.' || s == "summary") s = "recording_" + s;
  std::string name = s;
  for (int k = 2;; ++k) {
    bool taken = false;
    for (const auto& u : used) taken = taken || u == name;
    if (!taken) break;
    name = s + "-" + std::to_string(k);
  }
  used.push_back(name);
  return name;
}

// ---- a loaded recording's plot data ------------------------------------------------------------

namespace {
struct RunSeries {
  std::vector<PlotSample> raw, comp;
  RunResult result;
};

bool collect(const io::ReplayData& data, const PlotRun& run, const RunOptions& options, std::size_t n, RunSeries& out,
             std::string& error) {
  const core::NavFrame frame = run.params.ekf.frame;
  const bool want_raw = !run.raw.key.empty(), want_comp = !run.comp.key.empty();
  out.raw.assign(want_raw ? n : 0, PlotSample{});
  out.comp.assign(want_comp ? n : 0, PlotSample{});
  RunOptions ro = options;
  ro.max_samples = n;
  ro.estimates = nullptr;
  ro.progress = nullptr;
  ro.collect_fit = false;
  ro.placebo = nullptr;
  ro.on_row = [&](std::size_t i, const io::ReplayRow& row, const core::Output& o) {
    if (i >= n) return false;
    if (want_raw) out.raw[i] = plot_sample_of(o, false, row.ref_q, frame);
    if (want_comp) out.comp[i] = plot_sample_of(o, true, row.ref_q, frame);
    return true;
  };
  return run_estimator(data, run.params, ro, out.result, error);
}
}  // namespace

bool write_plot_data(const io::ReplayData& data, const std::vector<PlotRun>& runs, const RunOptions& options,
                     const std::vector<std::pair<std::string, std::string>>& meta, const std::string& path,
                     std::vector<PlotSeriesRmse>& rmse, std::string& error) {
  const std::size_t n =
      options.max_samples != 0 ? std::min(options.max_samples, data.rows.size()) : data.rows.size();
  std::vector<RunSeries> got(runs.size());
  for (std::size_t k = 0; k < runs.size(); ++k)
    if (!collect(data, runs[k], options, n, got[k], error)) return false;
  PlotDataWriter w;
  if (!w.open(path, error)) return false;
  for (const auto& [k, v] : meta) w.metadata(k, v);
  std::vector<PlotSeries> series;
  std::vector<const std::vector<PlotSample>*> columns;
  rmse.clear();
  for (std::size_t k = 0; k < runs.size(); ++k) {
    const std::pair<const PlotSeries*, bool> parts[2] = {{&runs[k].raw, false}, {&runs[k].comp, true}};
    for (const auto& [s, comp] : parts) {
      if (s->key.empty()) continue;
      const core::AccuracyMetric& m = comp ? got[k].result.comp : got[k].result.raw;
      w.metadata("rmse_" + s->key, rmse_metadata(m));
      series.push_back(*s);
      columns.push_back(comp ? &got[k].comp : &got[k].raw);
      rmse.push_back({s->key, m.broad()});
    }
  }
  w.header(series);
  const core::NavFrame frame = runs.empty() ? core::NavFrame::Enu : runs[0].params.ekf.frame;
  std::vector<PlotSample> row(columns.size());
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t c = 0; c < columns.size(); ++c) row[c] = (*columns[c])[i];
    const io::ReplayRow& r = data.rows[i];
    w.row(r.t_s, r.moving == 1, reference_euler_deg(r.ref_q, frame), row.data(), row.size());
  }
  return w.close(error);
}

// ---- ahrs eval --plots ------------------------------------------------------------------------

namespace {
// What is drawn for one evaluated file, as the tables score it.
std::vector<PlotRun> eval_runs(const core::EstimatorParams& base, const FileEval& f, std::size_t files) {
  if (base.kind != core::EstimatorKind::EkfComp)
    return {{base, {"est", base.kind == core::EstimatorKind::Robust ? "robust" : "EKF"}, {}}};
  core::EstimatorParams pin = base, pcv = base;
  pin.comp = f.gains_in;
  pcv.comp = f.gains_cv;
  pin.comp.regulator = pcv.comp.regulator = base.comp.regulator;
  std::vector<PlotRun> runs{{pin, {"ekf", "EKF (before the compensator)"},
                             {"comp_in", "after the compensator fitted on this file (in-sample)"}}};
  if (files >= 2) runs.push_back({pcv, {}, {"comp_cv", "after the compensator fitted on the other files (cross-validated)"}});
  return runs;
}

std::string estimator_text(const core::EstimatorParams& base) {
  std::string s(core::to_string(base.kind));
  if (base.kind == core::EstimatorKind::EkfComp) s += std::string(", regulator ") + io::to_string(base.comp.regulator);
  return s;
}

bool write_summary(const std::string& path, const std::vector<FileEval>& ev, const std::vector<PlotRun>& runs,
                   const std::vector<std::vector<PlotSeriesRmse>>& rmse, const core::EstimatorParams& base,
                   const std::string& source, std::size_t max_samples, std::string& error) {
  std::FILE* f = std::fopen(path.c_str(), "we");
  if (f == nullptr) {
    error = path + ": cannot open for writing: " + std::strerror(errno);
    return false;
  }
  std::string series;
  for (const auto& r : runs)
    for (const PlotSeries* s : {&r.raw, &r.comp})
      if (!s->key.empty()) series += (series.empty() ? "" : ";") + s->key + "=" + s->label;
  std::fprintf(f, "# estimator: %s\n# params: %s\n# series: %s\ntrial,series,total_deg,inclination_deg\n",
               estimator_text(base).c_str(), source.c_str(), series.c_str());
  if (max_samples != 0) std::fprintf(f, "# max_samples: %zu\n", max_samples);  // only the first rows of each file
  for (std::size_t i = 0; i < ev.size(); ++i)
    for (const auto& s : rmse[i])
      std::fprintf(f, "%s,%s,%.4f,%.4f\n", ev[i].trial.c_str(), s.key.c_str(), s.rmse.total_deg, s.rmse.inclination_deg);
  const bool ok = std::ferror(f) == 0;
  if (std::fclose(f) != 0 || !ok) {
    error = path + ": write failed";
    return false;
  }
  return true;
}
}  // namespace

bool write_eval_plots(const std::vector<io::ReplayData>& data, const std::vector<FileEval>& ev,
                      const core::EstimatorParams& base, const EvalPlotOptions& options, const PlotScript& script,
                      std::string& error) {
  TempDir tmp;
  if (!tmp.create(error)) return false;
  const std::size_t n = data.size();
  std::vector<std::string> stems, errs(n);
  for (const auto& f : ev) (void)plot_file_stem(f.trial, stems);
  std::vector<std::vector<PlotSeriesRmse>> rmse(n);
  std::vector<char> ok(n, 0);
  parallel_for(n, options.threads, [&](std::size_t i) {
    const std::vector<std::pair<std::string, std::string>> meta{
        {"trial", ev[i].trial}, {"file", data[i].path}, {"estimator", estimator_text(base)},
        {"params", options.source}, {"euler_frame", frame_name(base.ekf.frame)}};
    ok[i] = write_plot_data(data[i], eval_runs(base, ev[i], n), options.run, meta,
                            tmp.path() + "/" + stems[i] + ".csv", rmse[i], errs[i])
                ? 1
                : 0;
  });
  for (std::size_t i = 0; i < n; ++i)
    if (!ok[i]) {
      error = errs[i];
      return false;
    }
  if (n != 0 && !write_summary(tmp.path() + "/summary.csv", ev, eval_runs(base, ev[0], n), rmse, base, options.source,
                                options.run.max_samples, error))
    return false;
  std::vector<std::string> args{"eval", "--data-dir", tmp.path(), "--out-dir", options.out_dir};
  if (options.quiet) args.emplace_back("--quiet");
  return script.run(args, error);
}

}  // namespace ahrs::firmware::tools
