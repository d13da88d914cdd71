// Test rig: synthetic source -> simulated chip -> (accounting) bus -> driver, on a virtual clock.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>

#include "ahrs/drivers/bus_accounting.hpp"
#include "ahrs/drivers/mag_adapter.hpp"
#include "ahrs/drivers/mpu9250.hpp"
#include "ahrs/drivers/sim_mpu9250.hpp"
#include "ahrs/drivers/synthetic_motion.hpp"

namespace ahrs::drivers::test {

enum class Path { I2cMaster, SpiMaster, I2cBypass, NoMag };

inline const char* path_name(Path p) {
  switch (p) {
    case Path::I2cMaster: return "i2c-master";
    case Path::SpiMaster: return "spi-master";
    case Path::I2cBypass: return "i2c-bypass";
    case Path::NoMag: return "i2c-nomag";
  }
  return "?";
}

struct Rig {
  hal::VirtualClock clock{1'000'000'000};
  SyntheticMotion src;
  SimMpu9250 sim;
  AccountingBus bus;
  AccountingBus akbus;
  MasterMagAdapter master;
  BypassMagAdapter bypass;
  Mpu9250 drv;
  SimDataReady dr;

  explicit Rig(Path p, const Mpu9250Config& cfg = {}, const SyntheticMotionParams& sp = {}, const SimConfig& sc = {},
               SampleSource* source = nullptr)
      : src(sp),
        sim(source != nullptr ? *source : src, clock, sc),
        bus(p == Path::SpiMaster ? sim.spi() : sim.i2c()),
        akbus(sim.ak8963()),
        master(bus),
        bypass(akbus),
        drv(bus, clock, cfg, p == Path::I2cBypass ? static_cast<MagAdapter*>(&bypass)
                                 : p == Path::NoMag   ? nullptr
                                                      : static_cast<MagAdapter*>(&master)),
        dr(sim, &clock) {}

  // One loop iteration as the firmware runs it. Returns the driver's status (or the wait's).
  hal::Status step(ImuSample& s, hal::DataReadyEvent* ev_out = nullptr) {
    hal::DataReadyEvent ev;
    const hal::Status w = dr.wait(0, ev);
    if (ev_out != nullptr) *ev_out = ev;
    if (w == hal::Status::Timeout) return drv.read(clock.now_ns(), s);
    if (w != hal::Status::Ok) return w;
    return drv.read(ev.timestamp_ns, s, ev.missed);
  }
};

// Quantisation bounds of the configured ranges (half an LSB, plus float rounding).
struct Tolerance {
  float gyr_rads, acc_ms2, mag_uT;
};
inline Tolerance tolerance(const Mpu9250Config& c, const SimConfig& sc) {
  const float g = 0.5f / mpu9250::kGyroLsbPerDps[static_cast<std::size_t>(c.gyro_range)] * mpu9250::kRadPerDeg;
  const float a = 0.5f / mpu9250::kAccelLsbPerG[static_cast<std::size_t>(c.accel_range)] * mpu9250::kStandardGravity_ms2;
  float asa_max = 0.0f;
  for (auto v : sc.asa) asa_max = std::max(asa_max, (static_cast<float>(v) + 128.0f) / 256.0f);
  const float m = 0.5f * ak8963::kUtPerLsb16 * asa_max;
  return {g * 1.001f + 1e-6f, a * 1.001f + 1e-5f, m * 1.001f + 1e-4f};
}

struct Errors {
  float gyr = 0, acc = 0, mag = 0;
  int samples = 0, fresh = 0;
};
inline void accumulate(Errors& e, const ImuSample& s, const TruthSample& t, const std::array<float, 3>& mag_truth) {
  for (std::size_t i = 0; i < 3; ++i) {
    e.gyr = std::max(e.gyr, std::fabs(s.gyr_rads[i] - t.gyr_rads[i]));
    e.acc = std::max(e.acc, std::fabs(s.acc_ms2[i] - t.acc_ms2[i]));
    if (s.flags & kSampleMagFresh) e.mag = std::max(e.mag, std::fabs(s.mag_uT[i] - mag_truth[i]));
  }
  ++e.samples;
  if (s.flags & kSampleMagFresh) ++e.fresh;
}

// Runs `n` cycles that must each deliver a sample.
inline void warm_up(Rig& r, int n = 50) {
  for (int i = 0; i < n; ++i) {
    ImuSample s;
    ASSERT_EQ(r.step(s), hal::Status::Ok) << r.drv.last_error().message;
  }
}

}  // namespace ahrs::drivers::test
