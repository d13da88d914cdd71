#include "ahrs/hal/linux/i2c_bus.hpp"

#include <cerrno>
#include <cstdio>

#include <fcntl.h>
#include <linux/i2c-dev.h>
#include <linux/i2c.h>
#include <sys/stat.h>

#include "util.hpp"

namespace ahrs::hal {

I2cBus::I2cBus(IoctlFn ioctl_fn) noexcept : ioctl_(ioctl_fn != nullptr ? ioctl_fn : &system_ioctl) {}

I2cBus::~I2cBus() { close(); }

void I2cBus::close() noexcept { detail::close_fd(fd_); }

Status I2cBus::validate_address(unsigned address, ErrorInfo& err) noexcept {
  if (address >= kMinAddress && address <= kMaxAddress) return Status::Ok;
  char what[48];
  std::snprintf(what, sizeof what, "I2C address 0x%02X", address);
  return err.set(Status::InvalidArgument, what, "(7-bit)", 0,
                 "outside 0x03..0x77 (0x00-0x02 and 0x78-0x7F are reserved; the MPU-9250 is 0x68 or 0x69)");
}

Status I2cBus::transfer_status(int e) noexcept {
  switch (e) {
    case ENXIO:
    case EREMOTEIO: return Status::Nack;
    case EIO:
    case ETIMEDOUT:
    case EAGAIN:
    case EBADMSG:
    case EPROTO: return Status::BusError;
    default: return status_from_errno(e);
  }
}

Status I2cBus::open(int bus_number, unsigned address) noexcept {
  if (bus_number < 0) {
    char what[48];
    std::snprintf(what, sizeof what, "I2C bus number %d", bus_number);
    return error_.set(Status::InvalidArgument, what, "", 0, "must be >= 0 (/dev/i2c-N)");
  }
  char p[32];
  std::snprintf(p, sizeof p, "/dev/i2c-%d", bus_number);
  return open(std::string_view(p), address);
}

Status I2cBus::open(std::string_view device_path, unsigned address) noexcept {
  close();
  error_.clear();
  if (!detail::copy_path(device_path, path_)) return detail::bad_path(error_, "I2C open", device_path, kMaxPathBytes);
  if (validate_address(address, error_) != Status::Ok) return error_.status;
  address_ = address;

  const int fd = detail::open_retry(path_, O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    const int e = errno;
    return error_.set(status_from_errno(e), "I2C open", path_, e);
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int e = errno;
    int tmp = fd;
    detail::close_fd(tmp);
    return error_.set(status_from_errno(e), "I2C fstat", path_, e);
  }
  if (!S_ISCHR(st.st_mode)) {
    int tmp = fd;
    detail::close_fd(tmp);
    char detail_text[96];
    std::snprintf(detail_text, sizeof detail_text, "is %s, not an i2c-dev character device",
                  detail::file_kind(st.st_mode));
    return error_.set(Status::WrongDevice, "I2C open", path_, 0, detail_text);
  }
  unsigned long funcs = 0;
  if (ioctl_(fd, I2C_FUNCS, &funcs) != 0) {
    const int e = errno;
    int tmp = fd;
    detail::close_fd(tmp);
    // ENOTTY (and ENOSYS/EINVAL from emulators): the device does not speak the i2c-dev ioctls.
    const Status s = (e == ENOTTY || e == ENOSYS || e == EINVAL) ? Status::WrongDevice : status_from_errno(e);
    return error_.set(s, "I2C ioctl(I2C_FUNCS) (not an i2c-dev adapter?) on", path_, e);
  }
  if ((funcs & I2C_FUNC_I2C) == 0) {
    int tmp = fd;
    detail::close_fd(tmp);
    return error_.set(Status::Unsupported, "I2C open", path_, 0,
                      "the adapter does not support plain I2C transfers (I2C_FUNC_I2C, needed for I2C_RDWR)");
  }
  fd_ = fd;
  return Status::Ok;
}

Status I2cBus::transfer_failed(const char* op, std::uint8_t reg, std::size_t n, int e) noexcept {
  char what[96];
  std::snprintf(what, sizeof what, "I2C %s of %zu byte(s) at register 0x%02X, address 0x%02X on", op, n, reg,
                address_);
  return error_.set(transfer_status(e), what, path_, e);
}

Status I2cBus::read(std::uint8_t reg, std::span<std::uint8_t> out, Speed /*speed*/) noexcept {
  if (fd_ < 0) {
    char what[64];
    std::snprintf(what, sizeof what, "I2C read at register 0x%02X on", reg);
    return error_.set(Status::InvalidArgument, what, path_[0] != '\0' ? path_ : "(no device)", 0,
                      "the bus is not open");
  }
  if (out.empty() || out.size() > kMaxReadBytes) {
    char what[64];
    std::snprintf(what, sizeof what, "I2C read of %zu byte(s) at register 0x%02X on", out.size(), reg);
    return error_.set(Status::InvalidArgument, what, path_, 0, "length must be 1..8192 bytes");
  }
  std::uint8_t reg_byte = reg;
  i2c_msg msgs[2] = {};
  msgs[0].addr = static_cast<__u16>(address_);
  msgs[0].flags = 0;
  msgs[0].len = 1;
  msgs[0].buf = &reg_byte;
  msgs[1].addr = static_cast<__u16>(address_);
  msgs[1].flags = I2C_M_RD;
  msgs[1].len = static_cast<__u16>(out.size());
  msgs[1].buf = out.data();
  i2c_rdwr_ioctl_data data{};
  data.msgs = msgs;
  data.nmsgs = 2;
  int rc;
  do {
    rc = ioctl_(fd_, I2C_RDWR, &data);
  } while (rc < 0 && errno == EINTR);
  if (rc < 0) return transfer_failed("read", reg, out.size(), errno);
  if (rc != 2) return transfer_failed("read (incomplete: not both messages done)", reg, out.size(), EIO);
  return Status::Ok;
}

Status I2cBus::write(std::uint8_t reg, std::uint8_t value) noexcept {
  if (fd_ < 0) {
    char what[64];
    std::snprintf(what, sizeof what, "I2C write at register 0x%02X on", reg);
    return error_.set(Status::InvalidArgument, what, path_[0] != '\0' ? path_ : "(no device)", 0,
                      "the bus is not open");
  }
  std::uint8_t bytes[2] = {reg, value};
  i2c_msg msg{};
  msg.addr = static_cast<__u16>(address_);
  msg.flags = 0;
  msg.len = 2;
  msg.buf = bytes;
  i2c_rdwr_ioctl_data data{};
  data.msgs = &msg;
  data.nmsgs = 1;
  int rc;
  do {
    rc = ioctl_(fd_, I2C_RDWR, &data);
  } while (rc < 0 && errno == EINTR);
  if (rc < 0) return transfer_failed("write", reg, 1, errno);
  if (rc != 1) return transfer_failed("write (message not done)", reg, 1, EIO);
  return Status::Ok;
}

}  // namespace ahrs::hal
