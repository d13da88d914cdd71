// Validation from the parameter tables. See estimator_params.hpp.
#include "ahrs/core/estimator_params.hpp"

#include <algorithm>
#include <cstdio>
#include <cstring>

namespace ahrs::core {

void ParamProblem::set(std::string_view s) noexcept {
  size_ = std::min(s.size(), text_.size());
  std::memcpy(text_.data(), s.data(), size_);
}

void format_range(const ParamRange& r, char* out, std::size_t n) noexcept {
  std::snprintf(out, n, "%s%g, %g%s", r.lo_open ? "(" : "[", r.lo, r.hi, r.hi_open ? ")" : "]");
}

void ParamProblem::set_out_of_range(const char* section, const char* key, const ParamRange& r,
                                    const char* unit, bool each) noexcept {
  char range[64];
  format_range(r, range, sizeof range);
  const int n = std::snprintf(text_.data(), text_.size(), "%s.%s must be in %s%s [%s]", section, key, range,
                              each ? " each" : "", unit);
  size_ = n < 0 ? 0 : std::min(static_cast<std::size_t>(n), text_.size() - 1);
}

void ParamProblem::set_not_a_choice(const char* section, const char* key) noexcept {
  const int n = std::snprintf(text_.data(), text_.size(), "%s.%s is not one of its names", section, key);
  size_ = n < 0 ? 0 : std::min(static_cast<std::size_t>(n), text_.size() - 1);
}

namespace {

bool in(float v, const ParamRange& r) noexcept { return in_range(static_cast<double>(v), r); }

// The first field of the block outside its table's range (or an unknown choice): false and out set.
template <class B>
bool check_section(const ParamSection<B>& s, const B& b, ParamProblem& out) noexcept {
  for (const ParamField<B>& f : s.fields) {
    switch (f.type) {
      case ParamType::Number:
        if (!in(b.*f.num, f.range)) {
          out.set_out_of_range(s.section, f.key, f.range, f.unit, false);
          return false;
        }
        break;
      case ParamType::Vec3: {
        const Vec3f& v = b.*f.vec;
        if (!in(v[0], f.range) || !in(v[1], f.range) || !in(v[2], f.range)) {
          out.set_out_of_range(s.section, f.key, f.range, f.unit, true);
          return false;
        }
        break;
      }
      case ParamType::Choice: {
        const std::uint8_t v = f.get_choice(b);
        if (std::none_of(f.choices.begin(), f.choices.end(),
                         [v](const ParamChoice& c) { return c.value == v; })) {
          out.set_not_a_choice(s.section, f.key);
          return false;
        }
        break;
      }
      case ParamType::Flag:
        break;
    }
  }
  return true;
}

}  // namespace

ParamProblem validate_params(const EstimatorParams& p) noexcept {
  ParamProblem out;
  bool ok = true;
  for_each_param_section(p, [&](const auto& section, const auto& block) {
    if (ok) ok = check_section(section, block, out);
  });
  if (ok) out.set(robust_param_rules(p.robust));
  return out;
}

}  // namespace ahrs::core
