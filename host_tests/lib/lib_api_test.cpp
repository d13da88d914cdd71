// libahrs-core: the C API (ahrs_core.h) gives the C++ API's numbers (ahrs/ahrs_core.hpp), bit for
// bit; the C++ API gives the firmware's (AnyEstimator behind SampleConditioner); errors are clear.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>

#include "ahrs/ahrs_core.hpp"
#include "ahrs_core.h"
#include "test_support.hpp"

namespace {

// A deterministic motion: a slow coning rotation with a field, 200 Hz.
struct Synth {
  ahrs::lib::Vec3f gyr, acc, mag;
};
Synth synth(int i) {
  const float t = static_cast<float>(i) * 0.005f;
  Synth s{};
  s.gyr = {0.3f * std::sin(0.7f * t), 0.2f * std::cos(0.5f * t), 0.1f};
  s.acc = {0.5f * std::sin(0.3f * t), -0.4f * std::cos(0.2f * t), 9.7f};
  s.mag = {20.0f * std::cos(0.1f * t), 20.0f * std::sin(0.1f * t), -40.0f};
  return s;
}

void compare_c_and_cpp(const char* name, bool with_mag) {
  ahrs::lib::Estimator cpp;
  std::string error;
  ASSERT_TRUE(cpp.configure(name, error)) << error;
  alignas(AHRS_CORE_STATE_ALIGN) unsigned char buf[AHRS_CORE_STATE_BYTES];
  char err[256] = "";
  ahrs_core* c = ahrs_core_create(buf, sizeof buf, name, nullptr, err, sizeof err);
  ASSERT_NE(c, nullptr) << err;
  for (int i = 0; i < 4000; ++i) {
    const Synth s = synth(i);
    ASSERT_EQ(cpp.update(0.005f, s.gyr, s.acc, with_mag ? &s.mag : nullptr), ahrs::lib::Status::Ok);
    ASSERT_EQ(ahrs_core_update(c, 0.005f, s.gyr.data(), s.acc.data(), with_mag ? s.mag.data() : nullptr),
              AHRS_CORE_OK);
    float q[4];
    ahrs_core_quaternion(c, q);
    ahrs_core_output o;
    ahrs_core_get_output(c, &o);
    for (std::size_t k = 0; k < 4; ++k) {
      ASSERT_EQ(q[k], cpp.quaternion()[k]) << name << " row " << i;
    }
    for (std::size_t k = 0; k < 3; ++k) {
      ASSERT_EQ(o.euler_deg[k], cpp.euler_deg()[k]);
      ASSERT_EQ(o.gyro_bias_rads[k], cpp.gyro_bias_rads()[k]);
    }
    ASSERT_EQ(ahrs_core_flags(c), cpp.flags());
    ASSERT_EQ(o.attitude_valid != 0, cpp.health().attitude_valid);
  }
  const bool robust = std::string(name) == "robust";
  if (!with_mag && robust) {
    EXPECT_NE(cpp.flags() & ahrs::core::kFlagNoHeading, 0u) << "6-axis: no heading";
  }
  // The EKF initialises by TRIAD, which needs the field: 6-axis it stays initialising.
  EXPECT_EQ(cpp.health().attitude_valid, with_mag || robust) << name;
  ahrs_core_destroy(c);
}

TEST(LibApi, CApiEqualsCppApiForEveryEstimator) {
  for (const char* name : {"robust", "ekf", "ekf+comp"}) {
    compare_c_and_cpp(name, true);
    compare_c_and_cpp(name, false);
  }
}

TEST(LibApi, UpdateAndTheCApiNeverAllocate) {
  ahrs::lib::Estimator e;
  std::string error;
  ASSERT_TRUE(e.configure("robust", error)) << error;
  alignas(AHRS_CORE_STATE_ALIGN) unsigned char buf[AHRS_CORE_STATE_BYTES];
  ahrs_core* c = ahrs_core_create(buf, sizeof buf, "ekf+comp", nullptr, nullptr, 0);
  ASSERT_NE(c, nullptr);
  ahrs::test::HeapGuard guard;
  for (int i = 0; i < 2000; ++i) {
    const Synth s = synth(i);
    (void)e.update(0.005f, s.gyr, s.acc, i % 3 == 0 ? &s.mag : nullptr);
    (void)e.update_at(10.0 + 0.005 * i, s.gyr, s.acc, &s.mag, ahrs::lib::MagInput::Held);
    (void)ahrs_core_update(c, 0.005f, s.gyr.data(), s.acc.data(), s.mag.data());
    ahrs_core_output o;
    ahrs_core_get_output(c, &o);
    (void)e.health();
  }
  ahrs_core_reset(c);
  e.reset();
  EXPECT_EQ(guard.allocations(), 0u);
  ahrs_core_destroy(c);
}

TEST(LibApi, TimestampsAndDtGiveTheSameNumbers) {
  ahrs::lib::Estimator a, b;
  std::string error;
  ASSERT_TRUE(a.configure("robust", error)) << error;
  ASSERT_TRUE(b.configure("robust", error)) << error;
  for (int i = 0; i < 1000; ++i) {
    const Synth s = synth(i);
    ASSERT_EQ(a.update(0.005f, s.gyr, s.acc, &s.mag), ahrs::lib::Status::Ok);
    ASSERT_EQ(b.update_at(static_cast<double>(i) * 0.005, s.gyr, s.acc, &s.mag), ahrs::lib::Status::Ok);
    ASSERT_EQ(a.quaternion(), b.quaternion()) << "row " << i;
  }
  const Synth s = synth(0);
  EXPECT_EQ(b.update_at(999 * 0.005, s.gyr, s.acc, &s.mag), ahrs::lib::Status::Duplicate);
  EXPECT_EQ(b.update_at(1.0, s.gyr, s.acc, &s.mag), ahrs::lib::Status::Backwards);
}

TEST(LibApi, ResetStartsAgainWithTheSameNumbers) {
  ahrs::lib::Estimator e;
  std::string error;
  ASSERT_TRUE(e.configure("ekf+comp", error)) << error;
  ahrs::lib::Quatf first{};
  for (int pass = 0; pass < 2; ++pass) {
    for (int i = 0; i < 500; ++i) {
      const Synth s = synth(i);
      ASSERT_EQ(e.update(0.005f, s.gyr, s.acc, &s.mag), ahrs::lib::Status::Ok);
    }
    if (pass == 0) first = e.quaternion();
    e.reset();
  }
  for (int i = 0; i < 500; ++i) {
    const Synth s = synth(i);
    ASSERT_EQ(e.update(0.005f, s.gyr, s.acc, &s.mag), ahrs::lib::Status::Ok);
  }
  EXPECT_EQ(e.quaternion(), first);
}

TEST(LibApi, ErrorsSayWhatIsWrong) {
  ahrs::lib::Estimator e;
  std::string error;
  EXPECT_EQ(e.update(0.01f, {0, 0, 0}, {0, 0, 9.8f}), ahrs::lib::Status::NotConfigured);
  EXPECT_FALSE(e.configure("vqf", error));
  EXPECT_NE(error.find("expected ekf|ekf+comp|robust, found 'vqf'"), std::string::npos) << error;
  error.clear();
  EXPECT_FALSE(e.configure("robust", "/nonexistent/params.toml", error));
  EXPECT_NE(error.find("/nonexistent/params.toml"), std::string::npos) << error;
  ahrs::lib::Params p;
  ASSERT_TRUE(ahrs::lib::default_params("ekf", p, error));
  p.ekf.sigma_g_rads = -1.0f;
  error.clear();
  EXPECT_FALSE(e.configure(p, error));
  EXPECT_FALSE(error.empty());
  ahrs::lib::Conditioning c;
  c.mount[0][0] = 2.0f;  // not a rotation
  error.clear();
  EXPECT_FALSE(e.set_conditioning(c, error));
  EXPECT_NE(error.find("conditioning: "), std::string::npos) << error;

  alignas(AHRS_CORE_STATE_ALIGN) unsigned char buf[AHRS_CORE_STATE_BYTES];
  char err[256] = "";
  EXPECT_EQ(ahrs_core_create(buf, 16, "robust", nullptr, err, sizeof err), nullptr);
  EXPECT_NE(std::strstr(err, "AHRS_CORE_STATE_BYTES"), nullptr) << err;
  EXPECT_EQ(ahrs_core_create(buf, sizeof buf, "madgwick", nullptr, err, sizeof err), nullptr);
  EXPECT_NE(std::strstr(err, "found 'madgwick'"), nullptr) << err;
  EXPECT_LE(ahrs_core_state_bytes(), static_cast<std::size_t>(AHRS_CORE_STATE_BYTES));
  EXPECT_STREQ(ahrs_core_estimator_names(), "ekf|ekf+comp|robust");
}

TEST(LibApi, ParamsFileThroughTheSameReaderAsAhrs) {
  // paper_params.toml names estimator = "ekf+comp"; the name "" takes the file's.
  const std::string path = std::string(AHRS_SOURCE_DIR) + "/firmware/tools/paper_params.toml";
  ahrs::lib::Params p;
  std::string error;
  ASSERT_TRUE(ahrs::lib::default_params("", p, error));
  EXPECT_EQ(ahrs::lib::default_estimator(), "robust");
  ASSERT_TRUE(ahrs::lib::load_params(path, p, error)) << error;
  ahrs::lib::Estimator e;
  ASSERT_TRUE(e.configure("", path, error)) << error;
  EXPECT_EQ(e.params().kind, ahrs::core::EstimatorKind::EkfComp);
  EXPECT_EQ(e.params().kind, p.kind);
  EXPECT_EQ(e.params().ekf.sigma_g_rads, p.ekf.sigma_g_rads);
}

}  // namespace
