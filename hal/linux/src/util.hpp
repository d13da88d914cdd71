// Small helpers shared by the Linux backends (private to hal/linux).
#pragma once

#include <cerrno>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <string_view>

#include <sys/stat.h>

#include "ahrs/hal/status.hpp"

namespace ahrs::hal::detail {

// Copies `s` into `out` NUL-terminated; false (and out = "") when it does not fit or is empty.
template <std::size_t N>
bool copy_path(std::string_view s, char (&out)[N]) noexcept {
  if (s.empty() || s.size() >= N || s.find('\0') != std::string_view::npos) {
    out[0] = '\0';
    return false;
  }
  std::memcpy(out, s.data(), s.size());
  out[s.size()] = '\0';
  return true;
}

// Records an over-long / empty path given to `what` ("open", ...).
inline Status bad_path(ErrorInfo& err, const char* what, std::string_view s, std::size_t max) noexcept {
  char detail[96];
  if (s.empty()) {
    std::snprintf(detail, sizeof detail, "empty device path");
  } else {
    std::snprintf(detail, sizeof detail, "path of %zu bytes is longer than the %zu allowed (or has a NUL)",
                  s.size(), max - 1);
  }
  return err.set(Status::InvalidArgument, what, "(path)", 0, detail);
}

// What kind of file an fstat mode describes, for messages.
inline const char* file_kind(mode_t m) noexcept {
  if (S_ISREG(m)) return "a regular file";
  if (S_ISDIR(m)) return "a directory";
  if (S_ISCHR(m)) return "a character device";
  if (S_ISBLK(m)) return "a block device";
  if (S_ISFIFO(m)) return "a FIFO";
  if (S_ISSOCK(m)) return "a socket";
  if (S_ISLNK(m)) return "a symbolic link";
  return "an unknown kind of file";
}

// Closes an fd, ignoring EINTR (Linux closes the fd anyway).
void close_fd(int& fd) noexcept;

// open() that retries on EINTR.
int open_retry(const char* path, int flags, unsigned mode = 0) noexcept;

}  // namespace ahrs::hal::detail
