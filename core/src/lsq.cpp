#include "ahrs/core/lsq.hpp"

#include <cmath>

namespace ahrs::core {

void LeastSquares3::add(const Vec& x, double y) noexcept {
  for (std::size_t i = 0; i < 3; ++i) {
    for (std::size_t j = 0; j < 3; ++j) xx_[i * 3 + j] += x[i] * x[j];
    xy_[i] += x[i] * y;
  }
  yy_ += y * y;
  ++n_;
}

void LeastSquares3::merge(const LeastSquares3& o) noexcept {
  for (std::size_t i = 0; i < 9; ++i) xx_[i] += o.xx_[i];
  for (std::size_t i = 0; i < 3; ++i) xy_[i] += o.xy_[i];
  yy_ += o.yy_;
  n_ += o.n_;
}

void LeastSquares3::subtract(const LeastSquares3& o) noexcept {
  for (std::size_t i = 0; i < 9; ++i) xx_[i] -= o.xx_[i];
  for (std::size_t i = 0; i < 3; ++i) xy_[i] -= o.xy_[i];
  yy_ -= o.yy_;
  n_ -= o.n_ <= n_ ? o.n_ : n_;
}

bool LeastSquares3::solve(Vec& beta) const noexcept {
  if (n_ < 3) return false;
  // Jacobi scaling s_i = 1/sqrt(A_ii), then Gaussian elimination with partial pivoting on the
  // scaled matrix (whose diagonal is 1), pivots compared against 1e-12.
  Vec s{};
  for (std::size_t i = 0; i < 3; ++i) {
    const double d = xx_[i * 3 + i];
    if (!(d > 0.0) || !std::isfinite(d)) return false;
    s[i] = 1.0 / std::sqrt(d);
  }
  double a[3][4];
  for (std::size_t i = 0; i < 3; ++i) {
    for (std::size_t j = 0; j < 3; ++j) a[i][j] = xx_[i * 3 + j] * s[i] * s[j];
    a[i][3] = xy_[i] * s[i];
  }
  for (std::size_t c = 0; c < 3; ++c) {
    std::size_t p = c;
    for (std::size_t r = c + 1; r < 3; ++r)
      if (std::fabs(a[r][c]) > std::fabs(a[p][c])) p = r;
    if (!(std::fabs(a[p][c]) > 1e-12)) return false;
    if (p != c)
      for (std::size_t j = 0; j < 4; ++j) {
        const double t = a[c][j];
        a[c][j] = a[p][j];
        a[p][j] = t;
      }
    for (std::size_t r = c + 1; r < 3; ++r) {
      const double f = a[r][c] / a[c][c];
      for (std::size_t j = c; j < 4; ++j) a[r][j] -= f * a[c][j];
    }
  }
  Vec z{};
  for (std::size_t ii = 3; ii-- > 0;) {
    double v = a[ii][3];
    for (std::size_t j = ii + 1; j < 3; ++j) v -= a[ii][j] * z[j];
    z[ii] = v / a[ii][ii];
  }
  for (std::size_t i = 0; i < 3; ++i) {
    beta[i] = z[i] * s[i];
    if (!std::isfinite(beta[i])) return false;
  }
  return true;
}

double LeastSquares3::residual(const Vec& b) const noexcept {
  double r = yy_;
  for (std::size_t i = 0; i < 3; ++i) {
    r -= 2.0 * b[i] * xy_[i];
    for (std::size_t j = 0; j < 3; ++j) r += b[i] * xx_[i * 3 + j] * b[j];
  }
  return r;
}

}  // namespace ahrs::core
