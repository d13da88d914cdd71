// The estimators that `--estimator NAME` and `[estimator] kind` select, and AnyEstimator, which
// holds the selected one in place (no heap). Adding an estimator: a class implementing Estimator
// (estimator_iface.hpp), an EstimatorKind value, and one entry in kEstimators (estimator_registry.cpp).
#pragma once

#include <cstddef>
#include <new>
#include <span>
#include <string_view>

#include "ahrs/core/estimator.hpp"
#include "ahrs/core/estimator_iface.hpp"

namespace ahrs::core {

// Room for the largest estimator, in place.
inline constexpr std::size_t kEstimatorStorageBytes = 1024;

struct EstimatorEntry {
  EstimatorKind kind;
  std::string_view name;     // the command-line name
  std::string_view summary;  // one line for --help
  Estimator* (*construct)(void* storage, const EstimatorParams& params) noexcept;
  void (*destroy)(Estimator* e) noexcept;
  std::size_t size;
};

template <class T>
constexpr EstimatorEntry estimator_entry(EstimatorKind kind, std::string_view name, std::string_view summary) noexcept {
  static_assert(sizeof(T) <= kEstimatorStorageBytes, "raise kEstimatorStorageBytes");
  static_assert(alignof(T) <= 64, "AnyEstimator's storage is 64-byte aligned");
  return {kind, name, summary,
          [](void* p, const EstimatorParams& prm) noexcept -> Estimator* { return ::new (p) T(prm); },
          [](Estimator* e) noexcept { static_cast<T*>(e)->~T(); }, sizeof(T)};
}

// The names of the registry ("ekf", "ekf+comp", "robust") as every command line uses them.
std::string_view to_string(EstimatorKind kind) noexcept;
// true and kind set when name is a registered name; false otherwise.
bool parse_estimator_kind(std::string_view name, EstimatorKind& kind) noexcept;
// The accepted names, for help texts: "ekf|ekf+comp|robust".
std::string_view estimator_kind_names() noexcept;

// Every registered estimator, in the order help texts list them.
std::span<const EstimatorEntry> estimators() noexcept;
// The entry of kind, or nullptr.
const EstimatorEntry* find_estimator(EstimatorKind kind) noexcept;

class AnyEstimator final : public Estimator {
 public:
  AnyEstimator() noexcept : AnyEstimator(EstimatorParams{}) {}
  explicit AnyEstimator(const EstimatorParams& p) noexcept { configure(p); }
  ~AnyEstimator() override { destroy(); }
  AnyEstimator(const AnyEstimator&) = delete;
  AnyEstimator& operator=(const AnyEstimator&) = delete;

  // Constructs the estimator of p.kind (in place of the previous one) with p.
  void configure(const EstimatorParams& p) noexcept override;
  void reset() noexcept override { e_->reset(); }
  void reinitialise() noexcept override { e_->reinitialise(); }
  Output step(const Sample& s) noexcept override { return e_->step(s); }
  const EstimatorParams& params() const noexcept override { return e_->params(); }
  Vec3f gyro_bias() const noexcept override { return e_->gyro_bias(); }
  void seed_gyro_bias(const Vec3f& b) noexcept override { e_->seed_gyro_bias(b); }

  Estimator& get() noexcept { return *e_; }
  const Estimator& get() const noexcept { return *e_; }

 private:
  void destroy() noexcept;
  alignas(64) unsigned char storage_[kEstimatorStorageBytes];
  Estimator* e_ = nullptr;
  const EstimatorEntry* entry_ = nullptr;
};

}  // namespace ahrs::core
