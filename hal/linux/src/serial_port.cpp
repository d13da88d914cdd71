#include "ahrs/hal/linux/serial_port.hpp"

#include <cerrno>
#include <cstdio>

#include <fcntl.h>
#include <poll.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include "util.hpp"

namespace ahrs::hal {

namespace {

struct BaudEntry {
  std::uint32_t baud;
  speed_t code;
};

constexpr BaudEntry kBauds[] = {
    {1200, B1200},       {2400, B2400},       {4800, B4800},       {9600, B9600},       {19200, B19200},
    {38400, B38400},     {57600, B57600},     {115200, B115200},   {230400, B230400},   {460800, B460800},
    {500000, B500000},   {576000, B576000},   {921600, B921600},   {1000000, B1000000}, {1152000, B1152000},
    {1500000, B1500000}, {2000000, B2000000}, {2500000, B2500000}, {3000000, B3000000}, {3500000, B3500000},
    {4000000, B4000000},
};

constexpr std::string_view kBaudList =
    "1200 2400 4800 9600 19200 38400 57600 115200 230400 460800 500000 576000 921600 1000000 1152000 "
    "1500000 2000000 2500000 3000000 3500000 4000000";

bool baud_code(std::uint32_t baud, speed_t& code) noexcept {
  for (const BaudEntry& b : kBauds) {
    if (b.baud == baud) {
      code = b.code;
      return true;
    }
  }
  return false;
}

bool is_disconnect_errno(int e) noexcept { return e == EIO || e == EPIPE || e == ENXIO || e == ENODEV; }

}  // namespace

bool SerialPort::baud_supported(std::uint32_t baud) noexcept {
  speed_t c;
  return baud_code(baud, c);
}

std::string_view SerialPort::supported_bauds() noexcept { return kBaudList; }

SerialPort::~SerialPort() { close(); }

void SerialPort::close() noexcept { detail::close_fd(fd_); }

Status SerialPort::open(std::string_view path, std::uint32_t baud) noexcept {
  close();
  error_.clear();
  if (!detail::copy_path(path, path_)) return detail::bad_path(error_, "serial open", path, kMaxPathBytes);
  speed_t code;
  if (!baud_code(baud, code)) {
    char what[48];
    std::snprintf(what, sizeof what, "serial baud %u for", static_cast<unsigned>(baud));
    return error_.set(Status::InvalidArgument, what, path_, 0,
                      "not a supported rate (1200..4000000: 9600 57600 115200 230400 460800 921600 ...)");
  }
  baud_ = baud;
  return open_current();
}

Status SerialPort::open_current() noexcept {
  close();
  int fd = detail::open_retry(path_, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int e = errno;
    return error_.set(status_from_errno(e), "serial open", path_, e);
  }
  termios t{};
  if (::tcgetattr(fd, &t) != 0) {
    const int e = errno;
    struct stat st {};
    const bool have_stat = ::fstat(fd, &st) == 0;
    detail::close_fd(fd);
    if (e == ENOTTY || e == EINVAL) {
      char detail_text[96];
      std::snprintf(detail_text, sizeof detail_text, "is %s, not a tty (tcgetattr: errno %d)",
                    have_stat ? detail::file_kind(st.st_mode) : "not a tty", e);
      error_.set(Status::WrongDevice, "serial open", path_, 0, detail_text);
      error_.errno_value = e;  // kept for callers (open_sink falls back to a file sink on ENOTTY)
      return Status::WrongDevice;
    }
    return error_.set(status_from_errno(e), "serial tcgetattr", path_, e);
  }
  speed_t code = B115200;
  (void)baud_code(baud_, code);
  ::cfmakeraw(&t);
  t.c_cflag &= ~static_cast<tcflag_t>(CSIZE | PARENB | CSTOPB | CRTSCTS);
  t.c_cflag |= static_cast<tcflag_t>(CS8 | CLOCAL | CREAD);
  t.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  t.c_cc[VMIN] = 0;
  t.c_cc[VTIME] = 0;
  if (::cfsetispeed(&t, code) != 0 || ::cfsetospeed(&t, code) != 0 || ::tcsetattr(fd, TCSANOW, &t) != 0) {
    const int e = errno;
    detail::close_fd(fd);
    return error_.set(status_from_errno(e), "serial tcsetattr (raw 8N1)", path_, e);
  }
  termios back{};
  if (::tcgetattr(fd, &back) != 0) {
    const int e = errno;
    detail::close_fd(fd);
    return error_.set(status_from_errno(e), "serial tcgetattr (read back)", path_, e);
  }
  const tcflag_t cmask = CSIZE | PARENB | CSTOPB | CRTSCTS | CLOCAL | CREAD;
  if ((back.c_cflag & cmask) != (t.c_cflag & cmask) || (back.c_iflag & (IXON | IXOFF | IXANY)) != 0 ||
      (back.c_lflag & (ICANON | ECHO | ISIG)) != 0 || (back.c_oflag & OPOST) != 0 ||
      ::cfgetospeed(&back) != code) {
    detail::close_fd(fd);
    char detail_text[96];
    std::snprintf(detail_text, sizeof detail_text,
                  "the driver did not keep raw 8N1 at %u baud (read back differs)",
                  static_cast<unsigned>(baud_));
    return error_.set(Status::WrongDevice, "serial open", path_, 0, detail_text);
  }
  fd_ = fd;
  return Status::Ok;
}

WriteResult SerialPort::disconnected(std::size_t written, int e, const char* why) noexcept {
  ++counters_.disconnects;
  counters_.bytes_written += written;
  close();
  if (e != 0) {
    error_.set(Status::Disconnected, "serial write", path_, e);
  } else {
    error_.set(Status::Disconnected, "serial write", path_, 0, why);
  }
  return {Status::Disconnected, written};
}

WriteResult SerialPort::write(std::span<const std::uint8_t> bytes) noexcept {
  if (fd_ < 0) {
    if (error_.status != Status::Disconnected) {
      error_.set(Status::Disconnected, "serial write", path_[0] != '\0' ? path_ : "(no device)", 0,
                 "the port is closed (call reopen())");
    }
    return {Status::Disconnected, 0};
  }
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + done, bytes.size() - done);
    if (n > 0) {
      done += static_cast<std::size_t>(n);
      continue;
    }
    const int e = n < 0 ? errno : EAGAIN;
    if (e == EINTR) continue;
    if (is_disconnect_errno(e)) return disconnected(done, e, nullptr);
    if (e == EAGAIN) break;
    counters_.bytes_written += done;
    return {error_.set(status_from_errno(e), "serial write", path_, e), done};
  }
  if (done < bytes.size()) {
    // Queue full, or the peer is gone: only a hangup tells them apart.
    pollfd p{fd_, POLLOUT, 0};
    if (::poll(&p, 1, 0) > 0 && (p.revents & (POLLHUP | POLLERR | POLLNVAL)) != 0) {
      return disconnected(done, 0, "hangup (POLLHUP): the device or the pty peer went away");
    }
    ++counters_.short_writes;
    counters_.bytes_written += done;
    return {Status::ShortWrite, done};
  }
  counters_.bytes_written += done;
  return {Status::Ok, done};
}

