// libFuzzer's entry point for one target (AHRS_FUZZ_ENTRY, set by CMakeLists.txt).
#include <cstddef>
#include <cstdint>

#include "targets.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return ahrs::fuzz::AHRS_FUZZ_ENTRY(data, size);
}
