// `ahrs params`: every estimator parameter from the estimators' tables (core/param_table.hpp):
// section, key, run-config key, unit, range, default, tune position and help. --markdown writes the
// table of docs/estimators.md (tools.params_docs checks that the page has it), --toml the defaults
// as a params file (what a default-constructed estimator runs: default_params.toml's values).
#include <CLI/CLI.hpp>

#include <cstdio>
#include <string>

#include "ahrs/core/estimator_params.hpp"
#include "ahrs/firmware/cli_error.hpp"
#include "ahrs/firmware/commands.hpp"
#include "ahrs/firmware/io/params_file.hpp"

namespace ahrs::firmware {

namespace {

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

// The default (from a default-constructed block) and the accepted values of one field.
template <class B>
void describe(const core::ParamField<B>& f, const B& defaults, std::string& def, std::string& range) {
  char b[64];
  switch (f.type) {
    case core::ParamType::Number:
      def = num(static_cast<double>(defaults.*f.num));
      core::format_range(f.range, b, sizeof b);
      range = b;
      break;
    case core::ParamType::Vec3: {
      const core::Vec3f& v = defaults.*f.vec;
      def = "[" + num(static_cast<double>(v[0])) + ", " + num(static_cast<double>(v[1])) + ", " +
            num(static_cast<double>(v[2])) + "]";
      core::format_range(f.range, b, sizeof b);
      range = std::string(b) + " each";
      break;
    }
    case core::ParamType::Flag:
      def = defaults.*f.flag ? "true" : "false";
      range = "true, false";
      break;
    case core::ParamType::Choice:
      def = "?";
      range.clear();
      for (const core::ParamChoice& c : f.choices) {
        if (c.value == f.get_choice(defaults)) def = c.name;
        range += (range.empty() ? "" : ", ") + std::string(c.name);
      }
      break;
  }
}

// A table cell: '|' escaped.
std::string cell(const std::string& t) {
  std::string s;
  for (char c : t) s += c == '|' ? std::string("\\|") : std::string(1, c);
  return s;
}

std::string markdown() {
  std::string s;
  const core::EstimatorParams defaults{};
  core::for_each_param_section(defaults, [&s](const auto& sec, const auto& block) {
    s += std::string("`[") + sec.section + "]` (" + sec.estimators + "; run config: `[estimator]` " +
         (sec.config_prefix[0] != '\0' ? std::string("`") + sec.config_prefix + "<key>`"
                                       : std::string("`<key>`")) +
         ")\n\n| key | unit | range | default | tune | meaning |\n|---|---|---|---|---|---|\n";
    for (const auto& f : sec.fields) {
      std::string def, range;
      describe(f, block, def, range);
      s += std::string("| `") + f.key + "` | " + f.unit + " | " + range + " | " + def + " | " +
           (f.tune > 0 ? std::to_string(f.tune) : std::string()) + " | " + cell(f.help) + " |\n";
    }
    s += "\n";
  });
  return s;
}

std::string text() {
  std::string s;
  const core::EstimatorParams defaults{};
  core::for_each_param_section(defaults, [&s](const auto& sec, const auto& block) {
    s += std::string("[") + sec.section + "]  (" + sec.estimators + ")\n";
    for (const auto& f : sec.fields) {
      std::string def, range;
      describe(f, block, def, range);
      char line[512];
      std::snprintf(line, sizeof line, "  %-24s %-12s %-16s %-28s %s%s\n", f.key, f.unit, def.c_str(),
                    range.c_str(), f.help,
                    f.tune > 0 ? (" (tune " + std::to_string(f.tune) + ")").c_str() : "");
      s += line;
    }
  });
  return s;
}

}  // namespace

int cmd_params(int argc, char** argv) {
  CLI::App app{
      "Lists every estimator parameter from the estimators' tables: the params file's [section] and key\n"
      "(the run config's [estimator] key: the same for [ekf] and [compensator], gyro_bias_<key>,\n"
      "robust_<key>), unit, accepted range, default and meaning; `tune N`: searched by `ahrs tune --ekf`\n"
      "or `--robust` in that order. The defaults are the shipped ones (firmware/tools/default_params.toml).",
      argv[0]};
  bool md = false, toml = false;
  app.add_flag("--markdown", md, "the table of docs/estimators.md (Markdown)");
  app.add_flag("--toml", toml, "the defaults as a params file (every key)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli_parse_error(app, e, argv[0]);
  }
  if (md && toml) {
    std::fprintf(stderr, "%s: --markdown and --toml are two outputs: give one\n", argv[0]);
    return 2;
  }
  const std::string out =
      md     ? markdown()
      : toml ? io::format_params(core::EstimatorParams{}, "the estimators' defaults (ahrs params --toml)")
             : text();
  return std::fwrite(out.data(), 1, out.size(), stdout) == out.size() && std::fflush(stdout) == 0 ? 0 : 1;
}

}  // namespace ahrs::firmware
