// Estimator parameter files (TOML, read with toml++): what `ahrs tune` writes and what
// `ahrs run/replay/eval/tune --params` read. Every key is optional: an absent key keeps the value of
// the parameters the file is read on top of, which every caller takes from default_params() (the
// built-in firmware/tools/default_params.toml). The sections and keys are the estimators' parameter
// tables (core/include/ahrs/core/estimator_params.hpp; `ahrs params` lists them with units, ranges
// and defaults):
//
//   estimator = "robust"              # "ekf" | "ekf+comp" | "robust"
//   [ekf]                             # kEkfFields (attitude_estimator.hpp)
//   [compensator]                     # kCompensatorFields (vectors: [roll, pitch, yaw])
//   [gyro_bias]                       # kGyroBiasFields
//   [robust]                          # kRobustFields (robust_estimator.hpp)
//
// Unknown keys and values outside their table's range are errors with file:line:column naming the
// key and the range; then core::validate_params (rules between fields) runs on the result.
#pragma once

#include <string>

#include "ahrs/core/estimator.hpp"

namespace ahrs::firmware::io {

// Reads `path` on top of `params` (keys absent from the file keep the value in `params`).
// Returns false with "file:line:column: ..." in `error`.
// The committed firmware/tools/default_params.toml, compiled in (see firmware/io/sources.cmake).
const char* default_params_toml() noexcept;
// The built-in default parameters (default_params.toml parsed on top of estimator.hpp's defaults).
// Aborts with a message if the compiled-in file does not parse (a build defect, tested).
core::EstimatorParams default_params();

[[nodiscard]] bool load_params_file(const std::string& path, core::EstimatorParams& params, std::string& error);
// Same for text in memory (`name` is used in messages).
[[nodiscard]] bool parse_params_text(const std::string& name, const std::string& text, core::EstimatorParams& params,
                                     std::string& error);
// The file text for `params`, with `comment` lines (each prefixed by "# ") at the top.
[[nodiscard]] std::string format_params(const core::EstimatorParams& params, const std::string& comment);
[[nodiscard]] bool save_params_file(const std::string& path, const core::EstimatorParams& params,
                                    const std::string& comment, std::string& error);

// The keys ("ekf.kc", "robust.tau_acc_s", ...) whose value in `params` differs from `base`
// (`differing`) or equals it (`same`), space-separated, in format_params order.
void compare_params(const core::EstimatorParams& params, const core::EstimatorParams& base, std::string& differing,
                    std::string& same);

const char* to_string(core::Regulator r) noexcept;
const char* to_string(core::NavFrame f) noexcept;
const char* to_string(core::Vertical v) noexcept;
[[nodiscard]] bool parse_regulator(const std::string& s, core::Regulator& r) noexcept;

}  // namespace ahrs::firmware::io
