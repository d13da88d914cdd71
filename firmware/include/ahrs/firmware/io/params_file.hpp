// Estimator parameter files (TOML, read with toml++): what `ahrs tune` writes and what
// `ahrs run/replay/eval/tune --params` read. Every key is optional: an absent key keeps the value of
// the parameters the file is read on top of, which every caller takes from default_params() (the
// built-in firmware/tools/default_params.toml). Unknown keys and values outside their range
// (core::param_range, the same table as the run config's [estimator] section) are errors with
// file:line:column naming the key and the range:
//
//   estimator = "ekf+comp"            # "ekf" | "ekf+comp" | "robust"
//   [ekf]
//   sigma_g_rads = 0.005              # (0, 10]
//   kc = 3e-6                         # (0, 1]
//   kr_per_rad = 1e-3                 # [0, 10]
//   c_mag = 30.0                      # (0, 1e6]
//   sigma0_rad = 0.1                  # (0, 3.2]
//   init_window_s = 0.0               # [0, 60]
//   dt_max_s = 0.1                    # (0, 10]
//   frame = "enu"                     # "enu" | "ned"
//   vertical = "measured"             # "measured" | "predicted"
//   [compensator]
//   kp = [0.0, 0.0, 0.0]              # roll, pitch, yaw [deg/deg], each in [-100, 100]
//   ki = [0.0, 0.0, 0.0]              # [deg/(deg s)], each in [-100, 100]
//   eps_deg = [0.0, 0.0, 0.0]         # regulator constant for regulator = "fixed" [deg], [-180, 180]
//   psi0_deg = [1.0, 1.0, 1.0]        # Psi_0 [deg], [-180, 180]; the gains are specific to it
//   regulator = "fixed"               # "fixed" | "running" | "offline"
//   [gyro_bias]                       # window_s, min_rest_s [0, 600]; rest_gyr_rads (0, 10]; rest_acc_ms2 (0, 100]
//   [robust]                          # core::kRobustFloatFields in [0, 1e9] (then validate_params), bools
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
