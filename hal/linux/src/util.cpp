#include "util.hpp"

#include <fcntl.h>
#include <unistd.h>

namespace ahrs::hal::detail {

void close_fd(int& fd) noexcept {
  if (fd >= 0) {
    (void)::close(fd);
    fd = -1;
  }
}

int open_retry(const char* path, int flags, unsigned mode) noexcept {
  int fd;
  do {
    fd = ::open(path, flags, static_cast<mode_t>(mode));
  } while (fd < 0 && errno == EINTR);
  return fd;
}

}  // namespace ahrs::hal::detail
