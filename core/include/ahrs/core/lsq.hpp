// Linear least squares with three regressors, by accumulated normal equations (double).
// Used by `ahrs tune` to fit the compensator's (K_P, K_I, eps) per channel: the EKF's wrapped
// Euler error e_k is regressed on x_k = [Psi_k, integral Psi_k, 1] (METHOD.md section 8).
// Accumulators add and subtract, so leave-one-file-out fits cost one pass per file.
#pragma once

#include <array>
#include <cstddef>

namespace ahrs::core {

class LeastSquares3 {
 public:
  using Vec = std::array<double, 3>;

  void add(const Vec& x, double y) noexcept;
  void merge(const LeastSquares3& o) noexcept;
  void subtract(const LeastSquares3& o) noexcept;

  // beta minimising sum (y - x.beta)^2. Returns false when the normal matrix is singular or
  // numerically rank deficient (pivot below 1e-12 of its diagonal scale) or n < 3.
  [[nodiscard]] bool solve(Vec& beta) const noexcept;
  // Residual sum of squares at beta.
  [[nodiscard]] double residual(const Vec& beta) const noexcept;
  [[nodiscard]] double sum_y2() const noexcept { return yy_; }
  [[nodiscard]] std::size_t count() const noexcept { return n_; }

 private:
  std::array<double, 9> xx_{};  // row-major X^T X
  Vec xy_{};                     // X^T y
  double yy_ = 0.0;
  std::size_t n_ = 0;
};

}  // namespace ahrs::core
