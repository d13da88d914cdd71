#include "ahrs/hal/linux/file_sinks.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>

#include <fcntl.h>
#include <poll.h>
#include <sys/stat.h>
#include <unistd.h>

#include "util.hpp"

namespace ahrs::hal {

namespace {

// poll() for POLLOUT for at most timeout_ns (rounded up to ms). A signal ends it early (Timeout).
Status wait_fd_writable(int fd, std::int64_t timeout_ns, ErrorInfo& error, const char* what,
                        const char* name) noexcept {
  if (timeout_ns < 0) timeout_ns = 0;
  const std::int64_t ms = (timeout_ns + 999'999) / 1'000'000;
  pollfd p{fd, POLLOUT, 0};
  const int pr = ::poll(&p, 1, ms > 60'000 ? 60'000 : static_cast<int>(ms));
  if (pr > 0) return Status::Ok;  // writable, or hung up / failed: the next write() says which
  if (pr == 0) return Status::Timeout;
  const int e = errno;
  if (e == EINTR) return Status::Timeout;
  return error.set(status_from_errno(e), what, name, e);
}

}  // namespace

// ---- StdoutSink ---------------------------------------------------------------------------

WriteResult StdoutSink::write(std::span<const std::uint8_t> bytes) noexcept {
  char name[24];
  std::snprintf(name, sizeof name, "(fd %d)", fd_);
  if (disconnected_) return {Status::Disconnected, 0};
  std::size_t done = 0;
  while (done < bytes.size()) {
    pollfd p{fd_, POLLOUT, 0};
    const int pr = ::poll(&p, 1, 0);
    if (pr < 0) {
      const int e = errno;
      if (e == EINTR) continue;
      return {error_.set(status_from_errno(e), "stdout poll", name, e), done};
    }
    if (pr > 0 && (p.revents & POLLNVAL) != 0) {
      disconnected_ = true;
      return {error_.set(Status::Disconnected, "stdout write", name, EBADF), done};
    }
    if (pr > 0 && (p.revents & (POLLHUP | POLLERR)) != 0) {
      disconnected_ = true;
      return {error_.set(Status::Disconnected, "stdout write", name, 0, "hangup: the reader went away"), done};
    }
    if (pr == 0 || (p.revents & POLLOUT) == 0) return {Status::ShortWrite, done};
    std::size_t chunk = bytes.size() - done;
    if (chunk > kChunkBytes) chunk = kChunkBytes;
    const ssize_t n = ::write(fd_, bytes.data() + done, chunk);
    if (n > 0) {
      done += static_cast<std::size_t>(n);
      continue;
    }
    const int e = n < 0 ? errno : EAGAIN;
    if (e == EINTR) continue;
    if (e == EAGAIN) return {Status::ShortWrite, done};
    if (e == EPIPE || e == EIO || e == EBADF || e == ENXIO) {
      disconnected_ = true;
      return {error_.set(Status::Disconnected, "stdout write", name, e), done};
    }
    return {error_.set(status_from_errno(e), "stdout write", name, e), done};
  }
  return {Status::Ok, done};
}

Status StdoutSink::wait_writable(std::int64_t timeout_ns) noexcept {
  char name[24];
  std::snprintf(name, sizeof name, "(fd %d)", fd_);
  if (disconnected_) return Status::Disconnected;
  return wait_fd_writable(fd_, timeout_ns, error_, "stdout poll", name);
}

Status StdoutSink::reopen() noexcept {
  char name[24];
  std::snprintf(name, sizeof name, "(fd %d)", fd_);
  if (::fcntl(fd_, F_GETFD) < 0) {
    const int e = errno;
    disconnected_ = true;
    return error_.set(Status::Disconnected, "stdout reopen", name, e);
  }
  pollfd p{fd_, POLLOUT, 0};
  if (::poll(&p, 1, 0) > 0 && (p.revents & (POLLHUP | POLLERR | POLLNVAL)) != 0) {
    disconnected_ = true;
    return error_.set(Status::Disconnected, "stdout reopen", name, 0, "hangup: the reader went away");
  }
  disconnected_ = false;
  error_.clear();
  return Status::Ok;
}

// ---- FileSink -----------------------------------------------------------------------------

FileSink::~FileSink() { (void)close(); }

Status FileSink::close() noexcept {
  Status s = Status::Ok;
  if (fd_ >= 0) {
    s = flush();
    detail::close_fd(fd_);
  }
  return s;
}

Status FileSink::open(std::string_view path, FileMode mode, bool buffered) noexcept {
  (void)close();
  used_ = 0;
  error_.clear();
  buffered_ = buffered;
  fifo_ = false;
  if (!detail::copy_path(path, path_)) return detail::bad_path(error_, "file open", path, kMaxPathBytes);
  return open_flags(mode == FileMode::Append ? O_APPEND : O_TRUNC);
}

Status FileSink::open_flags(int extra) noexcept {
  // O_NONBLOCK: a FIFO without a reader fails at once (ENXIO) instead of blocking in open().
  int fd = detail::open_retry(path_, O_WRONLY | O_CREAT | O_CLOEXEC | O_NOCTTY | O_NONBLOCK | extra, 0644);
  if (fd < 0) {
    const int e = errno;
    struct stat pst {};
    if (e == ENXIO && ::stat(path_, &pst) == 0 && S_ISFIFO(pst.st_mode)) {
      fifo_ = true;
      error_.set(Status::Disconnected, "file open", path_, 0, "a FIFO that no program reads yet (ENXIO)");
      error_.errno_value = e;
      return Status::Disconnected;
    }
    return error_.set(status_from_errno(e), "file open", path_, e);
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int e = errno;
    detail::close_fd(fd);
    return error_.set(status_from_errno(e), "file fstat", path_, e);
  }
  const bool chr_not_tty = S_ISCHR(st.st_mode) && ::isatty(fd) == 0;
  fifo_ = S_ISFIFO(st.st_mode);
  if (!S_ISREG(st.st_mode) && !chr_not_tty && !fifo_) {
    detail::close_fd(fd);
    char detail_text[96];
    std::snprintf(detail_text, sizeof detail_text, "is %s, not a regular file%s", detail::file_kind(st.st_mode),
                  S_ISCHR(st.st_mode) ? " (a tty: use the serial sink)" : "");
    return error_.set(Status::WrongDevice, "file open", path_, 0, detail_text);
  }
  // A FIFO is written through (a reader sees each message at once); a full pipe is a ShortWrite.
  if (fifo_) buffered_ = false;
  fd_ = fd;
  return Status::Ok;
}

Status FileSink::write_out(const std::uint8_t* data, std::size_t n, std::size_t& done) noexcept {
  done = 0;
  while (done < n) {
    const ssize_t w = ::write(fd_, data + done, n - done);
    if (w > 0) {
      done += static_cast<std::size_t>(w);
      continue;
    }
    const int e = w < 0 ? errno : ENOSPC;
    if (e == EINTR) continue;
    if (e == EAGAIN) return Status::ShortWrite;  // a full FIFO: not a failure
    const Status st = e == EPIPE                               ? Status::Disconnected
                      : status_from_errno(e) == Status::NoData ? Status::IoError
                                                               : status_from_errno(e);
    return error_.set(st, "file write", path_, e);
  }
  return Status::Ok;
}

Status FileSink::flush() noexcept {
  if (fd_ < 0) {
    if (used_ == 0) return Status::Ok;
    return error_.set(Status::IoError, "file flush", path_, 0, "the file is closed with bytes still buffered");
  }
  if (used_ == 0) return Status::Ok;
  std::size_t done = 0;
  const Status s = write_out(buffer_, used_, done);
  if (done > 0) {
    std::memmove(buffer_, buffer_ + done, used_ - done);
    used_ -= done;
  }
  return s;  // ShortWrite: a full FIFO, the rest stays buffered
}

Status FileSink::wait_writable(std::int64_t timeout_ns) noexcept {
  if (fd_ < 0) return Status::Disconnected;
  return wait_fd_writable(fd_, timeout_ns, error_, "file poll", path_);
}

WriteResult FileSink::write(std::span<const std::uint8_t> bytes) noexcept {
  if (fd_ < 0) {
    return {error_.set(Status::IoError, "file write", path_[0] != '\0' ? path_ : "(no file)", 0,
                       "the file is not open"),
            0};
  }
  if (!buffered_) {
    // Earlier failures may have left bytes buffered; they go first, in order.
    if (used_ > 0) {
      const Status fs = flush();
      if (fs != Status::Ok) return {fs, 0};
    }
    std::size_t done = 0;
    const Status s = write_out(bytes.data(), bytes.size(), done);
    if (s == Status::Ok) return {Status::Ok, done};
    // Keep what the kernel refused, as far as the buffer holds it; report exactly what was taken.
    std::size_t keep = bytes.size() - done;
    if (keep > kBufferBytes) keep = kBufferBytes;
    std::memcpy(buffer_, bytes.data() + done, keep);
    used_ = keep;
    return {s, done + keep};  // ShortWrite (a full FIFO) or the failure
  }
  std::size_t taken = 0;
  while (taken < bytes.size()) {
    if (used_ == kBufferBytes) {
      const Status fs = flush();
      if (used_ == kBufferBytes) return {fs == Status::Ok ? Status::IoError : fs, taken};
    }
    std::size_t n = bytes.size() - taken;
    if (n > kBufferBytes - used_) n = kBufferBytes - used_;
    std::memcpy(buffer_ + used_, bytes.data() + taken, n);
    used_ += n;
    taken += n;
  }
  return {Status::Ok, taken};
}

Status FileSink::reopen() noexcept {
  if (path_[0] == '\0') return error_.set(Status::InvalidArgument, "file reopen", "(no file)", 0, "open() was never called");
  Status flushed = Status::Ok;
  if (fd_ >= 0) {
    flushed = flush();
    detail::close_fd(fd_);
  }
  const Status s = open_flags(O_APPEND);
  if (s != Status::Ok) return s;
  // Bytes the old file refused go to the new one.
  if (flushed != Status::Ok) return flush();
  return Status::Ok;
}

}  // namespace ahrs::hal
