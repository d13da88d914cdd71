// ahrs::core::SampleConditioner: the one place where a sensor sample becomes an estimator input.
//
//   SensorSample (sensor frame, timestamp, magnetometer state)
//     -> calibration (gyro bias, accelerometer and magnetometer corrections; identity until a
//        calibration is loaded; with a gyro temperature model the gyro bias is bias(T) of the
//        sample's die temperature instead of the fixed one: gyro_temperature.hpp)
//     -> mount rotation (v_body = mount * v_sensor), once
//     -> dt from the timestamps, duplicate / backwards detection
//     -> magnetometer hold (the AK8963 measures at 100 Hz; in between the last value is held)
//     -> frozen-sensor detection (gyro and accelerometer identical bit for bit for frozen_samples
//        samples in a row: see frozen_sensor.hpp, which also says what the sample path does then)
//   = ConditionedSample { core::Sample (what Estimator::step takes), body-frame values for reports }
//
// What the estimator learns itself (its gyro bias, kept over Estimator::reinitialise()) stays in
// the estimator; the conditioner's gyro bias is the calibration's, a fixed offset.
//
// Fixed-size float, allocation-free, OS-free, exception-free.
#pragma once

#include <array>
#include <cstdint>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/gyro_temperature.hpp"
#include "ahrs/core/rotation.hpp"

namespace ahrs::core {

// The magnetometer value of a sensor sample.
enum class MagState : std::uint8_t {
  Fresh,    // a new measurement
  Held,     // the sensor repeats its last measurement (no new one since)
  Invalid,  // no usable value (overflow, not measured yet, failed)
};

// One sample as the sensor delivered it (SI units, sensor frame).
struct SensorSample {
  std::int64_t t_ns = 0;
  Vec3f gyr_rads{};
  Vec3f acc_ms2{};
  Vec3f mag_uT{};
  float temp_degC = 0.0f;
  bool temp_valid = true;  // false: no die temperature (a replay CSV has none): no temperature model
  MagState mag = MagState::Fresh;
  bool gyr_valid = true;  // false: the driver flagged the gyro (saturated): Sample::gyr_valid
  bool acc_valid = true;  // false: the driver flagged the accelerometer (saturated): Sample::acc_valid
};

// Sensor corrections, applied in the sensor frame before the mount rotation:
//   gyr = gyr_raw - gyro_bias;  acc = acc_matrix * (acc_raw - acc_offset);
//   mag = mag_matrix * (mag_raw - mag_offset)  (hard iron, then soft iron).
struct Calibration {
  Vec3f gyro_bias_rads{};
  Vec3f acc_offset_ms2{};
  Mat3f acc_matrix{{{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}};
  Vec3f mag_offset_uT{};
  Mat3f mag_matrix{{{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}};
  // Gyro bias over die temperature ([gyro_temperature]): when enabled it replaces gyro_bias_rads on
  // every sample with a die temperature (gyr = gyr_raw - bias(T)); samples without one
  // (SensorSample::temp_valid false, or not finite) get gyro_bias_rads.
  GyroTempModel gyro_temp{};
};

// What the temperature model did since configure(): samples it corrected, those clamped to the
// fitted range's edge (below / above it), those without a die temperature, and the range seen.
struct GyroTempStats {
  std::uint64_t applied = 0, below = 0, above = 0, no_temperature = 0;
  float min_seen_degC = 0.0f, max_seen_degC = 0.0f;  // valid when applied > 0
};

struct ConditionerConfig {
  // v_body = mount * v_sensor; a proper rotation (validated by configure()).
  Mat3f mount{{{1.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, {0.0f, 0.0f, 1.0f}}};
  Calibration calibration{};
  // true: feed the held magnetometer value on every sample (zero-order hold, as a recording at the
  // full rate does); false: only fresh measurements update the estimator.
  bool mag_hold = true;
  // Frozen-sensor detection: a sample that is the frozen_samples-th (or later) in a row whose gyro
  // and accelerometer values (as the sensor gave them, before calibration) are identical bit for
  // bit to the previous one is marked ConditionedSample::frozen. 0 = off (the default here; `ahrs
  // run` sets frozen_samples_for_rate() of its sample rate, see frozen_sensor.hpp).
  std::uint32_t frozen_samples = 0;
};

// What the conditioner made of one sample.
enum class Conditioned : std::uint8_t {
  Step,       // `out` is ready for Estimator::step
  Duplicate,  // same timestamp as the previous stepped sample: no new information, not stepped
  Backwards,  // timestamp before the previous one: dt has no meaning, not stepped
};

struct ConditionedSample {
  Sample in{};             // the estimator input (body frame)
  std::int64_t t_ns = 0;   // the sample's timestamp
  std::int64_t dt_ns = 0;  // since the previous stepped sample (0 on the first)
  float temp_degC = 0.0f;
  Vec3f gyro_cal_bias_rads{};  // the gyro bias the calibration subtracted (sensor frame)
  bool first = true;  // the first stepped sample (since reset())
  // Consecutive stepped samples with gyro + accelerometer identical bit for bit, this one included
  // (1 = it differs from the previous one).
  std::uint32_t identical_run = 1;
  bool frozen = false;  // identical_run >= frozen_samples (detection on): the sensor is frozen
};

class SampleConditioner {
 public:
  // Empty on success, otherwise what is wrong (mount or a calibration matrix not usable).
  [[nodiscard]] const char* configure(const ConditionerConfig& cfg) noexcept;
  void reset() noexcept {
    have_prev_ = false;
    run_ = 0;
  }
  [[nodiscard]] Conditioned condition(const SensorSample& s, ConditionedSample& out) noexcept;
  [[nodiscard]] const ConditionerConfig& config() const noexcept { return cfg_; }
  [[nodiscard]] const GyroTempStats& gyro_temp_stats() const noexcept { return temp_stats_; }
  // Replaces the magnetometer correction from the next sample on (core::MagLearner's accepted fit).
  // False (nothing changed) when it is not finite or the matrix is singular.
  bool set_mag_calibration(const Vec3f& offset_uT, const Mat3f& matrix) noexcept;
  // v_body = mount * v_sensor for any sensor-frame vector (e.g. for a reference attitude).
  [[nodiscard]] Vec3f to_body(const Vec3f& v_sensor) const noexcept;

 private:
  ConditionerConfig cfg_{};
  // The mount as a signed axis permutation when it is one (the common case: a board mounted
  // along the vehicle's axes): body[i] = sign[i] * sensor[axis[i]]. Otherwise the full product.
  bool permutation_ = true;
  std::array<std::uint8_t, 3> axis_{0, 1, 2};
  Vec3f sign_{1.0f, 1.0f, 1.0f};
  bool calibrated_ = false;  // a calibration other than the identity is configured
  GyroTempStats temp_stats_{};
  [[nodiscard]] Vec3f gyro_bias(const SensorSample& s) noexcept;
  bool have_prev_ = false;
  std::int64_t prev_t_ns_ = 0;
  // frozen-sensor detection: the raw bits of the previous stepped sample's gyro and accelerometer
  std::array<std::uint32_t, 6> prev_bits_{};
  std::uint32_t run_ = 0;
};

}  // namespace ahrs::core
