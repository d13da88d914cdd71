// What the driver hands to the rest of the firmware: one sample in SI units, body frame.
//
// CONTRACT shared by drivers/, firmware/ and host_tests/: add members freely, but do not change or
// remove what is here without updating every user.
#pragma once

#include <array>
#include <cstdint>

namespace ahrs::drivers {

// Per-sample flags (a bit set; travel with every sample into the estimate CSV / telemetry).
enum SampleFlag : std::uint32_t {
  kSampleMagFresh = 1u << 0,        // mag_uT is a new AK8963 measurement (ST1.DRDY, ST2 read)
  kSampleMagStale = 1u << 1,        // no new magnetometer data: mag_uT repeats the last value
  kSampleMagOverflow = 1u << 2,     // ST2.HOFL: the magnetometer value is invalid (never fresh)
  kSampleAccSaturated = 1u << 3,    // an accel axis at the full-scale limit
  kSampleGyrSaturated = 1u << 4,    // a gyro axis at the full-scale limit
  kSampleFifoOverflow = 1u << 5,    // FIFO overflowed before this sample; data were lost
  kSampleReconfigured = 1u << 6,    // the chip was found reset and was configured again
  kSampleDataReadyMissed = 1u << 7, // one or more data-ready events were missed before this one
  kSampleDuplicate = 1u << 8,       // the sensor registers did not change since the last read
  kSampleMagInvalid = 1u << 9,      // no usable magnetometer value at all (not yet, or failed)
};

struct ImuSample {
  std::int64_t t_ns = 0;          // data-ready timestamp, CLOCK_MONOTONIC domain
  std::array<float, 3> gyr_rads{};  // body frame
  std::array<float, 3> acc_ms2{};   // body frame, specific force (+9.81 up at rest)
  std::array<float, 3> mag_uT{};    // body frame (AK8963 axes remapped, ASA applied)
  float temp_degC = 0.0f;
  std::uint32_t flags = 0;        // SampleFlag bits
};

// Failure counters, one per kind. Monotonic over a run.
struct HealthCounters {
  std::uint32_t bus_errors = 0;          // a transfer failed
  std::uint32_t bad_register = 0;        // config read-back mismatch (chip reset / brown-out)
  std::uint32_t data_ready_missed = 0;   // data-ready events lost
  std::uint32_t fifo_overflows = 0;
  std::uint32_t mag_overflows = 0;       // ST2.HOFL
  std::uint32_t mag_stale = 0;           // reads without new magnetometer data
  std::uint32_t resets = 0;              // times the chip was reset and reconfigured
  std::uint32_t duplicates = 0;          // identical sensor registers read twice
  std::uint32_t mag_nacks = 0;           // the AK8963 did not acknowledge (I2C_MST_STATUS.SLVn_NACK)
  std::uint32_t fifo_misaligned = 0;     // FIFO count not a whole number of frames -> FIFO reset
  std::uint32_t samples = 0;             // samples delivered by read()
  std::uint32_t mag_resets = 0;          // the AK8963 alone set up again (silent, or a retry after a failure)
  std::uint32_t corrupt_reads = 0;       // sensor reads that failed the integrity checks: not delivered
};

}  // namespace ahrs::drivers
