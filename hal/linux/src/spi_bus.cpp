#include "ahrs/hal/linux/spi_bus.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>

#include <fcntl.h>
#include <linux/spi/spidev.h>
#include <sys/stat.h>

#include "util.hpp"

namespace ahrs::hal {

namespace {

Status spi_transfer_status(int e) noexcept {
  switch (e) {
    case EIO:
    case ETIMEDOUT:
    case EAGAIN:
    case EPROTO: return Status::BusError;
    case EMSGSIZE: return Status::InvalidArgument;
    default: return status_from_errno(e);
  }
}

}  // namespace

SpiBus::SpiBus(IoctlFn ioctl_fn) noexcept : ioctl_(ioctl_fn != nullptr ? ioctl_fn : &system_ioctl) {}

SpiBus::~SpiBus() { close(); }

void SpiBus::close() noexcept { detail::close_fd(fd_); }

Status SpiBus::validate(const SpiConfig& c, ErrorInfo& err) noexcept {
  char detail[128];
  if (c.config_hz == 0 || c.config_hz > kMaxConfigHz) {
    std::snprintf(detail, sizeof detail,
                  "%u Hz is not in 1..%u Hz (MPU-9250 limit for register writes and configuration reads)",
                  static_cast<unsigned>(c.config_hz), static_cast<unsigned>(kMaxConfigHz));
    return err.set(Status::InvalidArgument, "SPI config speed", "(config_hz)", 0, detail);
  }
  if (c.sensor_read_hz == 0 || c.sensor_read_hz > kMaxSensorReadHz) {
    std::snprintf(detail, sizeof detail, "%u Hz is not in 1..%u Hz (MPU-9250 limit for sensor-register reads)",
                  static_cast<unsigned>(c.sensor_read_hz), static_cast<unsigned>(kMaxSensorReadHz));
    return err.set(Status::InvalidArgument, "SPI sensor-read speed", "(sensor_read_hz)", 0, detail);
  }
  return Status::Ok;
}

Status SpiBus::open(int bus, int chip_select, const SpiConfig& config) noexcept {
  if (bus < 0 || chip_select < 0) {
    char what[64];
    std::snprintf(what, sizeof what, "SPI bus %d chip select %d", bus, chip_select);
    return error_.set(Status::InvalidArgument, what, "", 0, "both must be >= 0 (/dev/spidevB.C)");
  }
  char p[40];
  std::snprintf(p, sizeof p, "/dev/spidev%d.%d", bus, chip_select);
  return open(std::string_view(p), config);
}

Status SpiBus::open(std::string_view device_path, const SpiConfig& config) noexcept {
  close();
  error_.clear();
  if (!detail::copy_path(device_path, path_)) return detail::bad_path(error_, "SPI open", device_path, kMaxPathBytes);
  if (validate(config, error_) != Status::Ok) return error_.status;
  config_ = config;

  int fd = detail::open_retry(path_, O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    const int e = errno;
    return error_.set(status_from_errno(e), "SPI open", path_, e);
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int e = errno;
    detail::close_fd(fd);
    return error_.set(status_from_errno(e), "SPI fstat", path_, e);
  }
  if (!S_ISCHR(st.st_mode)) {
    detail::close_fd(fd);
    char detail_text[96];
    std::snprintf(detail_text, sizeof detail_text, "is %s, not a spidev character device",
                  detail::file_kind(st.st_mode));
    return error_.set(Status::WrongDevice, "SPI open", path_, 0, detail_text);
  }

  // Mode 3, 8 bits per word; each written and read back.
  auto setting = [&](unsigned long wr, unsigned long rd, std::uint8_t want, const char* name) noexcept -> Status {
    std::uint8_t v = want;
    if (ioctl_(fd, wr, &v) != 0) {
      const int e = errno;
      const Status s = (e == ENOTTY || e == ENOSYS || e == EINVAL) ? Status::WrongDevice : status_from_errno(e);
      char what[80];
      std::snprintf(what, sizeof what, "SPI set %s=%u (not a spidev device?) on", name, static_cast<unsigned>(want));
      return error_.set(s, what, path_, e);
    }
    std::uint8_t got = 0xFF;
    if (ioctl_(fd, rd, &got) != 0) {
      const int e = errno;
      char what[64];
      std::snprintf(what, sizeof what, "SPI read back %s on", name);
      return error_.set(status_from_errno(e), what, path_, e);
    }
    if (got != want) {
      char detail_text[96];
      std::snprintf(detail_text, sizeof detail_text, "%s reads back as %u after setting %u", name,
                    static_cast<unsigned>(got), static_cast<unsigned>(want));
      return error_.set(Status::WrongDevice, "SPI open", path_, 0, detail_text);
    }
    return Status::Ok;
  };
  Status s = setting(SPI_IOC_WR_MODE, SPI_IOC_RD_MODE, kMode, "mode");
  if (s == Status::Ok) s = setting(SPI_IOC_WR_BITS_PER_WORD, SPI_IOC_RD_BITS_PER_WORD, kBitsPerWord, "bits per word");
  if (s == Status::Ok) {
    // The default speed of the device (used by transfers that give none): the safe config speed.
    // Every transfer still sets its own speed_hz.
    std::uint32_t hz = config_.config_hz;
    if (ioctl_(fd, SPI_IOC_WR_MAX_SPEED_HZ, &hz) != 0) {
      const int e = errno;
      char what[64];
      std::snprintf(what, sizeof what, "SPI set max speed %u Hz on", static_cast<unsigned>(config_.config_hz));
      s = error_.set(status_from_errno(e), what, path_, e);
    }
  }
  if (s != Status::Ok) {
    detail::close_fd(fd);
    return s;
  }
  fd_ = fd;
  return Status::Ok;
}

Status SpiBus::transfer(std::size_t len, std::uint32_t speed_hz, const char* op, std::uint8_t reg) noexcept {
  spi_ioc_transfer t{};
  t.tx_buf = reinterpret_cast<std::uintptr_t>(tx_);
  t.rx_buf = reinterpret_cast<std::uintptr_t>(rx_);
  t.len = static_cast<__u32>(len);
  t.speed_hz = speed_hz;
  t.bits_per_word = kBitsPerWord;
  t.delay_usecs = 0;
  t.cs_change = 0;
  int rc;
  do {
    rc = ioctl_(fd_, SPI_IOC_MESSAGE(1), &t);
  } while (rc < 0 && errno == EINTR);
  if (rc < 0 || static_cast<std::size_t>(rc) != len) {
    const int e = rc < 0 ? errno : EIO;
    char what[96];
    std::snprintf(what, sizeof what, "SPI %s of %zu byte(s) at register 0x%02X (%u Hz)%s on", op, len - 1, reg,
                  static_cast<unsigned>(speed_hz), rc < 0 ? "" : " incomplete");
    return error_.set(spi_transfer_status(e), what, path_, e);
  }
  return Status::Ok;
}

Status SpiBus::read(std::uint8_t reg, std::span<std::uint8_t> out, Speed speed) noexcept {
  char what[64];
  if (fd_ < 0) {
    std::snprintf(what, sizeof what, "SPI read at register 0x%02X on", reg);
    return error_.set(Status::InvalidArgument, what, path_[0] != '\0' ? path_ : "(no device)", 0,
                      "the bus is not open");
  }
  if (out.empty() || out.size() > kMaxReadBytes) {
    std::snprintf(what, sizeof what, "SPI read of %zu byte(s) at register 0x%02X on", out.size(), reg);
    return error_.set(Status::InvalidArgument, what, path_, 0, "length must be 1..512 bytes");
  }
  if ((reg & kReadFlag) != 0) {
    std::snprintf(what, sizeof what, "SPI read at register 0x%02X on", reg);
    return error_.set(Status::InvalidArgument, what, path_, 0, "registers are 0x00..0x7F (bit 7 is the read flag)");
  }
  tx_[0] = static_cast<std::uint8_t>(reg | kReadFlag);
  std::memset(tx_ + 1, 0, out.size());
  const std::uint32_t hz = speed == Speed::SensorRead ? config_.sensor_read_hz : config_.config_hz;
  const Status s = transfer(1 + out.size(), hz, "read", reg);
  if (s != Status::Ok) return s;
  std::memcpy(out.data(), rx_ + 1, out.size());
  return Status::Ok;
}

Status SpiBus::write(std::uint8_t reg, std::uint8_t value) noexcept {
  char what[64];
  if (fd_ < 0) {
    std::snprintf(what, sizeof what, "SPI write at register 0x%02X on", reg);
    return error_.set(Status::InvalidArgument, what, path_[0] != '\0' ? path_ : "(no device)", 0,
                      "the bus is not open");
  }
  if ((reg & kReadFlag) != 0) {
    std::snprintf(what, sizeof what, "SPI write at register 0x%02X on", reg);
    return error_.set(Status::InvalidArgument, what, path_, 0, "registers are 0x00..0x7F (bit 7 is the read flag)");
  }
  tx_[0] = reg;
  tx_[1] = value;
  return transfer(2, config_.config_hz, "write", reg);
}

}  // namespace ahrs::hal
