// Parameter descriptor tables: one table per parameter block (EkfParams, CompensatorParams,
// GyroBiasParams next to AttitudeEstimator, RobustParams next to RobustEstimator). Each line names a
// parameter's key (the params file's and the run config's), its member, unit, accepted range and
// help text; its default is the member's initialiser (read through the member pointer, so the table
// holds no second copy). Validation (estimator_params.hpp), the params files and the run config
// (firmware/io, firmware/run), `ahrs tune`'s search names and `ahrs params` (the docs table) all
// read these tables.
//
// Adding a parameter: the member (with its default) in its block, one line in the block's table,
// and the code that uses it.
//
// constexpr data only: no allocation, no OS.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

namespace ahrs::core {

using Vec3f = std::array<float, 3>;

// The accepted range of a number: lo < or <= v, v < or <= hi (open ends as flagged).
struct ParamRange {
  double lo;
  double hi;
  bool lo_open;
  bool hi_open = false;
};
// v inside r (false for NaN and inf).
constexpr bool in_range(double v, const ParamRange& r) noexcept {
  return (r.lo_open ? v > r.lo : v >= r.lo) && (r.hi_open ? v < r.hi : v <= r.hi);
}
// Numbers that have no natural upper end are kept below this (a typo such as 1e30 is an error).
inline constexpr double kParamHuge = 1e9;
inline constexpr ParamRange kPositive{0.0, kParamHuge, true};      // (0, 1e9]
inline constexpr ParamRange kNonNegative{0.0, kParamHuge, false};  // [0, 1e9]

enum class ParamType : std::uint8_t {
  Number,  // float
  Vec3,    // float[3] (roll, pitch, yaw or x, y, z), each inside the range
  Flag,    // bool
  Choice,  // an enum, by name
};

// One name of a Choice parameter and its enum value.
struct ParamChoice {
  const char* name;
  std::uint8_t value;
};

template <class Block>
struct ParamField {
  const char* key;  // the name in a params file's section (and, with the section's prefix, the run config)
  ParamType type;
  float Block::*num = nullptr;                                  // Number
  Vec3f Block::*vec = nullptr;                                  // Vec3
  bool Block::*flag = nullptr;                                  // Flag
  std::uint8_t (*get_choice)(const Block&) noexcept = nullptr;  // Choice: the enum's value
  void (*set_choice)(Block&, std::uint8_t) noexcept = nullptr;  // Choice: set it
  std::span<const ParamChoice> choices{};                       // Choice: the names
  const char* unit = "-";
  ParamRange range{0.0, 0.0, false};  // Number and Vec3
  const char* help = "";
  // Searched by `ahrs tune` (--ekf: the EKF's table, --robust: the robust one): the position in the
  // search order (1 = first; the coordinate search's result depends on it), 0 = not searched.
  std::uint8_t tune = 0;
};

template <class Block>
constexpr ParamField<Block> param_number(const char* key, float Block::*m, const char* unit,
                                         const ParamRange& r, const char* help,
                                         std::uint8_t tune = 0) noexcept {
  ParamField<Block> f{key, ParamType::Number};
  f.num = m;
  f.unit = unit;
  f.range = r;
  f.help = help;
  f.tune = tune;
  return f;
}
template <class Block>
constexpr ParamField<Block> param_vec3(const char* key, Vec3f Block::*m, const char* unit,
                                       const ParamRange& r, const char* help) noexcept {
  ParamField<Block> f{key, ParamType::Vec3};
  f.vec = m;
  f.unit = unit;
  f.range = r;
  f.help = help;
  return f;
}
template <class Block>
constexpr ParamField<Block> param_flag(const char* key, bool Block::*m, const char* help) noexcept {
  ParamField<Block> f{key, ParamType::Flag};
  f.flag = m;
  f.help = help;
  return f;
}

namespace detail {
template <class M>
struct MemberOf;
template <class B, class E>
struct MemberOf<E B::*> {
  using Block = B;
  using Type = E;
};
}  // namespace detail

// A Choice parameter of enum member M, with its names: param_choice<&EkfParams::frame>(...).
template <auto M>
constexpr auto param_choice(const char* key, std::span<const ParamChoice> choices,
                            const char* help) noexcept {
  using B = typename detail::MemberOf<decltype(M)>::Block;
  using E = typename detail::MemberOf<decltype(M)>::Type;
  ParamField<B> f{key, ParamType::Choice};
  f.get_choice = [](const B& b) noexcept { return static_cast<std::uint8_t>(b.*M); };
  f.set_choice = [](B& b, std::uint8_t v) noexcept { b.*M = static_cast<E>(v); };
  f.choices = choices;
  f.help = help;
  return f;
}

// The number of fields `ahrs tune` searches (tune > 0), and the one at search position j (0-based).
template <class B>
constexpr std::size_t tune_count(std::span<const ParamField<B>> t) noexcept {
  std::size_t n = 0;
  for (const ParamField<B>& f : t) n += f.tune > 0 ? 1 : 0;
  return n;
}
template <class B>
constexpr const ParamField<B>* tune_field(std::span<const ParamField<B>> t, std::size_t j) noexcept {
  for (const ParamField<B>& f : t)
    if (f.tune == j + 1) return &f;
  return nullptr;
}
// Positions 1..n each once, on Number fields only (static_assert next to each table).
template <class B>
constexpr bool tune_order_valid(std::span<const ParamField<B>> t) noexcept {
  const std::size_t n = tune_count(t);
  for (std::size_t j = 0; j < n; ++j) {
    std::size_t hits = 0;
    for (const ParamField<B>& f : t) hits += f.tune == j + 1 && f.type == ParamType::Number ? 1 : 0;
    if (hits != 1) return false;
  }
  return true;
}

// A block's table with the names it goes by: the params file's [section] and the run config's
// [estimator] key prefix (the EKF's own keys have none: `sigma_g_rads`, `gyro_bias_window_s`,
// `robust_tau_acc_s`).
template <class Block>
struct ParamSection {
  const char* section;        // "ekf", "compensator", "gyro_bias", "robust"
  const char* config_prefix;  // "", "", "gyro_bias_", "robust_"
  std::span<const ParamField<Block>> fields;
  const char* estimators;  // which --estimator reads it (for the docs): "ekf, ekf+comp", ...
};

}  // namespace ahrs::core
