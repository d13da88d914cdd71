// Least squares of the compensator fit: recovers known gains from a synthetic error signal.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "ahrs/core/lsq.hpp"
#include "ahrs/firmware/tools/evaluation.hpp"

using ahrs::core::LeastSquares3;

TEST(LeastSquares, RecoversKnownGainsFromSyntheticErrorSignal) {
  // Psi rotating at a constant norm, I its integral, e = kp Psi + ki I + eps + noise.
  std::mt19937 rng(42);
  std::normal_distribution<double> noise(0.0, 0.05);
  const double kp = -2.5, ki = 0.013, eps = 1.7, dt = 0.0035;
  LeastSquares3 ls;
  double integ = 0.0, psi_prev = 0.0;
  for (int k = 0; k < 50000; ++k) {
    const double t = k * dt;
    const double psi = std::cos(0.3 * t) + 0.2 * std::sin(1.7 * t);
    if (k > 0) integ += 0.5 * dt * (psi + psi_prev);
    psi_prev = psi;
    ls.add({psi, integ, 1.0}, kp * psi + ki * integ + eps + noise(rng));
  }
  LeastSquares3::Vec b{};
  ASSERT_TRUE(ls.solve(b));
  EXPECT_NEAR(b[0], kp, 2e-3);
  EXPECT_NEAR(b[1], ki, 2e-4);
  EXPECT_NEAR(b[2], eps, 2e-3);
  EXPECT_NEAR(std::sqrt(ls.residual(b) / static_cast<double>(ls.count())), 0.05, 2e-3);
  // Exact data: exact gains.
  LeastSquares3 exact;
  for (int k = 0; k < 100; ++k) {
    const double x0 = std::sin(0.1 * k), x1 = 0.01 * k * k;
    exact.add({x0, x1, 1.0}, 3.0 * x0 - 0.5 * x1 + 0.25);
  }
  ASSERT_TRUE(exact.solve(b));
  EXPECT_NEAR(b[0], 3.0, 1e-9);
  EXPECT_NEAR(b[1], -0.5, 1e-9);
  EXPECT_NEAR(b[2], 0.25, 1e-9);
}

TEST(LeastSquares, SingularWhenARegressorIsConstant) {
  LeastSquares3 ls;
  for (int k = 0; k < 100; ++k) ls.add({1.0, 0.1 * k, 1.0}, 2.0);  // Psi constant == the offset column
  LeastSquares3::Vec b{};
  EXPECT_FALSE(ls.solve(b));
  LeastSquares3 few;
  few.add({1.0, 2.0, 1.0}, 1.0);
  EXPECT_FALSE(few.solve(b));
}

TEST(LeastSquares, SubtractGivesTheFitOfTheRest) {
  // Leave-one-out by subtraction equals fitting the other part directly.
  LeastSquares3 a, b, all;
  for (int k = 0; k < 300; ++k) {
    const double x0 = std::sin(0.05 * k), x1 = std::cos(0.013 * k);
    const double y = 1.0 * x0 + 2.0 * x1 + 3.0 + ((k * 7919) % 13) * 0.01;
    (k < 150 ? a : b).add({x0, x1, 1.0}, y);
    all.add({x0, x1, 1.0}, y);
  }
  all.subtract(a);
  LeastSquares3::Vec x{}, y{};
  ASSERT_TRUE(all.solve(x));
  ASSERT_TRUE(b.solve(y));
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(x[i], y[i], 1e-9);
  EXPECT_EQ(all.count(), b.count());
}

TEST(LeastSquares, FitCompensatorMapsCoefficientsToGainsAndEps) {
  // u = kp Psi + ki I + eps is fitted to the error e: kp, ki and eps are the regression
  // coefficients themselves (Theta_comp = Theta_EKF - u).
  std::array<LeastSquares3, 3> fit{};
  for (int k = 0; k < 1000; ++k) {
    const double psi = std::sin(0.01 * k), in = 0.001 * k;
    for (int c = 0; c < 3; ++c) fit[static_cast<std::size_t>(c)].add({psi, in, 1.0}, (c + 1) * psi - 0.5 * in + 2.0 * c - 1.0);
  }
  ahrs::core::CompensatorParams comp;
  comp.regulator = ahrs::core::Regulator::Running;
  std::string err;
  ASSERT_TRUE(ahrs::firmware::tools::fit_compensator(fit, comp, err)) << err;
  for (std::size_t c = 0; c < 3; ++c) {
    EXPECT_NEAR(comp.kp[c], static_cast<float>(c + 1), 1e-4);
    EXPECT_NEAR(comp.ki[c], -0.5f, 1e-4);
    EXPECT_NEAR(comp.eps_deg[c], 2.0f * static_cast<float>(c) - 1.0f, 1e-4);
  }
  EXPECT_EQ(comp.regulator, ahrs::core::Regulator::Fixed);
  std::array<LeastSquares3, 3> empty{};
  EXPECT_FALSE(ahrs::firmware::tools::fit_compensator(empty, comp, err));
  EXPECT_NE(err.find("roll channel is singular"), std::string::npos) << err;
}
