// MessageOut sinks for the encoder tests: one that keeps every message, one that counts bytes.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "ahrs/firmware/run/encoder.hpp"

namespace ahrs::test {

// Keeps every message (as a string) and counts the suppressed ones.
class Collect final : public firmware::run::MessageOut {
 public:
  void message(std::span<const std::uint8_t> b) noexcept override { msgs.emplace_back(b.begin(), b.end()); }
  void suppressed() noexcept override { ++suppressed_n; }
  std::vector<std::string> msgs;
  int suppressed_n = 0;
};

// Counts the bytes of every message (keeps nothing: no heap per message).
class CountBytes final : public firmware::run::MessageOut {
 public:
  void message(std::span<const std::uint8_t> b) noexcept override { bytes += b.size(); }
  std::size_t bytes = 0;
};

}  // namespace ahrs::test
