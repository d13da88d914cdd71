// A frozen sensor: the chip's data registers stopped changing (a latched-up data path, a chip that
// stopped sampling, a bus that returns a cached block). The SampleConditioner detects it
// (ConditionerConfig::frozen_samples, ConditionedSample::frozen); FrozenGuard, between the
// conditioner and Estimator::step, decides what the estimator sees, so that every estimator gets
// the same treatment:
//   * while frozen: the estimator is not stepped (no bias learning, no correction from that data);
//     the output is the last attitude, held, flagged kFlagSensorFrozen (attitude_valid() false);
//   * when the data moves again: Estimator::reinitialise() (attitude from the new data: TRIAD /
//     tilt from accel + mag; the gyro bias learned before the freeze is kept), and the outputs stay
//     flagged kFlagSensorFrozen for frozen_samples - 1 more samples: the data has to move for as
//     long as a freeze takes to be seen before the attitude is reported as valid again.
//
// The threshold. The detector needs gyro AND accelerometer identical bit for bit (i.e. the same
// counts on all six axes) for N samples in a row. The MPU-9250's gyro noise (MPU9250_REFERENCE.md §7:
// 0.01 deg/s/sqrt(Hz), 0.1 deg/s rms at 92 Hz) at the driver's default ±2000 deg/s (16.4 LSB per
// deg/s) and 41 Hz DLPF is 0.01 * sqrt(41 * pi/2) = 0.08 deg/s = 1.3 LSB rms; two successive
// samples (5 ms apart at 200 Hz, correlation ~exp(-2 pi 41 Hz 5 ms) = 0.28) differ by 1.6 LSB rms,
// so one axis repeats with probability ~0.25, three axes ~0.016, and 49 repeats in a row ~1e-88
// (the accelerometer, 300 ug/sqrt(Hz) = 5 LSB rms at ±16 g, has to repeat too). Even the quietest
// setting (5 Hz DLPF at ±2000 deg/s, strongly correlated samples) gives < 0.06 per sample for all
// six axes, 1e-60 for 49. The 13 BROAD recordings (real sensors at 286 Hz) have at most 7 identical
// gyro triples and 6 identical gyro + accelerometer rows in a row. N = 50 at 200 Hz and above (the
// freeze is seen 49 periods = 0.245 s after the first frozen read: within 0.5 s), 0.25 s of samples
// at lower rates, never fewer than 16 (7 seen in real data; at 16: still < 1e-19 by the noise): below
// 64 Hz the detection takes 16 samples (0.5 s at 32 Hz; longer below it).
//
// Fixed-size, allocation-free, OS-free, exception-free.
#pragma once

#include <cstdint>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/estimator_iface.hpp"
#include "ahrs/core/sample_conditioner.hpp"

namespace ahrs::core {

inline constexpr std::uint32_t kFrozenSamplesMax = 50;
inline constexpr std::uint32_t kFrozenSamplesMin = 16;

// N (ConditionerConfig::frozen_samples) for a sample rate: 0.25 s of samples in [16, 50].
[[nodiscard]] std::uint32_t frozen_samples_for_rate(double rate_hz) noexcept;

class FrozenGuard {
 public:
  // `frozen_samples`: the conditioner's N (the length of the confirmation after a freeze); 0 = off.
  void configure(std::uint32_t frozen_samples) noexcept {
    n_ = frozen_samples;
    reset();
  }
  void reset() noexcept;
  // The estimator's output for conditioned sample `c` (stepped or held, see the header).
  [[nodiscard]] Output step(Estimator& est, const ConditionedSample& c) noexcept;
  [[nodiscard]] bool frozen() const noexcept { return frozen_; }            // the last sample was held
  [[nodiscard]] bool episode_started() const noexcept { return started_; }  // ... and began an episode
  [[nodiscard]] bool resumed() const noexcept { return resumed_; }          // the last step re-initialised
  [[nodiscard]] std::uint64_t episodes() const noexcept { return episodes_; }
  [[nodiscard]] std::uint64_t held() const noexcept { return held_; }  // samples not stepped

 private:
  std::uint32_t n_ = 0;
  Output last_{};  // the last stepped output (held while frozen)
  bool frozen_ = false;
  bool started_ = false;
  bool resumed_ = false;
  std::uint32_t confirm_ = 0;  // samples after a freeze still flagged kFlagSensorFrozen
  std::uint64_t episodes_ = 0;
  std::uint64_t held_ = 0;
};

}  // namespace ahrs::core
