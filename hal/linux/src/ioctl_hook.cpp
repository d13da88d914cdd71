#include "ahrs/hal/linux/ioctl_hook.hpp"

#include <sys/ioctl.h>

namespace ahrs::hal {

int system_ioctl(int fd, unsigned long request, void* arg) noexcept { return ::ioctl(fd, request, arg); }

}  // namespace ahrs::hal
