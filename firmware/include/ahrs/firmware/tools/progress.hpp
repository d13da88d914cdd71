// Progress of a long offline job (ahrs eval, ahrs tune): "[what i/n] item · 12 s elapsed, ~30 s left".
// On a terminal one line that updates in place; piped or redirected, one plain line per step.
// Thread-safe: steps may come from the evaluation's worker threads.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdio>
#include <mutex>
#include <string>

namespace ahrs::firmware::tools {

class Progress {
 public:
  // total = the number of steps, or 0 when only a bound is known (then give `bound`, which is
  // shown as "i/<=bound" and turns the estimate into a range from `lower` more steps to the bound).
  Progress(std::string what, std::size_t total, bool quiet, std::FILE* out = stderr);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void set_bound(std::size_t lower_remaining, std::size_t bound);
  // One step done; `item` says which (a file, a parameter and its cost).
  void step(const std::string& item);
  // Ends an updating line (called by the destructor too).
  void finish();

  // The line for step `done` of `total` after `elapsed_s` (no terminal codes): for the tests.
  [[nodiscard]] static std::string line(const std::string& what, std::size_t done, std::size_t total,
                                        std::size_t lower_remaining, std::size_t bound, double elapsed_s,
                                        const std::string& item);

 private:
  std::string what_;
  std::size_t total_;
  std::size_t done_ = 0;
  std::size_t lower_ = 0;
  std::size_t bound_ = 0;
  bool quiet_;
  bool tty_;
  bool open_line_ = false;
  std::FILE* out_;
  std::chrono::steady_clock::time_point start_;
  std::mutex m_;
};

// "42 s", "3 min 05 s", "1 h 02 min".
[[nodiscard]] std::string duration_text(double seconds);

}  // namespace ahrs::firmware::tools
