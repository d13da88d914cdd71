// Gyro bias over die temperature: the model, its evaluation and its fit. See the header.
#include "ahrs/core/gyro_temperature.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace ahrs::core {

namespace {

bool finite3(const Vec3f& v) noexcept {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

// Solves the n x n system a x = b (n <= 4) by Gaussian elimination with partial pivoting. False
// when a pivot is below 1e-12 of the largest diagonal element (singular or rank deficient).
template <std::size_t N>
bool solve(std::array<std::array<double, N>, N> a, std::array<double, N> b,
           std::array<double, N>& x) noexcept {
  double scale = 0.0;
  for (std::size_t i = 0; i < N; ++i) scale = std::max(scale, std::fabs(a[i][i]));
  if (!(scale > 0.0) || !std::isfinite(scale)) return false;
  for (std::size_t c = 0; c < N; ++c) {
    std::size_t piv = c;
    for (std::size_t r = c + 1; r < N; ++r)
      if (std::fabs(a[r][c]) > std::fabs(a[piv][c])) piv = r;
    if (!(std::fabs(a[piv][c]) > 1e-12 * scale)) return false;
    std::swap(a[c], a[piv]);
    std::swap(b[c], b[piv]);
    for (std::size_t r = c + 1; r < N; ++r) {
      const double f = a[r][c] / a[c][c];
      for (std::size_t k = c; k < N; ++k) a[r][k] -= f * a[c][k];
      b[r] -= f * b[c];
    }
  }
  for (std::size_t c = N; c-- > 0;) {
    double s = b[c];
    for (std::size_t k = c + 1; k < N; ++k) s -= a[c][k] * x[k];
    x[c] = s / a[c][c];
    if (!std::isfinite(x[c])) return false;
  }
  return true;
}

// One order's least-squares fit in x = (T - mid) / half: coefficients per axis (of x^k) and the
// per-axis RMS residual. False when the normal equations are singular.
template <std::size_t N>
bool fit_order(const std::vector<GyroTempPoint>& pts, double mid, double half, std::array<Vec3d, N>& coef,
               Vec3d& rms) {
  std::array<std::array<double, N>, N> ata{};
  std::array<Vec3d, N> atb{};
  for (const GyroTempPoint& p : pts) {
    const double x = (p.temp_degC - mid) / half;
    std::array<double, N> phi{};
    double xp = 1.0;
    for (std::size_t k = 0; k < N; ++k) {
      phi[k] = xp;
      xp *= x;
    }
    for (std::size_t i = 0; i < N; ++i) {
      for (std::size_t j = 0; j < N; ++j) ata[i][j] += phi[i] * phi[j];
      for (std::size_t ax = 0; ax < 3; ++ax) atb[i][ax] += phi[i] * p.bias_rads[ax];
    }
  }
  for (std::size_t ax = 0; ax < 3; ++ax) {
    std::array<double, N> b{}, sol{};
    for (std::size_t i = 0; i < N; ++i) b[i] = atb[i][ax];
    if (!solve<N>(ata, b, sol)) return false;
    for (std::size_t i = 0; i < N; ++i) coef[i][ax] = sol[i];
  }
  rms = {};
  for (const GyroTempPoint& p : pts) {
    const double x = (p.temp_degC - mid) / half;
    for (std::size_t ax = 0; ax < 3; ++ax) {
      double y = 0.0;
      for (std::size_t k = N; k-- > 0;) y = y * x + coef[k][ax];
      const double e = p.bias_rads[ax] - y;
      rms[ax] += e * e;
    }
  }
  for (double& r : rms) r = std::sqrt(r / static_cast<double>(pts.size()));
  return true;
}

double max3(const Vec3d& v) { return std::max(v[0], std::max(v[1], v[2])); }

// The coefficients of x^k, x = (T - mid) / half, as coefficients of (T - mid)^k.
template <std::size_t N>
GyroTempModel to_model(const std::array<Vec3d, N>& coef, double mid, double half, double lo, double hi) {
  GyroTempModel m;
  m.enabled = true;
  m.order = static_cast<int>(N) - 1;
  m.ref_degC = static_cast<float>(mid);
  m.lo_degC = static_cast<float>(lo);
  m.hi_degC = static_cast<float>(hi);
  double hk = 1.0;
  for (std::size_t k = 0; k < N; ++k) {
    for (std::size_t ax = 0; ax < 3; ++ax) m.coeff[k][ax] = static_cast<float>(coef[k][ax] / hk);
    hk *= half;
  }
  return m;
}

std::string fmt(const char* f, double a, double b) {
  char s[200];
  std::snprintf(s, sizeof s, f, a, b);
  return s;
}

}  // namespace

const char* validate_gyro_temp(const GyroTempModel& m) noexcept {
  if (m.order != 1 && m.order != 3) return "order must be 1 (linear) or 3 (cubic)";
  if (!std::isfinite(m.ref_degC) || !std::isfinite(m.lo_degC) || !std::isfinite(m.hi_degC))
    return "the range or the reference is not finite";
  if (!(m.lo_degC >= kGyroTempMinDegC && m.hi_degC <= kGyroTempMaxDegC && m.lo_degC < m.hi_degC))
    return "the range must satisfy -60 <= low < high <= 150 [deg C]";
  if (!(m.ref_degC >= m.lo_degC && m.ref_degC <= m.hi_degC)) return "the reference must lie inside the range";
  for (std::size_t k = 0; k < m.coeff.size(); ++k) {
    if (!finite3(m.coeff[k])) return "a coefficient is not finite";
    if (static_cast<int>(k) > m.order &&
        (m.coeff[k][0] != 0.0f || m.coeff[k][1] != 0.0f || m.coeff[k][2] != 0.0f))
      return "a coefficient above the model's order is not 0";
  }
  constexpr int kChecks = 33;
  for (int i = 0; i < kChecks; ++i) {
    const float t =
        m.lo_degC + (m.hi_degC - m.lo_degC) * static_cast<float>(i) / static_cast<float>(kChecks - 1);
    int side = 0;
    const Vec3f b = gyro_temp_bias(m, t, side);
    for (const float x : b)
      if (!(std::fabs(x) <= kGyroTempMaxBiasRads))
        return "the bias exceeds 1 rad/s (57 deg/s) inside the range";
  }
  return "";
}

Vec3f gyro_temp_bias(const GyroTempModel& m, float temp_degC, int& side) noexcept {
  float t = temp_degC;
  side = 0;
  if (t < m.lo_degC) {
    t = m.lo_degC;
    side = -1;
  } else if (t > m.hi_degC) {
    t = m.hi_degC;
    side = 1;
  }
  const float x = t - m.ref_degC;
  Vec3f b{};
  for (std::size_t ax = 0; ax < 3; ++ax) {
    float y = m.coeff[3][ax];
    y = y * x + m.coeff[2][ax];
    y = y * x + m.coeff[1][ax];
    b[ax] = y * x + m.coeff[0][ax];
  }
  return b;
}

GyroTempFit fit_gyro_temperature(const std::vector<GyroTempPoint>& pts, const GyroTempFitOptions& opt) {
  GyroTempFit f;
  f.points = pts.size();
  if (pts.empty()) {
    f.reason = "no rest period with a temperature: keep the device still while it warms up";
    return f;
  }
  double lo = pts.front().temp_degC, hi = lo;
  for (const GyroTempPoint& p : pts) {
    if (!std::isfinite(p.temp_degC) || !std::isfinite(p.bias_rads[0]) || !std::isfinite(p.bias_rads[1]) ||
        !std::isfinite(p.bias_rads[2])) {
      f.reason = "a rest point is not finite";
      return f;
    }
    lo = std::min(lo, p.temp_degC);
    hi = std::max(hi, p.temp_degC);
  }
  f.lo_degC = lo;
  f.hi_degC = hi;
  if (pts.size() < opt.min_points) {
    f.reason = fmt("only %.0f rest windows (at least %.0f needed): keep the device still longer",
                   static_cast<double>(pts.size()), static_cast<double>(opt.min_points));
    return f;
  }
  if (!(hi - lo >= opt.min_range_degC)) {
    f.too_narrow = true;
    f.reason =
        fmt("the die temperature spans %.1f deg C (at least %.1f needed): start the capture cold and let "
            "the device warm up (or heat it) while it rests",
            hi - lo, opt.min_range_degC);
    return f;
  }
  const double mid = 0.5 * (lo + hi), half = 0.5 * (hi - lo);
  std::array<Vec3d, 2> lin{};
  Vec3d lin_rms{};
  if (!fit_order<2>(pts, mid, half, lin, lin_rms)) {
    f.reason = "the linear fit is singular (the points do not spread over the temperature range)";
    return f;
  }
  f.linear_residual_rads = max3(lin_rms);
  std::array<Vec3d, 4> cub{};
  Vec3d cub_rms{};
  const bool cubic_ok = fit_order<4>(pts, mid, half, cub, cub_rms);
  if (cubic_ok) f.cubic_residual_rads = max3(cub_rms);
  const bool take_cubic = cubic_ok && f.cubic_residual_rads < opt.cubic_ratio * f.linear_residual_rads &&
                          f.linear_residual_rads - f.cubic_residual_rads > opt.cubic_min_gain_rads;
  f.model = take_cubic ? to_model<4>(cub, mid, half, lo, hi) : to_model<2>(lin, mid, half, lo, hi);
  f.residual_rads = take_cubic ? cub_rms : lin_rms;
  const char* why = validate_gyro_temp(f.model);
  if (why[0] != '\0') {
    f.reason = std::string("the fitted model is not usable: ") + why;
    f.model = GyroTempModel{};
    return f;
  }
  f.ok = true;
  return f;
}

void GyroTempCollector::add(const Vec3f& gyr_rads, const Vec3f& acc_ms2, float temp_degC) {
  if (!std::isfinite(temp_degC)) temp_bad_ = true;
  temp_sum_ += static_cast<double>(temp_degC);
  rest_.add(gyr_rads, acc_ms2);
  if (rest_.count() >= window_) close_window();
}

void GyroTempCollector::close_window() {
  const GyroBiasFit g = rest_.fit(rest_opt_);
  const double t = temp_sum_ / static_cast<double>(rest_.count());
  if (temp_bad_ || !std::isfinite(t)) {
    ++no_temp_;
  } else if (!g.ok) {
    ++moving_;
  } else {
    GyroTempPoint p;
    p.temp_degC = t;
    for (std::size_t i = 0; i < 3; ++i) p.bias_rads[i] = static_cast<double>(g.bias_rads[i]);
    points_.push_back(p);
  }
  rest_ = RestAccumulator{};
  temp_sum_ = 0.0;
  temp_bad_ = false;
}

}  // namespace ahrs::core