ReadResult SerialPort::read(std::span<std::uint8_t> into) noexcept {
  if (fd_ < 0) return {Status::Disconnected, 0};
  if (into.empty()) return {};
  for (;;) {
    const ssize_t n = ::read(fd_, into.data(), into.size());
    if (n > 0) {
      counters_.bytes_read += static_cast<std::uint64_t>(n);
      return {Status::Ok, static_cast<std::size_t>(n)};
    }
    const int e = n < 0 ? errno : 0;
    if (e == EINTR) continue;
    if (e == EAGAIN) return {};
    if (n == 0 || is_disconnect_errno(e)) {
      // A tty in raw mode with VMIN = 0 reads 0 when empty; only a hangup tells it from "nothing".
      pollfd p{fd_, POLLIN, 0};
      const bool hup = n < 0 || (::poll(&p, 1, 0) > 0 && (p.revents & (POLLHUP | POLLERR | POLLNVAL)) != 0);
      if (!hup) return {};
      ++counters_.disconnects;
      close();
      if (e != 0) {
        error_.set(Status::Disconnected, "serial read", path_, e);
      } else {
        error_.set(Status::Disconnected, "serial read", path_, 0,
                   "hangup (POLLHUP): the device or the pty peer went away");
      }
      return {Status::Disconnected, 0};
    }
    return {error_.set(status_from_errno(e), "serial read", path_, e), 0};
  }
}

Status SerialPort::reopen() noexcept {
  if (path_[0] == '\0') {
    return error_.set(Status::InvalidArgument, "serial reopen", "(no device)", 0, "open() was never called");
  }
  const Status s = open_current();
  if (s == Status::Ok) ++counters_.reopens;
  return s;
}

}  // namespace ahrs::hal
