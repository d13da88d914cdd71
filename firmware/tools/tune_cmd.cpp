// ahrs tune FILES...|DIR [--out PARAMS.toml] [--cross-validate] [--ekf] ...
#include <CLI/CLI.hpp>

#include "ahrs/firmware/cli_error.hpp"
#include <algorithm>
#include <cmath>
#include <iterator>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/estimator_params.hpp"
#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/firmware/commands.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/tools/evaluation.hpp"
#include "ahrs/firmware/tools/progress.hpp"
#include "ahrs/firmware/tools/report.hpp"

namespace ahrs::firmware {
namespace tools {
bool resolve_params(const std::string& params_path, const std::string& estimator, const std::string& regulator,
                    core::EstimatorParams& p, std::string& source, std::string& error);

namespace {

// The EKF parameters `--ekf` searches: kEkfFields' tune positions (attitude_estimator.hpp).
constexpr std::size_t kNumSearch = core::tune_count<core::EkfParams>(core::kEkfFields);

const char* search_name(std::size_t j) { return core::tune_field<core::EkfParams>(core::kEkfFields, j)->key; }

float& search_param(core::EkfParams& e, std::size_t j) {
  return e.*(core::tune_field<core::EkfParams>(core::kEkfFields, j)->num);
}

struct Search {
  std::vector<const io::ReplayData*> data;
  core::EstimatorParams base{};
  unsigned threads = 0;
  std::size_t max_samples = 0;
  bool quiet = false;
  std::map<std::array<float, kNumSearch>, double> cache;
  std::size_t evaluations = 0;
  Progress* progress = nullptr;

