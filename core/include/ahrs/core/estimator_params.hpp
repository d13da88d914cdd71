// Every estimator's parameter tables together (attitude_estimator.hpp: ekf, compensator, gyro_bias;
// robust_estimator.hpp: robust) and the validation derived from them.
//
// OS-free, allocation-free, exception-free.
#pragma once

#include <array>
#include <cstddef>
#include <string_view>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/estimator.hpp"
#include "ahrs/core/param_table.hpp"
#include "ahrs/core/robust_estimator.hpp"

namespace ahrs::core {

// f(section, block) for each block of p in the params file's order: ekf, compensator, gyro_bias,
// robust (P: EstimatorParams or const EstimatorParams).
template <class P, class F>
void for_each_param_section(P& p, F&& f) {
  f(kEkfSection, p.ekf);
  f(kCompensatorSection, p.comp);
  f(kGyroBiasSection, p.gyro_bias);
  f(kRobustSection, p.robust);
}

// Why parameters cannot be used, or empty: "<section>.<key> must be in <range> [unit]" from the
// tables, or a rule between fields (robust_param_rules). A value, so no buffer is shared.
class ParamProblem {
 public:
  [[nodiscard]] bool empty() const noexcept { return size_ == 0; }
  [[nodiscard]] std::string_view message() const noexcept { return {text_.data(), size_}; }
  void set(std::string_view s) noexcept;
  void set_out_of_range(const char* section, const char* key, const ParamRange& r, const char* unit,
                        bool each) noexcept;
  void set_not_a_choice(const char* section, const char* key) noexcept;

 private:
  std::array<char, 192> text_{};
  std::size_t size_ = 0;
};

// The range as the messages write it: "(0, 10]", "[-100, 100]", "(0, 1)".
void format_range(const ParamRange& r, char* out, std::size_t n) noexcept;

// configure() does not check: callers that take parameters from users call this first.
[[nodiscard]] ParamProblem validate_params(const EstimatorParams& params) noexcept;

}  // namespace ahrs::core
