// A BROAD recording (real IMU data) through the simulated chip and back out of the driver equals
// the recording within the quantisation of the configured ranges, per axis (rad/s, m/s^2, uT).
// Reads the recording with the TOOLS reader (firmware/include/ahrs/firmware/io/replay_csv.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "ahrs/firmware/io/replay_csv.hpp"
#include "rig.hpp"
#include "test_support.hpp"

namespace ahrs::drivers {
namespace {
using hal::Status;
using test::Path;
using test::Rig;

class ReplaySource final : public SampleSource {
 public:
  explicit ReplaySource(const firmware::io::ReplayData& d) : d_(d) {}
  Status next(TruthSample& o) noexcept override {
    if (i_ >= d_.rows.size()) return Status::NoData;
    const auto& r = d_.rows[i_++];
    o = {};
    o.t_ns = static_cast<std::int64_t>(std::llround(r.t_s * 1e9));
    o.gyr_rads = r.gyr_rads;
    o.acc_ms2 = r.acc_ms2;
    o.mag_uT = r.mag_uT;
    o.moving = r.moving == 1;
    return Status::Ok;
  }
  const hal::ErrorInfo& last_error() const noexcept override { return e_; }

 private:
  const firmware::io::ReplayData& d_;
  std::size_t i_ = 0;
  hal::ErrorInfo e_{};
};

TEST(BroadRegisterPath, RecordingRoundTripsWithinQuantisation) {
  const std::string path = ahrs::test::broad_file("07");
  ASSERT_FALSE(path.empty()) << "BROAD file 07 not found under " << ahrs::test::broad_dir() << " (set AHRS_BROAD_DIR)";
  firmware::io::ReplayData data;
  std::string error;
  firmware::io::ReadOptions opt;
  opt.max_rows = 4000;  // ~14 s: keeps the test fast under qemu
  ASSERT_TRUE(firmware::io::read_replay_csv(path, data, error, opt)) << error;
  ASSERT_GT(data.rows.size(), 1000u);
  for (Path p : {Path::SpiMaster, Path::I2cMaster}) {
    SCOPED_TRACE(test::path_name(p));
    ReplaySource src(data);
    Mpu9250Config cfg;  // +-2000 dps, +-16 g
    cfg.smplrt_div = static_cast<std::uint8_t>(std::lround(std::max(0.0, 1000.0 / data.rate_hz - 1.0)));
    Rig r(p, cfg, {}, {}, &src);
    ASSERT_EQ(r.drv.start(), Status::Ok) << r.drv.last_error().message;
    const auto tol = test::tolerance(cfg, r.sim.config());
    std::array<float, 3> eg{}, ea{}, em{};
    int n = 0, fresh = 0;
    for (;;) {
      ImuSample s;
      const Status st = r.step(s);
      if (st == Status::Disconnected) break;
      ASSERT_EQ(st, Status::Ok) << r.drv.last_error().message;
      const auto& t = r.sim.current();
      for (std::size_t k = 0; k < 3; ++k) {
        eg[k] = std::max(eg[k], std::fabs(s.gyr_rads[k] - t.gyr_rads[k]));
        ea[k] = std::max(ea[k], std::fabs(s.acc_ms2[k] - t.acc_ms2[k]));
        if (s.flags & kSampleMagFresh) em[k] = std::max(em[k], std::fabs(s.mag_uT[k] - r.sim.last_mag_truth_uT()[k]));
      }
      fresh += (s.flags & kSampleMagFresh) != 0;
      ++n;
    }
    std::printf("[%s] %d samples at %.1f Hz, %d fresh mag; max |err| gyr %.2e %.2e %.2e rad/s (bound %.2e), "
                "acc %.2e %.2e %.2e m/s^2 (bound %.2e), mag %.3f %.3f %.3f uT (bound %.3f)\n",
                test::path_name(p), n, data.rate_hz, fresh, static_cast<double>(eg[0]), static_cast<double>(eg[1]),
                static_cast<double>(eg[2]), static_cast<double>(tol.gyr_rads), static_cast<double>(ea[0]),
                static_cast<double>(ea[1]), static_cast<double>(ea[2]), static_cast<double>(tol.acc_ms2),
                static_cast<double>(em[0]), static_cast<double>(em[1]), static_cast<double>(em[2]),
                static_cast<double>(tol.mag_uT));
    EXPECT_EQ(static_cast<std::size_t>(n), data.rows.size());
    for (std::size_t k = 0; k < 3; ++k) {
      EXPECT_LE(eg[k], tol.gyr_rads);
      EXPECT_LE(ea[k], tol.acc_ms2);
      EXPECT_LE(em[k], tol.mag_uT);
    }
    const double duration_s = data.rows.back().t_s - data.rows.front().t_s;
    EXPECT_NEAR(fresh, 100.0 * duration_s, 3.0);  // AK8963 continuous mode 2, whatever the file's rate
    EXPECT_EQ(r.drv.health().bus_errors + r.drv.health().resets + r.drv.health().bad_register, 0u);
  }
}

}  // namespace
}  // namespace ahrs::drivers
