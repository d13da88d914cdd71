// A plain double-precision transcription of METHOD.md sections 2-5 (TRIAD, F_k, Q_k, the 6-row
// measurement with the corrected Jacobian, the batch Joseph-form update with a 6x6 inverse and the
// normalisation with covariance projection). Written for clarity, not speed: the tests compare the
// float estimator (which uses an equivalent 4-row form) against it.
#pragma once

#include <Eigen/Dense>
#include <cmath>

#include "ahrs/core/estimator.hpp"

namespace ahrs::test {

struct ReferenceEkf {
  using V3 = Eigen::Vector3d;
  using V4 = Eigen::Vector4d;
  using M3 = Eigen::Matrix3d;
  using M4 = Eigen::Matrix4d;

  core::EkfParams p;
  V3 up, north;
  V4 q = V4(1, 0, 0, 0);
  M4 P = M4::Zero();
  bool init = false;

  explicit ReferenceEkf(const core::EkfParams& params) : p(params) {
    const bool ned = p.frame == core::NavFrame::Ned;
    up = ned ? V3(0, 0, -1) : V3(0, 0, 1);
    north = ned ? V3(1, 0, 0) : V3(0, 1, 0);
  }

  static M3 dcm(const V4& q) {  // C_b^n
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    M3 c;
    c << w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y), 2 * (x * y + w * z),
        w * w - x * x + y * y - z * z, 2 * (y * z - w * x), 2 * (x * z - w * y), 2 * (y * z + w * x),
        w * w - x * x - y * y + z * z;
    return c;
  }
  static Eigen::Matrix<double, 4, 3> xi(const V4& q) {
    Eigen::Matrix<double, 4, 3> m;
    m << -q[1], -q[2], -q[3], q[0], -q[3], q[2], q[3], q[0], -q[1], -q[2], q[1], q[0];
    return m;
  }
  static M4 omega(const V3& w) {
    M4 m;
    m << 0, -w[0], -w[1], -w[2], w[0], 0, w[2], -w[1], w[1], -w[2], 0, w[0], w[2], w[1], -w[0], 0;
    return m;
  }
  static V4 shepperd(const M3& c) {
    const double tr = c.trace();
    V4 q;
    if (tr >= c(0, 0) && tr >= c(1, 1) && tr >= c(2, 2)) {
      const double w = 0.5 * std::sqrt(1 + tr);
      q = V4(w, (c(2, 1) - c(1, 2)) / (4 * w), (c(0, 2) - c(2, 0)) / (4 * w), (c(1, 0) - c(0, 1)) / (4 * w));
    } else if (c(0, 0) >= c(1, 1) && c(0, 0) >= c(2, 2)) {
      const double x = 0.5 * std::sqrt(1 + c(0, 0) - c(1, 1) - c(2, 2));
      q = V4((c(2, 1) - c(1, 2)) / (4 * x), x, (c(0, 1) + c(1, 0)) / (4 * x), (c(0, 2) + c(2, 0)) / (4 * x));
    } else if (c(1, 1) >= c(2, 2)) {
      const double y = 0.5 * std::sqrt(1 - c(0, 0) + c(1, 1) - c(2, 2));
      q = V4((c(0, 2) - c(2, 0)) / (4 * y), (c(0, 1) + c(1, 0)) / (4 * y), y, (c(1, 2) + c(2, 1)) / (4 * y));
    } else {
      const double z = 0.5 * std::sqrt(1 - c(0, 0) - c(1, 1) + c(2, 2));
      q = V4((c(1, 0) - c(0, 1)) / (4 * z), (c(0, 2) + c(2, 0)) / (4 * z), (c(1, 2) + c(2, 1)) / (4 * z), z);
    }
    q.normalize();
    return q[0] < 0 ? V4(-q) : q;
  }
  // dh_r/dq = 2 [w r + r x v | (v.r) I + v r^T - r v^T + w [r x]] (METHOD.md section 4)
  static Eigen::Matrix<double, 3, 4> jac(const V4& q, const V3& r) {
    const double w = q[0];
    const V3 v(q[1], q[2], q[3]);
    M3 rx;
    rx << 0, -r[2], r[1], r[2], 0, -r[0], -r[1], r[0], 0;
    Eigen::Matrix<double, 3, 4> j;
    j.col(0) = w * r + r.cross(v);
    j.rightCols<3>() = v.dot(r) * M3::Identity() + v * r.transpose() - r * v.transpose() + w * rx;
    return 2 * j;
  }

