// A bit field inside one 8-bit register: shift + width, with put/get helpers.
// Register maps name every field with one of these (or a single-bit constant), so driver and
// simulator code never spell a mask or shift by hand.
#pragma once

#include <cstdint>

namespace ahrs::drivers {

struct Field {
  std::uint8_t shift;
  std::uint8_t width;

  [[nodiscard]] constexpr std::uint8_t mask() const noexcept {
    return static_cast<std::uint8_t>(((1u << width) - 1u) << shift);
  }
  // The register bits for field value `v` (v must fit; callers validate ranges first).
  [[nodiscard]] constexpr std::uint8_t put(std::uint8_t v) const noexcept {
    return static_cast<std::uint8_t>((static_cast<unsigned>(v) << shift) & mask());
  }
  [[nodiscard]] constexpr std::uint8_t get(std::uint8_t reg) const noexcept {
    return static_cast<std::uint8_t>((reg & mask()) >> shift);
  }
  [[nodiscard]] constexpr std::uint8_t max_value() const noexcept {
    return static_cast<std::uint8_t>((1u << width) - 1u);
  }
};

// Single bit n as a mask.
[[nodiscard]] constexpr std::uint8_t bit(unsigned n) noexcept { return static_cast<std::uint8_t>(1u << n); }

}  // namespace ahrs::drivers
