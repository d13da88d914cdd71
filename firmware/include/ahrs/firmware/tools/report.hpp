// Shared pieces of the tools' command lines: summaries, JSON.
#pragma once

#include <cstdio>
#include <string>

#include "ahrs/core/estimator.hpp"
#include "ahrs/firmware/tools/evaluation.hpp"

namespace ahrs::firmware::tools {

// A JSON string literal (quoted, escaped).
std::string json_string(const std::string& s);
// "1.234" or "nan".
std::string fmt(double v, int decimals = 3);
// JSON object with the metrics of one run: "broad_raw", "euler_raw" (the estimator's attitude, as
// `ahrs run --attitude raw`), and with ekf+comp "broad_comp", "euler_comp" (after the compensator).
std::string metrics_json(const RunResult& r);

}  // namespace ahrs::firmware::tools
