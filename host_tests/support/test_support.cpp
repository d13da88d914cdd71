#include "test_support.hpp"

#include <dirent.h>

#include <atomic>
#include <cstdlib>
#include <new>

namespace {
std::atomic<std::size_t> g_allocations{0};
}

void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return std::malloc(n == 0 ? 1 : n);
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return std::malloc(n == 0 ? 1 : n);
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace ahrs::test {

std::size_t allocation_count() noexcept { return g_allocations.load(std::memory_order_relaxed); }

std::string source_dir() {
  const char* s = std::getenv("AHRS_SOURCE_DIR");
  return (s && *s) ? s : AHRS_SOURCE_DIR_DEFAULT;
}

std::string broad_dir() {
  const char* d = std::getenv("AHRS_BROAD_DIR");
  if (d && *d) return d;
  return source_dir() + "/../shared/data/broad";
}

std::string broad_file(const std::string& prefix) {
  const std::string dir = broad_dir();
  DIR* dp = opendir(dir.c_str());
  if (!dp) return {};
  std::string found;
  while (dirent* e = readdir(dp)) {
    const std::string name = e->d_name;
    if (name.rfind(prefix + "_", 0) == 0 && name.size() > 7 &&
        name.compare(name.size() - 7, 7, ".csv.gz") == 0) {
      found = dir + "/" + name;
      break;
    }
  }
  closedir(dp);
  return found;
}

}  // namespace ahrs::test
