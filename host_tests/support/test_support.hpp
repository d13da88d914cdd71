// Helpers shared by the host test suites.
#pragma once

#include <cstddef>
#include <string>

namespace ahrs::test {

// Counts every operator new / malloc made by this process while a HeapGuard is alive
// (the counting operator new lives in test_support.cpp and replaces the global one).
std::size_t allocation_count() noexcept;

class HeapGuard {
 public:
  HeapGuard() noexcept : start_(allocation_count()) {}
  [[nodiscard]] std::size_t allocations() const noexcept { return allocation_count() - start_; }

 private:
  std::size_t start_;
};

// Folder of the BROAD replay files: $AHRS_BROAD_DIR, else <source>/../shared/data/broad.
std::string broad_dir();
// Path of one BROAD file by its prefix ("02" -> ".../02_undisturbed_slow_rotation_B.csv.gz"),
// or "" when it is not there.
std::string broad_file(const std::string& prefix);
// The project's source folder ($AHRS_SOURCE_DIR).
std::string source_dir();

}  // namespace ahrs::test
