// `ahrs bench`: the cost of one estimator step.
//
// A fixed in-memory buffer of synthetic 400 Hz samples (its size does not depend on --samples) is
// built first; then the estimator's step is called --samples times, cycling through the buffer. The
// buffer is 5 s of motion and the same 5 s played backwards (gyro mirrored about the synthetic bias),
// so the motion is continuous where it wraps: an estimator never sees the attitude jump there (a
// jump would make the robust estimator reject the field and re-converge, which is not a normal
// step to measure).
// Nothing but the steps scales with --samples, so under callgrind
//   instructions/sample = (Ir(N2) - Ir(N1)) / (N2 - N1)
// (scripts/callgrind-step does exactly that).
#include <CLI/CLI.hpp>

#include "ahrs/firmware/cli_error.hpp"
#include <array>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/synthetic.hpp"
#include "ahrs/firmware/commands.hpp"
#include "ahrs/firmware/io/params_file.hpp"

namespace ahrs::firmware {

namespace {
constexpr std::size_t kBufferSamples = 4000;  // 10 s at 400 Hz: 5 s forward, 5 s backward
std::array<core::Sample, kBufferSamples> g_buffer;
}  // namespace

int cmd_bench(int argc, char** argv) {
  CLI::App app{
      "Time the estimator step over a fixed in-memory buffer of 4000 synthetic 400 Hz samples (5 s of motion\n"
      "and the same played backwards, so that the motion is continuous where the buffer wraps), cycled.\n"
      "Prints the estimator, the number of steps, the wall time and ns per step. Only the steps scale\n"
      "with --samples, so instructions per step = (Ir(N2) - Ir(N1)) / (N2 - N1) under callgrind\n"
      "(see scripts/callgrind-step).",
      argv[0]};
  std::string estimator = std::string(core::to_string(core::EstimatorKind::EkfComp));
  long long samples = 1000000;
  app.add_option("--estimator", estimator,
                 "estimator: " + std::string(core::estimator_kind_names()) +
                     " (the core defaults, which are the shipped parameters, with that kind), or default (the "
                     "built-in default_params.toml as it is, kind included: what ahrs run, replay and eval use)")
      ->capture_default_str();
  app.add_option("--samples", samples, "number of estimator steps (>= 0)")->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli_parse_error(app, e, argv[0]);
  }
  core::EstimatorParams params;
  if (estimator == "default") {
    params = io::default_params();
  } else if (!core::parse_estimator_kind(estimator, params.kind)) {
    std::fprintf(stderr, "%s: --estimator: unknown estimator '%s' (expected one of %s or default)\n", argv[0],
                 io::shown(estimator).c_str(), std::string(core::estimator_kind_names()).c_str());
    return 2;
  }
  if (samples < 0) {
    std::fprintf(stderr, "%s: --samples: expected a count >= 0, got %lld\n", argv[0], samples);
    return 2;
  }

  core::SyntheticImu imu;
  constexpr std::size_t half = kBufferSamples / 2;
  for (std::size_t i = 0; i < half; ++i) g_buffer[i] = imu.next();
  const float b = core::SyntheticParams{}.gyro_bias_rads;
  for (std::size_t i = 0; i < half; ++i) {
    core::Sample s = g_buffer[half - 1 - i];
    for (float& w : s.gyr_rads) w = 2.0f * b - w;  // -(w - b) + b: the rate reversed, the bias kept
    s.dt_s = 1.0f / 400.0f;
    g_buffer[half + i] = s;
  }

  core::AnyEstimator est(params);
  // Initialise on the first sample outside the timed loop, so every timed call is a full step.
  (void)est.step(g_buffer[0]);
  g_buffer[0].dt_s = 1.0f / 400.0f;  // the wrap-around step from the last sample is a normal step

  std::uint32_t flag_or = 0;
  float check = 0.0f;
  const auto t0 = std::chrono::steady_clock::now();
  long long left = samples;
  while (left > 0) {
    const std::size_t n = left < static_cast<long long>(kBufferSamples) ? static_cast<std::size_t>(left) : kBufferSamples;
    for (std::size_t i = 0; i < n; ++i) {
      const core::Output o = est.step(g_buffer[i]);
      flag_or |= o.flags;
      check += o.euler_comp_deg[2];
    }
    left -= static_cast<long long>(n);
  }
  const auto t1 = std::chrono::steady_clock::now();
  const double ns = std::chrono::duration<double, std::nano>(t1 - t0).count();
  std::printf("estimator: %s\nsteps: %lld\nwall_s: %.6f\nns_per_step: %.1f\nchecksum: %.6g\nflags_or: 0x%x\n",
              estimator.c_str(), samples, ns * 1e-9, samples > 0 ? ns / static_cast<double>(samples) : 0.0,
              static_cast<double>(check), flag_or);
  return 0;
}

}  // namespace ahrs::firmware