  bool cost(const core::EkfParams& e, double& c, std::string& error) {
    std::array<float, kNumSearch> key{};
    core::EkfParams tmp = e;
    for (std::size_t j = 0; j < kNumSearch; ++j) key[j] = search_param(tmp, j);
    if (auto it = cache.find(key); it != cache.end()) {
      c = it->second;
      return true;
    }
    core::EstimatorParams p = base;
    p.ekf = e;
    if (!mean_total_rmse(data, p, threads, max_samples, c, error)) return false;
    cache[key] = c;
    ++evaluations;
    if (progress != nullptr) {
      std::string item;
      char v[64];
      for (std::size_t j = 0; j < kNumSearch; ++j) {
        std::snprintf(v, sizeof v, "%s=%.4g ", search_name(j), static_cast<double>(key[j]));
        item += v;
      }
      std::snprintf(v, sizeof v, "-> mean total %.4f deg", c);
      progress->step(item + v);
    }
    return true;
  }
};

// Coordinate search in log space (factors 4, 2, sqrt 2) on the mean BROAD total RMSE of the EKF.
bool ekf_search(const std::vector<const io::ReplayData*>& files, const core::EstimatorParams& base, unsigned threads,
                std::size_t max_samples, bool quiet, const std::string& label, core::EkfParams& best,
                std::string& flat, std::string& error) {
  Search s;
  s.data = files;
  s.base = base;
  s.threads = threads;
  s.max_samples = max_samples;
  s.quiet = quiet;
  Progress progress(label.empty() ? std::string("ekf search") : "ekf search, " + label, 0, quiet);
  s.progress = &progress;
  best = base.ekf;
  double best_c = 0.0;
  // A range, as in the robust search: a factor ends after a sweep without an improvement (6 at most),
  // and the flatness check at the end costs 2 passes per parameter (fewer when cached).
  constexpr std::size_t kFactors = 3, kMaxSweeps = 6, kSweep = 2 * kNumSearch;
  progress.set_bound(kFactors * kSweep + kSweep, 1 + kFactors * kMaxSweeps * kSweep + kSweep);
  if (!s.cost(best, best_c, error)) return false;
  const double start_c = best_c;
  std::size_t fi = 0;
  for (const double f : {4.0, 2.0, std::sqrt(2.0)}) {
    for (std::size_t sweep = 0; sweep < kMaxSweeps; ++sweep) {
      bool improved = false;
      for (std::size_t j = 0; j < kNumSearch; ++j) {
        const std::size_t rest = 2 * (kNumSearch - j - 1), later = kFactors - fi - 1;
        progress.set_bound(rest + (improved ? kSweep : 0) + later * kSweep + kSweep,
                           s.evaluations + 2 + rest + kSweep * (kMaxSweeps - 1 - sweep) +
                               later * kSweep * kMaxSweeps + kSweep);
        for (const double m : {f, 1.0 / f}) {
          core::EkfParams t = best;
          search_param(t, j) = static_cast<float>(static_cast<double>(search_param(t, j)) * m);
          if (!(search_param(t, j) > 0.0f)) continue;
          double c = 0.0;
          if (!s.cost(t, c, error)) return false;
          if (c < best_c - 1e-6) {
            best = t;
            best_c = c;
            improved = true;
            break;
          }
        }
      }
      if (!improved) break;
    }
    ++fi;
  }
  flat = "EKF search over " + std::to_string(files.size()) + " files: mean BROAD total RMSE " + fmt(start_c, 4) +
         " -> " + fmt(best_c, 4) + " deg (" + std::to_string(s.evaluations) +
         " evaluations); flatness at the optimum,\ncost change for each parameter / sqrt2 and x sqrt2:\n";
  for (std::size_t j = 0; j < kNumSearch; ++j) {
    double c[2] = {0.0, 0.0};
    int k = 0;
    for (const double m : {1.0 / std::sqrt(2.0), std::sqrt(2.0)}) {
      core::EkfParams t = best;
      search_param(t, j) = static_cast<float>(static_cast<double>(search_param(t, j)) * m);
      if (!s.cost(t, c[k++], error)) return false;
    }
    char line[200];
    std::snprintf(line, sizeof line, "  %-13s %-10.4g  %+.2f %% / %+.2f %%\n", search_name(j),
                  static_cast<double>(search_param(best, j)), 100.0 * (c[0] - best_c) / best_c,
                  100.0 * (c[1] - best_c) / best_c);
    flat += line;
  }
  return true;
}

// ---- robust estimator: coordinate search over g_robust_search (log space), cost = mean over the
// files of (total + inclination) RMSE, so that neither the heading nor the tilt is traded away.
// The parameters searched: kRobustFields' tune positions (robust_estimator.hpp), or the list of
// `--robust-search`.
std::vector<std::string> default_robust_search() {
  std::vector<std::string> names;
  for (std::size_t j = 0; j < core::tune_count<core::RobustParams>(core::kRobustFields); ++j)
    names.emplace_back(core::tune_field<core::RobustParams>(core::kRobustFields, j)->key);
  return names;
}
std::vector<std::string> g_robust_search = default_robust_search();

std::string join(const std::vector<std::string>& names) {
  std::string s;
  for (const std::string& n : names) s += (s.empty() ? "" : ",") + n;
  return s;
}

// The [robust] number parameter `key`, or nullptr.
const core::ParamField<core::RobustParams>* robust_number(const std::string& key) {
  for (const auto& f : core::kRobustFields)
    if (f.type == core::ParamType::Number && key == f.key) return &f;
  return nullptr;
}

float& robust_param(core::RobustParams& r, std::size_t j) {
  return r.*(robust_number(g_robust_search[j])->num);  // every name was checked against the table
}

bool robust_cost(const std::vector<const io::ReplayData*>& files, const core::EstimatorParams& p, unsigned threads,
                 std::size_t max_samples, double& cost, double& total, double& incl, std::string& error) {
  MeanRmse m;
  if (!mean_rmse(files, p, threads, max_samples, m, error)) return false;
  total = m.total_deg;
  incl = m.inclination_deg;
  cost = total + incl;
  return true;
}

bool robust_search(const std::vector<const io::ReplayData*>& files, const core::EstimatorParams& base, unsigned threads,
                   std::size_t max_samples, bool quiet, std::initializer_list<double> factors,
                   core::RobustParams& best, std::string& report, std::string& error) {
  core::EstimatorParams p = base;
  best = base.robust;
  double best_c = 0.0, tot = 0.0, inc = 0.0;
  Progress progress("robust search", 0, quiet);
  if (!robust_cost(files, p, threads, max_samples, best_c, tot, inc, error)) return false;
  const double start_c = best_c, start_t = tot, start_i = inc;
  std::size_t evals = 1;
  // The number of passes is known only as a range: a factor ends after its first sweep without an
  // improvement (at least 2 passes per parameter), after 8 sweeps at most.
  const std::size_t per_sweep = 2 * g_robust_search.size(), n_factors = factors.size();
  constexpr int kMaxSweeps = 8;
  {
    char item[160];
    std::snprintf(item, sizeof item, "start -> total %.4f incl %.4f deg (cost: their sum)", tot, inc);
    progress.step(item);
  }
  std::size_t fi = 0;
  for (const double f : factors) {
    for (int sweep = 0; sweep < kMaxSweeps; ++sweep) {
      bool improved = false;
      for (std::size_t j = 0; j < g_robust_search.size(); ++j) {
        const std::size_t rest = 2 * (g_robust_search.size() - j - 1);
        const std::size_t later = n_factors - fi - 1;
        progress.set_bound(rest + (improved ? per_sweep : 0) + later * per_sweep,
                           evals + 2 + rest + per_sweep * static_cast<std::size_t>(kMaxSweeps - 1 - sweep) +
                               later * per_sweep * kMaxSweeps);
        for (const double m : {f, 1.0 / f}) {
          p.robust = best;
          float& v = robust_param(p.robust, j);
          v = static_cast<float>(static_cast<double>(v) * m);
          if (!core::validate_params(p).empty()) continue;
          double c = 0.0, t = 0.0, i = 0.0;
          if (!robust_cost(files, p, threads, max_samples, c, t, i, error)) return false;
          ++evals;
          char item[200];
          std::snprintf(item, sizeof item, "%s x %.3g -> total %.4f incl %.4f deg (best total+incl %.4f)",
                        g_robust_search[j].c_str(), m, t, i, best_c);
          progress.step(item);
          if (c < best_c - 1e-5) {
            best = p.robust;
            best_c = c;
            tot = t;
            inc = i;
            improved = true;
            break;
          }
        }
      }
      if (!improved) break;
    }
    ++fi;
  }
  progress.finish();
  char line[256];
  std::snprintf(line, sizeof line,
                "robust search over %zu files (%zu evaluations): mean total / inclination RMSE %.4f / %.4f -> "
                "%.4f / %.4f deg\n", files.size(), evals, start_t, start_i, tot, inc);
  report = line;
  (void)start_c;
  return true;
}

// ---- the command ------------------------------------------------------------------------------

struct TuneOptions {
  std::vector<std::string> inputs;
  std::string out_path = "-", params_path, estimator = "ekf+comp", search_list, register_path;
  bool cross = false, ekf = false, robust = false, quiet = false;
  unsigned threads = 0;
  std::size_t max_samples = 0;
};

constexpr const char* kTuneHelp =
    "Fits the compensator gains the paper's way, made reproducible: the predicted error u = Kp Psi + Ki "
    "int(Psi)\n"
    "+ eps is linear in (Kp, Ki, eps), so per channel (roll, pitch, yaw) a least-squares fit of the EKF's "
    "wrapped\n"
    "Euler error (estimate - reference, moving samples with a finite reference) on [Psi, int Psi, 1], pooled "
    "over\n"
    "all the given files. Writes a params file (--out; stdout without it) with the EKF parameters used and "
    "the\n"
    "fitted gains (regulator \"fixed\"). --cross-validate adds a leave-one-file-out table; --ekf first "
    "searches\n"
    "the [ekf] parameters of `ahrs params` marked tune (coordinate search in log space on the mean BROAD "
    "total RMSE of the "
    "EKF).\n"
    "EKF parameters start from --params, else the built-in firmware/tools/default_params.toml. "
    "Deterministic.\n"
    "The compensator corrects the EKF: when the starting parameters select an estimator without one "
    "(\"robust\",\n"
    "the built-in default), the fit runs the EKF of the same parameters ([ekf]), says so on stderr and in "
    "the\n"
    "file's comment, and the file selects --estimator (default ekf+comp). --estimator robust is refused "
    "(exit 2):\n"
    "--robust searches the robust estimator's own parameters.\n"
    "Every recording is loaded into memory (the search replays each file many times); `ahrs replay` streams.";

void add_tune_options(CLI::App& app, TuneOptions& o) {
  app.add_option("FILES", o.inputs, "recordings with a reference, or folders of them")->required();
  app.add_option("--out", o.out_path, "params file to write ('-' = stdout)")->capture_default_str();
  app.add_option("--params", o.params_path, "starting parameters (TOML) instead of the built-in ones");
  app.add_option("--estimator", o.estimator,
                 "estimator written to the params file: ekf | ekf+comp (the compensator is fitted on the EKF "
                 "whatever the starting parameters select)")
      ->capture_default_str();
  app.add_flag("--cross-validate", o.cross, "leave-one-file-out: fit on the others, apply to the left-out file; table");
  app.add_flag("--ekf", o.ekf, "search the EKF parameters first (about 50 EKF passes over the files; with --cross-validate also one search per left-out file: minutes; progress on stderr)");
  app.add_flag("--robust", o.robust, "search the robust estimator's parameters instead (coordinate search in log space on the mean total + inclination RMSE, about 150 passes over the files; with --cross-validate one more search per left-out file: tens of minutes; progress on stderr); writes estimator \"robust\"");
  app.add_option(
      "--robust-search", o.search_list,
      "with --robust: the [robust] parameters to search, comma-separated, instead of the built-in list " +
          join(default_robust_search()) +
          " (each must be > 0 at the start: the search is multiplicative; `ahrs params` lists them all)");
  app.add_option("--register-path", o.register_path,
                 "with --robust: DIR holds each file's register-path twin under the same name (what the firmware sees "
                 "on a board: the simulated chip's int16 samples, the AK8963 at 100 Hz held; scripts/register-path-set "
                 "writes them); the search minimises the mean over both, and leave-one-file-out leaves both out and "
                 "reports both");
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

// --robust-search LIST into g_robust_search and the search flags; 0, else the exit status.
int check_search_options(const char* prog, const TuneOptions& o) {
  if (!o.search_list.empty()) {
    if (!o.robust) {
      std::fprintf(stderr, "%s: --robust-search needs --robust\n", prog);
      return 2;
    }
    const std::string& list = o.search_list;
    g_robust_search.clear();
    std::size_t a = 0;
    while (a <= list.size()) {
      const std::size_t b = std::min(list.find(',', a), list.size());
      const std::string k = list.substr(a, b - a);
      if (robust_number(k) == nullptr) {
        std::fprintf(stderr, "%s: --robust-search: '%s' is not a [robust] number parameter\n", prog,
                     io::shown(k).c_str());
        return 2;
      }
      g_robust_search.push_back(k);
      a = b + 1;
    }
  }
  if (!o.register_path.empty() && !o.robust) {
    std::fprintf(stderr, "%s: --register-path needs --robust\n", prog);
    return 2;
  }
  if (o.robust && o.ekf) {
    std::fprintf(stderr, "%s: --robust and --ekf search different estimators: give one\n", prog);
    return 2;
  }
  return 0;
}

// With --register-path, data holds the files then their twins in the same order: data[i + g_files]
// is the twin of data[i]; g_files = data.size() without twins.
std::size_t g_files = 0;

// The starting parameters, the estimator to write and the recordings; 0, else the exit status.
int load_tune_inputs(const char* prog, const TuneOptions& o, core::EstimatorParams& base, std::string& source,
                     core::EstimatorKind& out_kind, std::vector<std::string>& files,
                     std::vector<io::ReplayData>& data) {
  std::string error;
  if (!resolve_params(o.params_path, "", "", base, source, error)) return fail(prog, error, 2);
  if (!core::parse_estimator_kind(o.estimator, out_kind)) {
    std::fprintf(stderr, "%s: --estimator: expected %s, found '%s'\n", prog,
                 std::string(core::estimator_kind_names()).c_str(), io::shown(o.estimator).c_str());
    return 2;
  }
  if (!o.robust && out_kind == core::EstimatorKind::Robust) {
    std::fprintf(
        stderr,
        "%s: --estimator robust: the robust estimator has no compensator to fit (--robust searches its "
        "parameters; --estimator ekf or ekf+comp writes the fitted compensator)\n",
        prog);
    return 2;
  }
  if (!expand_inputs(o.inputs, files, error)) return fail(prog, error, 2);
  if (o.cross && files.size() < 2) {
    std::fprintf(stderr, "%s: --cross-validate needs at least 2 files\n", prog);
    return 2;
  }
  if (!load_scored(files, data, o.max_samples, o.threads, o.quiet, error)) return fail(prog, error, 2);
  g_files = data.size();
  if (o.register_path.empty()) return 0;
  std::vector<std::string> twins;
  for (const std::string& f : files) {
    const std::filesystem::path t = std::filesystem::path(o.register_path) / std::filesystem::path(f).filename();
    std::error_code ec;
    if (!std::filesystem::is_regular_file(t, ec)) {
      std::fprintf(stderr,
                   "%s: --register-path: no twin %s of %s (scripts/register-path-set %s writes them)\n", prog,
                   io::shown(t.string()).c_str(), f.c_str(), io::shown(o.register_path).c_str());
      return 2;
    }
    twins.push_back(t.string());
  }
  std::vector<io::ReplayData> tw;
  if (!load_scored(twins, tw, o.max_samples, o.threads, o.quiet, error)) return fail(prog, error, 2);
  for (auto& d : tw) data.push_back(std::move(d));
  return 0;
}

// All the files but `skip` and its twin (none with the default).
std::vector<const io::ReplayData*> pointers(const std::vector<io::ReplayData>& data,
                                            std::size_t skip = static_cast<std::size_t>(-1)) {
  std::vector<const io::ReplayData*> r;
  for (std::size_t j = 0; j < data.size(); ++j)
    if (j % g_files != skip) r.push_back(&data[j]);
  return r;
}

// Writes the params file (0), else prints the error (1).
int write_params(const char* prog, const TuneOptions& o, const core::EstimatorParams& p, const std::string& comment) {
  std::string error;
  if (!io::save_params_file(o.out_path, p, comment, error)) return fail(prog, error, 1);
  if (!o.quiet && o.out_path != "-") std::fprintf(stderr, "wrote %s\n", o.out_path.c_str());
  return 0;
}

// A cross-validation table: on stderr when the params file goes to stdout, else on stdout.
void print_table(const TuneOptions& o, const std::string& table) {
  std::fputs(table.c_str(), o.out_path == "-" ? stderr : stdout);
}

// Leave one file out: the search runs again on the others (from the same start), and the
// left-out file is scored with what it found: the figure for recordings not tuned on.
bool robust_cross_validate(const std::vector<io::ReplayData>& data, const core::EstimatorParams& base,
                           const core::RobustParams& best, const TuneOptions& o, std::string& table,
                           std::string& error) {
  const bool twins = data.size() > g_files;
  table = twins ? "leave-one-file-out (searched on the other files and their twins), total / inclination RMSE [deg],"
                  " replay | register path:\n"
                : "leave-one-file-out (searched on the other files), total / inclination RMSE [deg]:\n";
  // [0] the files, [1] their register-path twins: in-sample total, incl; left out total, incl
  double sum[2][4] = {};
  Progress progress("robust cross-validation", g_files, o.quiet);
  for (std::size_t i = 0; i < g_files; ++i) {
    core::RobustParams b;
    std::string r2;
    const std::vector<const io::ReplayData*> others = pointers(data, i);
    if (!robust_search(others, base, o.threads, o.max_samples, true, {2.0, std::sqrt(2.0)}, b, r2, error))
      return false;
    core::EstimatorParams pin = base, pcv = base;
    pin.robust = best;
    pcv.robust = b;
    std::string line = "  " + trial_name(data[i]);
    line.resize(46, ' ');
    for (std::size_t w = 0; w < (twins ? 2u : 1u); ++w) {
      const io::ReplayData* d = &data[i + w * g_files];
      double c = 0.0, t0 = 0.0, i0 = 0.0, t1 = 0.0, i1 = 0.0;
      if (!robust_cost({d}, pin, 1, o.max_samples, c, t0, i0, error) ||
          !robust_cost({d}, pcv, 1, o.max_samples, c, t1, i1, error))
        return false;
      char cell[128];
      std::snprintf(cell, sizeof cell, "%sin-sample %6.3f / %5.3f   left out %6.3f / %5.3f", w == 0 ? "" : "  |  ", t0,
                    i0, t1, i1);
      line += cell;
      sum[w][0] += t0;
      sum[w][1] += i0;
      sum[w][2] += t1;
      sum[w][3] += i1;
    }
    progress.step(line + " (searched on " + std::to_string(others.size()) + " recordings)");
    line += "\n";
    table += line;
  }
  progress.finish();
  const double k = 1.0 / static_cast<double>(g_files);
  for (std::size_t w = 0; w < (twins ? 2u : 1u); ++w) {
    char line[200];
    std::snprintf(line, sizeof line, "  mean%s: in-sample %.3f / %.3f, leave-one-file-out %.3f / %.3f\n",
                  twins ? (w == 0 ? " (replay)" : " (register path)") : "", sum[w][0] * k, sum[w][1] * k,
                  sum[w][2] * k, sum[w][3] * k);
    table += line;
  }
  return true;
}

// --robust: searches the robust estimator's parameters and writes them.
int tune_robust(const char* prog, const TuneOptions& o, std::size_t nfiles, const std::vector<io::ReplayData>& data,
                core::EstimatorParams base, const std::string& source) {
  base.kind = core::EstimatorKind::Robust;
  core::RobustParams best;
  std::string rep, error;
  if (!robust_search(pointers(data), base, o.threads, o.max_samples, o.quiet, {2.0, std::sqrt(2.0)}, best, rep, error))
    return fail(prog, error, 1);
  std::fputs(rep.c_str(), stderr);
  std::string comment = "ahrs tune --robust: parameters searched on " + std::to_string(nfiles) + " file(s)" +
                        (data.size() > g_files ? " and their register-path twins (--register-path " + o.register_path + ")" : "") +
                        ":\n";
  for (std::size_t i = 0; i < g_files; ++i) comment += "  " + trial_name(data[i]) + "\n";
  comment += "starting from: " + source + "\n" + rep;
  if (o.cross) {
    std::string table;
    if (!robust_cross_validate(data, base, best, o, table, error)) return fail(prog, error, 1);
    print_table(o, table);
    comment += table;
  }
  core::EstimatorParams outp = base;
  outp.robust = best;
  return write_params(prog, o, outp, comment);
}

// The EKF search again on all files but each one, applied to the left-out file.
bool ekf_cross_validate(const std::vector<io::ReplayData>& data, const core::EstimatorParams& base,
                        const TuneOptions& o, std::string& table, std::string& error) {
  table =
      "EKF search, leave-one-file-out (parameters searched on the other files, applied to the left-out one),\n"
      "BROAD total RMSE [deg]: starting parameters vs searched:\n";
  double s0 = 0.0, s1 = 0.0;
  for (std::size_t i = 0; i < data.size(); ++i) {
    core::EkfParams b;
    std::string f;
    if (!ekf_search(pointers(data, i), base, o.threads, o.max_samples, true, trial_name(data[i]), b, f, error))
      return false;
    core::EstimatorParams p0 = base, p1 = base;
    p1.ekf = b;
    double c0 = 0.0, c1 = 0.0;
    if (!mean_total_rmse({&data[i]}, p0, 1, o.max_samples, c0, error) ||
        !mean_total_rmse({&data[i]}, p1, 1, o.max_samples, c1, error))
      return false;
    char line[320];
    std::snprintf(line, sizeof line,
                  "  %-36s %6.3f -> %6.3f (%+5.1f %%)  [sigma_g=%.3g kc=%.3g kr=%.3g c=%.3g sigma0=%.3g]\n",
                  trial_name(data[i]).c_str(), c0, c1, 100.0 * (c1 - c0) / c0, static_cast<double>(b.sigma_g_rads),
                  static_cast<double>(b.kc), static_cast<double>(b.kr_per_rad), static_cast<double>(b.c_mag),
                  static_cast<double>(b.sigma0_rad));
    table += line;
    if (!o.quiet) std::fprintf(stderr, "[ekf search cross-validation %zu/%zu] %s", i + 1, data.size(), line);
    s0 += c0;
    s1 += c1;
  }
  const double k = 1.0 / static_cast<double>(data.size());
  char line[200];
  std::snprintf(line, sizeof line, "  mean total: starting %.3f, searched on the other files %.3f (%+.1f %%)\n",
                s0 * k, s1 * k, 100.0 * (s1 - s0) / s0);
  table += line;
  return true;
}

// --ekf: the EKF search (and, with --cross-validate, its leave-one-file-out check) into base.ekf.
bool search_ekf(const std::vector<io::ReplayData>& data, const TuneOptions& o, core::EstimatorParams& base,
                std::string& comment, std::string& error) {
  core::EkfParams best;
  std::string flat;
  if (!ekf_search(pointers(data), base, o.threads, o.max_samples, o.quiet, "", best, flat, error)) return false;
  std::fputs(flat.c_str(), stderr);
  comment += flat;
  if (o.cross) {
    std::string table;
    if (!ekf_cross_validate(data, base, o, table, error)) return false;
    print_table(o, table);
    comment += table;
  }
  base.ekf = best;
  return true;
}

// The pooled fit per channel: samples, RMS error before -> after.
void append_fit_summary(const std::vector<FileEval>& ev, const core::CompensatorParams& pooled, std::string& comment) {
  std::array<core::LeastSquares3, 3> all{};
  for (const auto& f : ev)
    for (std::size_t c = 0; c < 3; ++c) all[c].merge(f.ekf.fit[c]);
  const char* ch[3] = {"roll", "pitch", "yaw"};
  comment += "fit (pooled): channel, samples, RMS error before -> after the fit [deg]:\n";
  for (std::size_t c = 0; c < 3; ++c) {
    const core::LeastSquares3::Vec b{static_cast<double>(pooled.kp[c]), static_cast<double>(pooled.ki[c]),
                                     static_cast<double>(pooled.eps_deg[c])};
    const double n = static_cast<double>(all[c].count());
    char line[160];
    std::snprintf(line, sizeof line, "  %-5s %zu  %.3f -> %.3f\n", ch[c], all[c].count(), std::sqrt(all[c].sum_y2() / n),
                  std::sqrt(std::max(0.0, all[c].residual(b)) / n));
    comment += line;
  }
}

// The compensator's leave-one-file-out table (gains fitted on the other files).
std::string compensator_cross_table(const std::vector<FileEval>& ev) {
  std::string table = "leave-one-file-out (gains fitted on the other files), BROAD total / heading / inclination RMSE [deg]:\n";
  double s0 = 0.0, s1 = 0.0;
  for (const auto& f : ev) {
    const auto a = f.ekf.raw.broad(), b = f.cv.comp.broad();
    char line[256];
    std::snprintf(line, sizeof line, "  %-36s EKF %6.3f %6.3f %6.3f   comp %6.3f %6.3f %6.3f   %+6.1f %%\n",
                  f.trial.c_str(), a.total_deg, a.heading_deg, a.inclination_deg, b.total_deg, b.heading_deg,
                  b.inclination_deg, 100.0 * (b.total_deg - a.total_deg) / a.total_deg);
    table += line;
    s0 += a.total_deg;
    s1 += b.total_deg;
  }
  const double k = 1.0 / static_cast<double>(ev.size());
  char line[200];
  std::snprintf(line, sizeof line, "  mean total: EKF %.3f, compensated (cross-validated) %.3f (%+.1f %%)\n", s0 * k,
                s1 * k, 100.0 * (s1 - s0) / s0);
  table += line;
  return table;
}

// The compensator fit (and leave-one-out); writes the params file.
int fit_and_write_compensator(const char* prog, const TuneOptions& o, const std::vector<io::ReplayData>& data,
                              const core::EstimatorParams& base, core::EstimatorKind out_kind,
                              std::string& comment) {
  SetEvalOptions so;
  so.threads = o.threads;
  so.quiet = o.quiet;
  so.compensate = o.cross;
  so.regulator = core::Regulator::Fixed;
  std::vector<FileEval> ev;
  core::CompensatorParams pooled;
  std::string error;
  if (!evaluate_set(data, base, so, ev, pooled, error)) return fail(prog, error, 1);
  append_fit_summary(ev, pooled, comment);
  if (o.cross) {
    const std::string table = compensator_cross_table(ev);
    print_table(o, table);
    comment += table;
  }
  core::EstimatorParams outp = base;
  outp.kind = out_kind;
  outp.comp = pooled;
  return write_params(prog, o, outp, comment);
}

}  // namespace
}  // namespace tools

int cmd_tune(int argc, char** argv) {
  using namespace tools;
  CLI::App app{kTuneHelp, argv[0]};
  TuneOptions o;
  add_tune_options(app, o);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli_parse_error(app, e, argv[0]);
  }
  const char* prog = argv[0];
  if (const int rc = check_search_options(prog, o); rc != 0) return rc;
  core::EstimatorParams base;
  core::EstimatorKind out_kind{};
  std::string source;
  std::vector<std::string> files;
  std::vector<io::ReplayData> data;
  if (const int rc = load_tune_inputs(prog, o, base, source, out_kind, files, data); rc != 0) return rc;
  if (o.robust) return tune_robust(prog, o, files.size(), data, base, source);

