// Google Benchmark suite of the estimator step (not a ctest; timing is not asserted anywhere).
//   cmake --build BUILD --target core_step_benchmark && BUILD/host_tests/core/core_step_benchmark
// Instruction counts (the figure the README quotes) come from scripts/callgrind-step instead.
#include <benchmark/benchmark.h>

#include <array>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/synthetic.hpp"

namespace {

using namespace ahrs::core;

constexpr std::size_t kN = 4000;  // 10 s of synthetic 400 Hz samples, cycled

const std::array<Sample, kN>& buffer() {
  static const std::array<Sample, kN> buf = [] {
    std::array<Sample, kN> b{};
    SyntheticImu imu;
    for (Sample& s : b) s = imu.next();
    b[0].dt_s = 1.0f / 400.0f;
    return b;
  }();
  return buf;
}

void run(benchmark::State& state, const EstimatorParams& p) {
  const auto& buf = buffer();
  AttitudeEstimator est(p);
  (void)est.step(buf[1]);
  std::size_t i = 0;
  for (auto _ : state) {
    Output o = est.step(buf[i]);
    benchmark::DoNotOptimize(o);
    if (++i == kN) i = 0;
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}

void BM_StepEkf(benchmark::State& state) {
  EstimatorParams p;
  p.kind = EstimatorKind::Ekf;
  run(state, p);
}
void BM_StepEkfComp(benchmark::State& state) { run(state, EstimatorParams{}); }
void BM_StepEkfCompRunning(benchmark::State& state) {
  EstimatorParams p;
  p.comp.regulator = Regulator::Running;
  run(state, p);
}
void BM_StepEkfNed(benchmark::State& state) {
  EstimatorParams p;
  p.kind = EstimatorKind::Ekf;
  p.ekf.frame = NavFrame::Ned;
  run(state, p);
}
void BM_StepEkfPredictedVertical(benchmark::State& state) {
  EstimatorParams p;
  p.kind = EstimatorKind::Ekf;
  p.ekf.vertical = Vertical::Predicted;
  run(state, p);
}

}  // namespace

BENCHMARK(BM_StepEkf);
BENCHMARK(BM_StepEkfComp);
BENCHMARK(BM_StepEkfCompRunning);
BENCHMARK(BM_StepEkfNed);
BENCHMARK(BM_StepEkfPredictedVertical);
BENCHMARK_MAIN();