  void triad(const V3& f, const V3& m) {
    M3 mb, mn;
    const V3 t1b = f.normalized(), t2b = f.cross(m).normalized();
    const V3 t1n = up, t2n = up.cross(north).normalized();
    mb << t1b, t2b, t1b.cross(t2b);
    mn << t1n, t2n, t1n.cross(t2n);
    q = shepperd(mn * mb.transpose());
    const double s0 = double(p.sigma0_rad);
    P = s0 * s0 / 4 * xi(q) * xi(q).transpose();
    init = true;
  }

  void step(double dt, const V3& w, const V3& f, const V3& m) {
    // prediction
    const double th = w.norm() * dt;
    const double a = th / 2;
    const double sinc = a < 1e-4 ? 1 - a * a / 6 + a * a * a * a / 120 : std::sin(a) / a;
    const M4 F = std::cos(a) * M4::Identity() + dt / 2 * sinc * omega(w);
    const double sg = double(p.sigma_g_rads);
    const M4 Q = sg * sg * dt * dt / 4 * xi(q) * xi(q).transpose();
    q = F * q;
    P = F * P * F.transpose() + Q;
    // measurement
    const V3 s = f.normalized();
    const M3 cnb = dcm(q).transpose();
    const V3 hu = cnb * up, hn = cnb * north;
    const V3 v = p.vertical == core::Vertical::Measured ? s : V3(hu.normalized());
    const V3 mp = m - v.dot(m) * v;
    const V3 mb = mp.normalized();
    const double alpha = std::acos(std::clamp(s.dot(hu), -1.0, 1.0));
    const double U = double(p.kc) + double(p.kr_per_rad) * alpha;
    const double cU = double(p.c_mag) * U;
    Eigen::Matrix<double, 6, 4> H;
    H << jac(q, up), jac(q, north);
    Eigen::Matrix<double, 6, 1> y;
    y << s - hu, mb - hn;
    Eigen::Matrix<double, 6, 6> R = Eigen::Matrix<double, 6, 6>::Zero();
    R.diagonal() << U, U, U, cU, cU, cU;
    const Eigen::Matrix<double, 6, 6> S = H * P * H.transpose() + R;
    const Eigen::Matrix<double, 4, 6> K = P * H.transpose() * S.inverse();
    q = q + K * y;
    const M4 IKH = M4::Identity() - K * H;
    P = IKH * P * IKH.transpose() + K * R * K.transpose();
    // normalisation
    q.normalize();
    const M4 J = M4::Identity() - q * q.transpose();
    P = J * P * J.transpose();
    P = 0.5 * (P + P.transpose()).eval();
  }

  // sensor -> ENU, w >= 0
  V4 q_enu() const {
    V4 e = q;
    if (p.frame == core::NavFrame::Ned) {
      const double r = std::sqrt(0.5);
      e = V4(-r * (q[1] + q[2]), r * (q[0] + q[3]), r * (q[0] - q[3]), r * (q[2] - q[1]));
    }
    return e[0] < 0 ? V4(-e) : e;
  }
};

// Rotation angle between two quaternions (sign-free, normalised here) [rad], as
// 2 atan2(|vec(a* b)|, |a . b|), which stays accurate for tiny angles (acos(a . b) does not).
inline double quat_angle(const Eigen::Vector4d& a0, const Eigen::Vector4d& b0) {
  const Eigen::Vector4d a = a0.normalized(), b = b0.normalized();
  const double w = a.dot(b);
  const Eigen::Vector3d va(a[1], a[2], a[3]), vb(b[1], b[2], b[3]);
  const Eigen::Vector3d v = a[0] * vb - b[0] * va - va.cross(vb);
  return 2 * std::atan2(v.norm(), std::abs(w));
}

}  // namespace ahrs::test
