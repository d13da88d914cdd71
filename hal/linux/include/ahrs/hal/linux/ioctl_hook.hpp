// The one system call the bus backends route through a function pointer: ioctl(). Production
// code uses system_ioctl (::ioctl); host tests pass a fake to check the exact i2c_msg /
// spi_ioc_transfer layout and the errno -> Status mapping without hardware.
#pragma once

namespace ahrs::hal {

using IoctlFn = int (*)(int fd, unsigned long request, void* arg) noexcept;

// ::ioctl(fd, request, arg); errno as set by the kernel.
int system_ioctl(int fd, unsigned long request, void* arg) noexcept;

}  // namespace ahrs::hal
