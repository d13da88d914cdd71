#include "ahrs/core/estimator_registry.hpp"

#include <array>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/robust_estimator.hpp"

namespace ahrs::core {

namespace {

const std::array kEstimators = {
    estimator_entry<AttitudeEstimator>(EstimatorKind::Ekf, "ekf", "the paper's quaternion EKF (with the start-up gyro bias stage when configured)"),
    estimator_entry<AttitudeEstimator>(EstimatorKind::EkfComp, "ekf+comp", "the paper's EKF + error prediction filter, PI controller and regulator"),
    estimator_entry<RobustEstimator>(EstimatorKind::Robust, "robust", "tilt/heading split, gyro bias tracking, magnetic and acceleration disturbance rejection"),
};

}  // namespace

std::span<const EstimatorEntry> estimators() noexcept { return kEstimators; }

const EstimatorEntry* find_estimator(EstimatorKind kind) noexcept {
  for (const EstimatorEntry& e : kEstimators)
    if (e.kind == kind) return &e;
  return nullptr;
}

std::string_view to_string(EstimatorKind kind) noexcept {
  const EstimatorEntry* e = find_estimator(kind);
  return e ? e->name : "unknown";
}

bool parse_estimator_kind(std::string_view name, EstimatorKind& kind) noexcept {
  for (const EstimatorEntry& e : kEstimators) {
    if (name == e.name) {
      kind = e.kind;
      return true;
    }
  }
  return false;
}

std::string_view estimator_kind_names() noexcept {
  // Built once from the table: "ekf|ekf+comp|robust".
  static const auto names = [] {
    std::array<char, 256> buf{};
    std::size_t n = 0;
    for (const EstimatorEntry& e : kEstimators) {
      if (n > 0 && n < buf.size() - 1) buf[n++] = '|';
      for (char c : e.name)
        if (n < buf.size() - 1) buf[n++] = c;
    }
    return std::pair{buf, n};
  }();
  return std::string_view(names.first.data(), names.second);
}

void AnyEstimator::destroy() noexcept {
  if (e_ != nullptr) entry_->destroy(e_);
  e_ = nullptr;
  entry_ = nullptr;
}

void AnyEstimator::configure(const EstimatorParams& p) noexcept {
  const EstimatorEntry* want = find_estimator(p.kind);
  if (want == nullptr) want = &kEstimators[0];
  if (want == entry_ && e_ != nullptr && want->construct == entry_->construct) {
    e_->configure(p);
    return;
  }
  destroy();
  entry_ = want;
  e_ = want->construct(storage_, p);
  e_->configure(p);
}

}  // namespace ahrs::core
