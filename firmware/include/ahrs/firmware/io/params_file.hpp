// Estimator parameter files (TOML, read with toml++): what `ahrs tune` writes and what
// `ahrs replay/eval --params` read. Layout (every key optional; absent keys keep the defaults of
// core/include/ahrs/core/estimator.hpp; unknown keys and bad values are errors with file:line:col):
//
//   estimator = "ekf+comp"            # "ekf" | "ekf+comp"
//   [ekf]
//   sigma_g_rads = 0.005              # > 0
//   kc = 3e-6                         # >= 0
//   kr_per_rad = 1e-3                 # >= 0 (kc + kr_per_rad > 0)
//   c_mag = 30.0                      # > 0
//   sigma0_rad = 0.1                  # > 0
//   init_window_s = 0.0               # >= 0
//   dt_max_s = 0.1                    # > 0
//   frame = "enu"                     # "enu" | "ned"
//   vertical = "measured"             # "measured" | "predicted"
//   [compensator]
//   kp = [0.0, 0.0, 0.0]              # roll, pitch, yaw [deg/deg]
//   ki = [0.0, 0.0, 0.0]              # [deg/(deg s)]
//   eps_deg = [0.0, 0.0, 0.0]         # regulator constant for regulator = "fixed" [deg]
//   psi0_deg = [1.0, 1.0, 1.0]        # Psi_0 [deg]; the gains are specific to it
//   regulator = "fixed"               # "fixed" | "running" | "offline"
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

const char* to_string(core::Regulator r) noexcept;
const char* to_string(core::NavFrame f) noexcept;
const char* to_string(core::Vertical v) noexcept;
[[nodiscard]] bool parse_regulator(const std::string& s, core::Regulator& r) noexcept;

}  // namespace ahrs::firmware::io
