// The loop's latest attitude report and health counters, handed to readers in other threads (the
// web view's server) through a seqlock: the writer (the loop) never blocks, never allocates and
// never waits for a reader; a reader retries while a write is under way and so always gets one whole
// frame, never a mix of two.
//
// The payload lives in relaxed 32-bit atomic words (always lock-free on x86-64, aarch64 and armhf),
// so that the concurrent copy is not a data race in the C++ memory model; the fences order the
// words against the sequence counter (Boehm, "Can seqlocks get along with programming language
// memory models?", 2012).
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "ahrs/core/attitude_report.hpp"

namespace ahrs::firmware::run {

template <class T>
class SeqlockSlot {
  static_assert(std::is_trivially_copyable_v<T>, "the slot copies T word by word");
  static constexpr std::size_t kWords = (sizeof(T) + sizeof(std::uint32_t) - 1) / sizeof(std::uint32_t);
  static_assert(std::atomic<std::uint32_t>::is_always_lock_free, "the writer must never block");

 public:
  // Writer side: one writer only (the loop). Wait-free: two counter stores and kWords word stores.
  void write(const T& value) noexcept {
    std::array<std::uint32_t, kWords> w{};
    std::memcpy(w.data(), &value, sizeof(T));
    const std::uint32_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);  // odd: a write is under way
    std::atomic_thread_fence(std::memory_order_release);
    for (std::size_t i = 0; i < kWords; ++i) words_[i].store(w[i], std::memory_order_relaxed);
    seq_.store(s + 2, std::memory_order_release);  // even: the frame is whole
  }

  // Reader side, any number of threads. True with `out` a whole frame written by write() (and
  // `seq` its sequence number: it grows by 2 per write, 0 = never written); false when no
  // consistent copy was had within `max_tries` attempts (the writer kept writing) or nothing was
  // written yet.
  bool read(T& out, std::uint32_t& seq, int max_tries = 64) const noexcept {
    for (int attempt = 0; attempt < max_tries; ++attempt) {
      const std::uint32_t s1 = seq_.load(std::memory_order_acquire);
      if (s1 == 0) return false;
      if ((s1 & 1u) != 0) continue;
      std::array<std::uint32_t, kWords> w;
      for (std::size_t i = 0; i < kWords; ++i) w[i] = words_[i].load(std::memory_order_relaxed);
      std::atomic_thread_fence(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) != s1) continue;
      std::memcpy(static_cast<void*>(&out), w.data(), sizeof(T));
      seq = s1;
      return true;
    }
    return false;
  }

  // Writes so far (the sequence number / 2; a write under way is not counted).
  [[nodiscard]] std::uint32_t writes() const noexcept { return seq_.load(std::memory_order_acquire) / 2u; }

 private:
  std::atomic<std::uint32_t> seq_{0};
  std::array<std::atomic<std::uint32_t>, kWords> words_{};
};

// One output's counters in the live view (OutputCounters, narrowed to what the page shows).
struct LiveOutput {
  std::uint64_t bytes = 0;            // bytes taken (a socket: summed over its receivers)
  std::uint64_t messages = 0;         // messages encoded
  std::uint64_t dropped = 0;          // bytes not taken
  std::uint32_t clients = 0;          // receivers now
  std::uint32_t clients_dropped = 0;  // slow TCP clients closed
};
inline constexpr std::size_t kLiveOutputs = 8;  // = kMaxOutputs (encoder.hpp)

// One frame of the live view: the attitude report of the latest published sample and the run's
// counters at that sample.
struct LiveFrame {
  core::AttitudeReport report{};
  std::uint64_t samples = 0;          // samples stepped (LoopStats::samples)
  std::uint64_t missed_events = 0;    // data-ready periods / edges reported missed
  std::uint64_t late_events = 0;      // data-ready events delivered late
  std::uint64_t gaps = 0;             // timestamp gaps > 1.5 periods
  std::uint64_t read_failures = 0;    // driver reads that failed
  std::uint64_t mag_used = 0;         // steps whose fresh magnetometer sample the estimator used
  std::uint64_t mag_rejected = 0;     //   ... that it rejected (unusable or disturbed)
  std::uint64_t outputs = 0;          // telemetry slots
  std::uint64_t bytes_dropped = 0;    // telemetry bytes the serial device did not take
  std::int64_t span_ns = 0;           // sample time from the first sample to this one
  std::uint32_t bus_errors = 0;       // drivers::HealthCounters
  std::uint32_t drdy_missed_driver = 0;
  std::uint32_t resets = 0;
  std::uint32_t mag_overflows = 0;
  // The online magnetometer fit (--learn-calibration): mag_learn = 0 off, else 1 + core::MagLearnState;
  // its last fit's coverage [0..1], residual, field norm, dip, and the applied fit's age (-1: not this run).
  std::uint32_t mag_learn = 0;
  float mag_learn_coverage = 0.0f, mag_learn_residual_uT = 0.0f, mag_learn_field_uT = 0.0f,
        mag_learn_dip_deg = 0.0f;
  float mag_learn_age_s = -1.0f;
  std::uint32_t n_outputs = 0;  // per_output[0 .. n_outputs) in the order of --output / [[output]]
  std::array<LiveOutput, kLiveOutputs> per_output{};
};

using ReportSlot = SeqlockSlot<LiveFrame>;

}  // namespace ahrs::firmware::run
