// The magnetometer fits on arbitrary field samples: core::solve_quadric (every model), the
// offline core::fit_magnetometer and the online core::MagLearner (its fits forced to run: short
// periods, no stability window). Properties: a fit either refuses or is finite; what the learner
// hands to the conditioner (take_update) is finite, non-singular and within max_offset_uT; its
// quality signals are finite.
//
// Input: byte 0 chooses the decoding (bit 0: int16 triples scaled to +-164 uT, else raw float
// bits, NaN and infinity included; bit 1: the estimator's disturbed flag on every other sample);
// then 12-byte records: the field (3 values) and the accelerometer direction (3 more values).
#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "ahrs/core/calibration_fit.hpp"
#include "ahrs/core/mag_learner.hpp"
#include "fuzz_check.hpp"
#include "targets.hpp"

namespace ahrs::fuzz {

namespace {

float decode(const std::uint8_t* p, bool ints) {
  if (ints) {
    std::int16_t v = 0;
    std::memcpy(&v, p, sizeof v);
    return static_cast<float>(v) * 0.005f;
  }
  float f = 0.0f;
  std::memcpy(&f, p, sizeof f);
  return f;
}

bool finite(const core::Vec3f& v) {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

void check_quadrics(const std::vector<core::Vec3d>& pts) {
  core::QuadricNormals nq;
  for (const core::Vec3d& p : pts) nq.add(p);
  for (core::QuadricModel m : {core::QuadricModel::Ellipsoid, core::QuadricModel::Diagonal,
                               core::QuadricModel::Sphere, core::QuadricModel::Circle}) {
    core::Vec3d uo{};
    core::Mat3d mm{};
    if (core::solve_quadric(nq, m, uo, mm) != nullptr) continue;
    for (std::size_t i = 0; i < 3; ++i) {
      AHRS_FUZZ_CHECK(std::isfinite(uo[i]), "solve_quadric: a non-finite centre");
      for (std::size_t j = 0; j < 3; ++j)
        AHRS_FUZZ_CHECK(std::isfinite(mm[i][j]), "solve_quadric: a non-finite matrix");
    }
  }
  const core::EllipsoidFit f = core::fit_magnetometer(pts, core::MagFitOptions{0.0, 10, 1.0});
  if (f.ok) {
    AHRS_FUZZ_CHECK(finite(f.offset) && std::isfinite(f.radius) && std::isfinite(f.residual_rms),
                    "fit_magnetometer: ok with a non-finite result");
    for (const auto& row : f.matrix) AHRS_FUZZ_CHECK(finite(row), "fit_magnetometer: a non-finite matrix");
  }
}

void check_update(const core::Vec3f& off, const core::Mat3f& m, const core::MagLearnerParams& p) {
  AHRS_FUZZ_CHECK(finite(off), "learner: a non-finite offset applied");
  for (const auto& row : m) AHRS_FUZZ_CHECK(finite(row), "learner: a non-finite matrix applied");
  // in float, as core::SampleConditioner checks it
  const float det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                    m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                    m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  AHRS_FUZZ_CHECK(std::fabs(det) > 1e-6f, "learner: a singular matrix applied");
  const float n = std::sqrt(off[0] * off[0] + off[1] * off[1] + off[2] * off[2]);
  AHRS_FUZZ_CHECK(n <= p.max_offset_uT, "learner: an offset above max_offset_uT applied");
}

}  // namespace

int fuzz_mag_fit(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const bool ints = (data[0] & 1u) != 0, disturb = (data[0] & 2u) != 0;
  const std::size_t stride = ints ? 12 : 24, width = ints ? 2 : 4;
  std::vector<core::Vec3d> pts;
  static const std::unique_ptr<core::MagLearner> learner = std::make_unique<core::MagLearner>();
  core::MagLearnerParams p;
  p.min_points = 10;
  p.fit_period_s = 0.01f;
  p.store_period_s = p.bin_period_s = 0.001f;
  p.stable_s = 0.0f;
  p.min_turn_deg = 0.0f;
  p.max_dip_std_deg = 180.0f;  // random accelerometer directions: no dip test
  AHRS_FUZZ_CHECK(*learner->configure(p, core::Calibration{}, 0.0f) == '\0',
                  "learner: default configure refused");
  double t = 0.0;
  core::Vec3f off{};
  core::Mat3f m{};
  auto step = [&](const core::Vec3f& mag, bool fresh, const core::Vec3f& acc, std::uint32_t flags) {
    t += 0.01;
    learner->step(t, 0.01f, mag, fresh, acc, {0.1f, 0.0f, 0.2f}, flags);
    if (learner->take_update(off, m)) check_update(off, m, p);
  };
  for (std::size_t i = 1, k = 0; i + stride <= size; i += stride, ++k) {
    const core::Vec3f mag{decode(data + i, ints), decode(data + i + width, ints),
                          decode(data + i + 2 * width, ints)};
    core::Vec3f acc{decode(data + i + 3 * width, ints), decode(data + i + 4 * width, ints),
                    decode(data + i + 5 * width, ints)};
    if (ints) acc = {acc[0] * 0.1f, acc[1] * 0.1f, acc[2] * 0.1f + 9.8f};
    pts.push_back({mag[0], mag[1], mag[2]});
    step(mag, true, acc, disturb && (k % 2) == 1 ? core::kFlagMagDisturbed : 0u);
  }
  // Let the fit in progress (and one more) run to the end on samples without a fresh field.
  for (std::size_t i = 0; i < 2 * (2 * core::MagLearner::kStore / core::MagLearner::kChunk + 8); ++i)
    step({0.0f, 0.0f, 0.0f}, false, {0.0f, 0.0f, 9.8f}, 0u);
  const core::MagLearnerStatus& s = learner->status();
  AHRS_FUZZ_CHECK(
      std::isfinite(s.reject_fraction) && std::isfinite(s.tilt_deg) && std::isfinite(s.candidate_s),
      "learner: a non-finite status");
  if (s.fit.valid)
    AHRS_FUZZ_CHECK(finite(s.fit.offset_uT) && std::isfinite(s.fit.residual_uT) &&
                        std::isfinite(s.fit.field_uT) && std::isfinite(s.fit.coverage),
                    "learner: a valid fit with non-finite quality");
  check_quadrics(pts);
  return 0;
}

}  // namespace ahrs::fuzz
