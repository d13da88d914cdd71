#include "ahrs/hal/linux/gpio_data_ready.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>

#include <sys/stat.h>

#ifdef AHRS_HAVE_GPIOD
#include <gpiod.h>
#endif

#include "util.hpp"

namespace ahrs::hal {

// ---- libgpiod v1 behind GpiodApi ----------------------------------------------------------

#ifdef AHRS_HAVE_GPIOD

namespace {

gpiod_chip* sys_chip_open(const char* path) noexcept { return gpiod_chip_open(path); }
void sys_chip_close(gpiod_chip* c) noexcept { gpiod_chip_close(c); }
unsigned sys_num_lines(gpiod_chip* c) noexcept { return gpiod_chip_num_lines(c); }
gpiod_line* sys_get_line(gpiod_chip* c, unsigned offset) noexcept { return gpiod_chip_get_line(c, offset); }
int sys_request(gpiod_line* l, const char* consumer, bool rising, bool active_low) noexcept {
  const int flags = active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0;
  return rising ? gpiod_line_request_rising_edge_events_flags(l, consumer, flags)
                : gpiod_line_request_falling_edge_events_flags(l, consumer, flags);
}
void sys_release(gpiod_line* l) noexcept { gpiod_line_release(l); }
int sys_wait(gpiod_line* l, std::int64_t timeout_ns) noexcept {
  // Clamped to 2^31-1 s (68 years) so that a "forever" timeout fits a 32-bit time_t (armhf).
  constexpr std::int64_t kMaxSeconds = 2'147'483'647;
  if (timeout_ns / 1'000'000'000 > kMaxSeconds) timeout_ns = kMaxSeconds * 1'000'000'000;
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(timeout_ns / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(timeout_ns % 1'000'000'000);
  return gpiod_line_event_wait(l, &ts);
}
int sys_read(gpiod_line* l, std::int64_t* t_ns, unsigned max) noexcept {
  gpiod_line_event events[GpioDataReady::kMaxQueuedEvents];
  if (max > GpioDataReady::kMaxQueuedEvents) max = GpioDataReady::kMaxQueuedEvents;
  const int n = gpiod_line_event_read_multiple(l, events, max);
  for (int i = 0; i < n; ++i) {
    t_ns[i] = static_cast<std::int64_t>(events[i].ts.tv_sec) * 1'000'000'000 +
              static_cast<std::int64_t>(events[i].ts.tv_nsec);
  }
  return n;
}

constexpr GpiodApi kSystemApi{sys_chip_open, sys_chip_close, sys_num_lines, sys_get_line,
                              sys_request,   sys_release,    sys_wait,      sys_read};

}  // namespace

const GpiodApi* system_gpiod_api() noexcept { return &kSystemApi; }

#else

const GpiodApi* system_gpiod_api() noexcept { return nullptr; }

#endif

// ---- GpioDataReady ------------------------------------------------------------------------

GpioDataReady::GpioDataReady(const GpiodApi* api) noexcept : api_(api != nullptr ? api : system_gpiod_api()) {}

GpioDataReady::~GpioDataReady() { close(); }

bool GpioDataReady::chip_path(std::string_view chip, char (&out)[kMaxPathBytes]) noexcept {
  if (chip.empty()) {
    out[0] = '\0';
    return false;
  }
  if (chip.front() == '/') return detail::copy_path(chip, out);
  bool digits = true;
  for (char c : chip) digits = digits && c >= '0' && c <= '9';
  int n = digits ? std::snprintf(out, kMaxPathBytes, "/dev/gpiochip%.*s", static_cast<int>(chip.size()), chip.data())
                 : std::snprintf(out, kMaxPathBytes, "/dev/%.*s", static_cast<int>(chip.size()), chip.data());
  if (n < 0 || static_cast<std::size_t>(n) >= kMaxPathBytes || chip.find('/') != std::string_view::npos) {
    out[0] = '\0';
    return false;
  }
  return true;
}

void GpioDataReady::close() noexcept {
  if (api_ == nullptr) return;
  if (line_ != nullptr) {
    api_->line_release(line_);
    line_ = nullptr;
  }
  if (chip_ != nullptr) {
    api_->chip_close(chip_);
    chip_ = nullptr;
  }
}

Status GpioDataReady::open(const GpioConfig& config) noexcept {
  close();
  error_.clear();
  counters_ = GpioCounters{};
  const bool named = chip_path(config.chip, path_);
  if (api_ == nullptr) {
    if (!named) detail::copy_path("(invalid chip name)", path_);
    return error_.set(Status::Unsupported, "GPIO data-ready on", path_, 0,
                      "built without libgpiod (reconfigure with libgpiod-dev for the target installed)");
  }
  if (!named) {
    return error_.set(Status::InvalidArgument, "GPIO chip", "(name)", 0,
                      "expected a chip name (gpiochip0), a number (0) or a /dev path, up to 127 bytes");
  }
  config_ = config;
  config_.chip = {};  // the caller's string may not outlive us; path_ holds it

  struct stat st {};
  if (::stat(path_, &st) != 0) {
    const int e = errno;
    return error_.set(status_from_errno(e), "GPIO open chip", path_, e);
  }
  if (!S_ISCHR(st.st_mode)) {
    char detail_text[96];
    std::snprintf(detail_text, sizeof detail_text, "is %s, not a gpiochip character device",
                  detail::file_kind(st.st_mode));
    return error_.set(Status::WrongDevice, "GPIO open chip", path_, 0, detail_text);
  }
  errno = 0;
  chip_ = api_->chip_open(path_);
  if (chip_ == nullptr) {
    const int e = errno != 0 ? errno : ENODEV;
    // The path exists and is a character device (checked above), so apart from permissions and
    // resource limits a failure means it is not a GPIO chip (libgpiod 1.6 then reports ENOTTY,
    // ENODEV or ENOENT, depending on what its sysfs check tripped over).
    const Status s = (e == EACCES || e == EPERM)                  ? Status::PermissionDenied
                     : (e == ENOMEM || e == EMFILE || e == ENFILE) ? Status::IoError
                                                                  : Status::WrongDevice;
    return error_.set(s, "GPIO open chip (not a gpiochip?)", path_, e);
  }
  const unsigned lines = api_->chip_num_lines(chip_);
  if (config.line >= lines) {
    close();
    char what[64];
    std::snprintf(what, sizeof what, "GPIO line %u on", config.line);
    char detail_text[64];
    std::snprintf(detail_text, sizeof detail_text, "offset out of range, the chip has %u lines (0..%u)", lines,
                  lines == 0 ? 0U : lines - 1U);
    return error_.set(Status::InvalidArgument, what, path_, 0, detail_text);
  }
  line_ = api_->chip_get_line(chip_, config.line);
  if (line_ == nullptr) {
    const int e = errno;
    close();
    char what[64];
    std::snprintf(what, sizeof what, "GPIO get line %u on", config.line);
    return error_.set(status_from_errno(e), what, path_, e);
  }
  if (api_->request_events(line_, kConsumer, config.edge == Edge::Rising, config.active_low) != 0) {
    const int e = errno;
    line_ = nullptr;  // not requested: nothing to release; the chip owns the line object
    close();
    char what[80];
    std::snprintf(what, sizeof what, "GPIO request %s-edge events on line %u of",
                  config.edge == Edge::Rising ? "rising" : "falling", config.line);
    return error_.set(status_from_errno(e), what, path_, e);
  }
  return Status::Ok;
}

Status GpioDataReady::wait(std::int64_t timeout_ns, DataReadyEvent& ev) noexcept {
  if (api_ == nullptr) {
    return error_.set(Status::Unsupported, "GPIO data-ready on", path_[0] != '\0' ? path_ : "(no chip)", 0,
                      "built without libgpiod");
  }
  if (line_ == nullptr) {
    return error_.set(Status::InvalidArgument, "GPIO wait on", path_[0] != '\0' ? path_ : "(no chip)", 0,
                      "the line is not open");
  }
  if (timeout_ns < 0) return error_.set(Status::InvalidArgument, "GPIO wait on", path_, 0, "negative timeout");
  const int rc = api_->event_wait(line_, timeout_ns);
  if (rc == 0) {
    ++counters_.timeouts;
    return Status::Timeout;
  }
  if (rc < 0) {
    const int e = errno;
    if (e == EINTR) return Status::NoData;  // a signal: nothing yet, not a failure
    return error_.set(status_from_errno(e), "GPIO wait for an edge on", path_, e);
  }
  std::int64_t stamps[kMaxQueuedEvents];
  const int n = api_->event_read(line_, stamps, kMaxQueuedEvents);
  if (n <= 0) {
    const int e = n < 0 ? errno : EIO;
    if (e == EINTR || e == EAGAIN) return Status::NoData;
    return error_.set(status_from_errno(e), "GPIO read line event on", path_, e);
  }
  const int count = n > static_cast<int>(kMaxQueuedEvents) ? static_cast<int>(kMaxQueuedEvents) : n;
  ev.timestamp_ns = stamps[count - 1];
  ev.missed = static_cast<std::uint32_t>(count - 1);
  ev.late = false;
  ++counters_.events;
  counters_.missed_edges += ev.missed;
  return Status::Ok;
}

}  // namespace ahrs::hal