  std::string comment = "ahrs tune: parameters fitted on " + std::to_string(files.size()) + " file(s):\n";
  for (const auto& d : data) comment += "  " + trial_name(d) + "\n";
  comment += "EKF parameters from: " + source + (o.ekf ? " then searched (--ekf)" : "") + "\n";
  comment += "compensator: least squares of the EKF's wrapped Euler error on [Psi, int Psi, 1], pooled over the files;\n"
             "gains are specific to psi0_deg.\n";
  if (base.kind == core::EstimatorKind::Robust) {
    // The compensator's input is the EKF's error state: fit (and search) the EKF of these parameters.
    const std::string note =
        "the starting parameters (" + source +
        ") select estimator \"robust\", which has no compensator: the compensator is fitted on "
        "the EKF of the same parameters ([ekf]) and the file written selects estimator \"" +
        std::string(core::to_string(out_kind)) + "\" (--robust tunes the robust estimator)";
    std::fprintf(stderr, "%s: %s\n", prog, note.c_str());
    comment += "note: " + note + "\n";
    base.kind = core::EstimatorKind::Ekf;
  }
  std::string error;
  if (o.ekf && !search_ekf(data, o, base, comment, error)) return fail(prog, error, 1);
  return fit_and_write_compensator(prog, o, data, base, out_kind, comment);
}

}  // namespace ahrs::firmware
