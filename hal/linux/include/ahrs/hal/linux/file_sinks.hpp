// ByteSinks for the standard output and for files.
//
// StdoutSink: writes to fd 1 (or another fd it does not own). O_NONBLOCK is NOT set on it (the
//   file description is shared with the shell); instead write() only writes while poll() says
//   the fd is writable, in chunks of at most 512 bytes, and returns ShortWrite with the count
//   when it is not. EPIPE / EIO / POLLHUP -> Disconnected. The process must ignore SIGPIPE to
//   see EPIPE instead of being killed (the firmware does). reopen() checks the fd is valid.
//
// FileSink: a regular file (or a character device that is not a tty, e.g. /dev/null), opened
//   append or truncate, O_CREAT with mode 0644. write() copies into a fixed 4 KiB buffer and
//   writes it out when full; flush() writes what is buffered (not fsync). Unbuffered mode
//   writes through on every call. A failed write keeps the unwritten bytes buffered (nothing
//   is dropped silently): write() then reports IoError with the count it accepted. reopen()
//   flushes, closes and opens the same path again in append mode (logrotate / SIGHUP: the
//   renamed file is left alone and a fresh file is created at the path).
//   A FIFO (named pipe) is a FileSink too, opened non-blocking: with no reader, open() fails at
//   once with Disconnected (ENXIO; it never blocks), and a full pipe is a ShortWrite (EAGAIN)
//   with the bytes kept in the buffer; wait_writable() waits for the reader. A reader that
//   leaves (EPIPE) is Disconnected; reopen() finds the next one.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "ahrs/hal/byte_sink.hpp"
#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

class StdoutSink final : public ByteSink {
 public:
  static constexpr std::size_t kChunkBytes = 512;
  explicit StdoutSink(int fd = 1) noexcept : fd_(fd) {}

  [[nodiscard]] WriteResult write(std::span<const std::uint8_t> bytes) noexcept override;
  [[nodiscard]] Status reopen() noexcept override;
  [[nodiscard]] Status wait_writable(std::int64_t timeout_ns) noexcept override;
  [[nodiscard]] bool is_open() const noexcept override { return !disconnected_; }
  [[nodiscard]] const ErrorInfo& last_error() const noexcept override { return error_; }

 private:
  int fd_;
  bool disconnected_ = false;
  ErrorInfo error_{};
};

enum class FileMode : std::uint8_t { Append, Truncate };

class FileSink final : public ByteSink {
 public:
  static constexpr std::size_t kBufferBytes = 4096;
  static constexpr std::size_t kMaxPathBytes = 256;

  FileSink() noexcept = default;
  ~FileSink() override;  // flushes, closes
  FileSink(const FileSink&) = delete;
  FileSink& operator=(const FileSink&) = delete;

  [[nodiscard]] Status open(std::string_view path, FileMode mode = FileMode::Append,
                            bool buffered = true) noexcept;
  Status close() noexcept;  // flushes first; returns the flush status

  [[nodiscard]] WriteResult write(std::span<const std::uint8_t> bytes) noexcept override;
  [[nodiscard]] Status reopen() noexcept override;
  [[nodiscard]] Status flush() noexcept override;
  [[nodiscard]] Status wait_writable(std::int64_t timeout_ns) noexcept override;
  [[nodiscard]] std::size_t pending_bytes() const noexcept override { return used_; }
  [[nodiscard]] bool is_open() const noexcept override { return fd_ >= 0; }
  // True when the path is a FIFO (known after open(), also when it failed for want of a reader).
  [[nodiscard]] bool is_fifo() const noexcept { return fifo_; }
  [[nodiscard]] const ErrorInfo& last_error() const noexcept override { return error_; }

  [[nodiscard]] std::string_view path() const noexcept { return path_; }
  [[nodiscard]] std::size_t buffered_bytes() const noexcept { return used_; }

 private:
  Status open_flags(int flags) noexcept;
  Status write_out(const std::uint8_t* data, std::size_t n, std::size_t& done) noexcept;

  int fd_ = -1;
  bool buffered_ = true;
  bool fifo_ = false;
  char path_[kMaxPathBytes] = {};
  std::size_t used_ = 0;
  std::uint8_t buffer_[kBufferBytes] = {};
  ErrorInfo error_{};
};

}  // namespace ahrs::hal
