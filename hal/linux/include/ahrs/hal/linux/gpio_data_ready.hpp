// DataReady from a GPIO line event (libgpiod v1), e.g. the MPU-9250 INT pin.
//
// libgpiod is used only with AHRS_HAVE_GPIOD (CMake detects the target's libgpiod); otherwise
// open() returns Unsupported with "built without libgpiod" and kAvailable is false.
//
//  * chip: a name ("gpiochip0" -> /dev/gpiochip0), a number ("0" -> /dev/gpiochip0) or a path
//    ("/dev/gpiochip4"); line: the offset on that chip; edge: Rising or Falling; active_low
//    inverts the line (the edge then refers to the logical, inverted value); consumer "ahrs".
//  * wait(timeout_ns, ev): gpiod_line_event_wait(); Timeout when no edge arrived (not an
//    error); NoData when a signal interrupted the wait (EINTR); otherwise the queued events are
//    read (gpiod_line_event_read_multiple) and the newest is delivered: ev.timestamp_ns is its
//    kernel timestamp (CLOCK_MONOTONIC on Linux >= 5.7; older kernels used CLOCK_REALTIME),
//    ev.missed = number of older edges found queued behind it (edges the loop fell behind on).
//    Edges lost inside the kernel cannot be seen here: compare timestamps to the expected
//    period (the caller's job). ev.late is always false.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "ahrs/hal/data_ready.hpp"
#include "ahrs/hal/status.hpp"

struct gpiod_chip;
struct gpiod_line;

namespace ahrs::hal {

enum class Edge : std::uint8_t { Rising, Falling };

// The libgpiod v1 calls GpioDataReady makes, as function pointers: system_gpiod_api() wraps
// libgpiod; host tests pass a fake to drive open() and wait() without a GPIO chip.
struct GpiodApi {
  gpiod_chip* (*chip_open)(const char* path) noexcept;  // null + errno on failure
  void (*chip_close)(gpiod_chip* chip) noexcept;
  unsigned (*chip_num_lines)(gpiod_chip* chip) noexcept;
  gpiod_line* (*chip_get_line)(gpiod_chip* chip, unsigned offset) noexcept;  // null + errno
  // Requests edge events on the line: 0, or -1 + errno.
  int (*request_events)(gpiod_line* line, const char* consumer, bool rising, bool active_low) noexcept;
  void (*line_release)(gpiod_line* line) noexcept;
  // 1 when an event is queued, 0 on timeout, -1 + errno.
  int (*event_wait)(gpiod_line* line, std::int64_t timeout_ns) noexcept;
  // Reads up to `max` queued events' kernel timestamps [ns], oldest first: count, or -1 + errno.
  int (*event_read)(gpiod_line* line, std::int64_t* timestamps_ns, unsigned max) noexcept;
};

// The libgpiod implementation; null when built without libgpiod.
[[nodiscard]] const GpiodApi* system_gpiod_api() noexcept;

struct GpioConfig {
  std::string_view chip = "gpiochip0";  // name, number or /dev path
  unsigned line = 0;                    // line offset on the chip
  Edge edge = Edge::Rising;
  bool active_low = false;
};

struct GpioCounters {
  std::uint64_t events = 0;       // Ok returns of wait()
  std::uint64_t missed_edges = 0; // sum of DataReadyEvent::missed
  std::uint64_t timeouts = 0;
};

class GpioDataReady final : public DataReady {
 public:
  static constexpr bool kAvailable =
#ifdef AHRS_HAVE_GPIOD
      true;
#else
      false;
#endif
  static constexpr const char* kConsumer = "ahrs";
  static constexpr unsigned kMaxQueuedEvents = 16;  // read per wait(); more stay queued
  static constexpr std::size_t kMaxPathBytes = 128;

  // api = null: libgpiod (open() returns Unsupported when built without it).
  explicit GpioDataReady(const GpiodApi* api = nullptr) noexcept;
  ~GpioDataReady() override;
  GpioDataReady(const GpioDataReady&) = delete;
  GpioDataReady& operator=(const GpioDataReady&) = delete;

  [[nodiscard]] Status open(const GpioConfig& config) noexcept;
  void close() noexcept;
  [[nodiscard]] bool is_open() const noexcept { return line_ != nullptr; }

  [[nodiscard]] Status wait(std::int64_t timeout_ns, DataReadyEvent& ev) noexcept override;
  [[nodiscard]] const ErrorInfo& last_error() const noexcept override { return error_; }
  [[nodiscard]] const GpioCounters& counters() const noexcept { return counters_; }
  [[nodiscard]] std::string_view path() const noexcept { return path_; }

  // The /dev path a chip name, number or path stands for; false when it does not fit.
  [[nodiscard]] static bool chip_path(std::string_view chip, char (&out)[kMaxPathBytes]) noexcept;

 private:
  const GpiodApi* api_;
  gpiod_chip* chip_ = nullptr;
  gpiod_line* line_ = nullptr;
  GpioConfig config_{};
  char path_[kMaxPathBytes] = {};
  GpioCounters counters_{};
  ErrorInfo error_{};
};

}  // namespace ahrs::hal
