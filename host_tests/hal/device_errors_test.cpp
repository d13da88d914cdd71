// Every Linux backend on a missing or wrong device returns the right Status and a message that
// names the path and the errno text. Plus the argument checks (I2C address, SPI speeds).
#include <gtest/gtest.h>

#include <cerrno>
#include <cstring>
#include <string>
#include <sys/stat.h>
#include <pty.h>
#include <unistd.h>

#include "ahrs/hal/linux/file_sinks.hpp"
#include "ahrs/hal/linux/gpio_data_ready.hpp"
#include "ahrs/hal/linux/i2c_bus.hpp"
#include "ahrs/hal/linux/serial_port.hpp"
#include "ahrs/hal/linux/spi_bus.hpp"
#include "hal_test_util.hpp"

namespace {

using ahrs::hal::ErrorInfo;
using ahrs::hal::FileSink;
using ahrs::hal::GpioConfig;
using ahrs::hal::GpioDataReady;
using ahrs::hal::I2cBus;
using ahrs::hal::SerialPort;
using ahrs::hal::SpiBus;
using ahrs::hal::SpiConfig;
using ahrs::hal::Status;

bool exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

// The message names `path`, and the errno text when `e` != 0.
::testing::AssertionResult names(const ErrorInfo& err, const std::string& path, int e) {
  const std::string msg = err.message;
  if (msg.find(path) == std::string::npos) return ::testing::AssertionFailure() << "no path in: " << msg;
  if (e != 0) {
    if (err.errno_value != e) return ::testing::AssertionFailure() << "errno " << err.errno_value << " in: " << msg;
    if (msg.find(std::strerror(e)) == std::string::npos)
      return ::testing::AssertionFailure() << "no '" << std::strerror(e) << "' in: " << msg;
  }
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult says(const ErrorInfo& err, const std::string& text) {
  const std::string msg = err.message;
  if (msg.find(text) == std::string::npos) return ::testing::AssertionFailure() << "no '" << text << "' in: " << msg;
  return ::testing::AssertionSuccess();
}

class DeviceErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(dir.ok());
    file = dir.path("regular.bin");
    ahrs::test::write_all(file, "not a device\n");
    missing_dir_file = dir.path("no-such-dir/x");
  }
  ahrs::test::TempDir dir;
  std::string file;
  std::string missing_dir_file;
};

// ---- I2C ----------------------------------------------------------------------------------

TEST_F(DeviceErrors, I2cMissingBusIsNotFound) {
  if (exists("/dev/i2c-99")) GTEST_SKIP() << "/dev/i2c-99 exists here";
  I2cBus bus;
  EXPECT_EQ(bus.open(99, 0x68), Status::NotFound);
  EXPECT_FALSE(bus.is_open());
  EXPECT_TRUE(names(bus.last_error(), "/dev/i2c-99", ENOENT));
}

TEST_F(DeviceErrors, I2cRegularFileIsWrongDevice) {
  I2cBus bus;
  EXPECT_EQ(bus.open(file, 0x68), Status::WrongDevice);
  EXPECT_FALSE(bus.is_open());
  EXPECT_TRUE(names(bus.last_error(), file, 0));
  EXPECT_TRUE(says(bus.last_error(), "regular file"));
}

TEST_F(DeviceErrors, I2cDirectoryIsWrongDevice) {
  I2cBus bus;
  EXPECT_EQ(bus.open(dir.path(), 0x68), Status::WrongDevice);
  EXPECT_TRUE(names(bus.last_error(), dir.path(), EISDIR));
}

TEST_F(DeviceErrors, I2cDevNullIsWrongDevice) {
  I2cBus bus;
  EXPECT_EQ(bus.open("/dev/null", 0x68), Status::WrongDevice);
  EXPECT_FALSE(bus.is_open());
  EXPECT_TRUE(names(bus.last_error(), "/dev/null", 0));
  EXPECT_TRUE(says(bus.last_error(), "I2C_FUNCS"));
}

TEST_F(DeviceErrors, I2cUnreadableDeviceIsPermissionDenied) {
  if (::geteuid() == 0) GTEST_SKIP() << "root ignores file permissions";
  ASSERT_EQ(::chmod(file.c_str(), 0), 0);
  I2cBus bus;
  EXPECT_EQ(bus.open(file, 0x68), Status::PermissionDenied);
  EXPECT_TRUE(names(bus.last_error(), file, EACCES));
}

TEST_F(DeviceErrors, I2cAddressValidation) {
  ErrorInfo err;
  for (unsigned a : {0x03U, 0x0CU, 0x68U, 0x69U, 0x77U}) {
    EXPECT_EQ(I2cBus::validate_address(a, err), Status::Ok) << a;
  }
  for (unsigned a : {0x00U, 0x01U, 0x02U, 0x78U, 0x7FU, 0x80U, 0xD0U, 0x168U}) {
    err.clear();
    EXPECT_EQ(I2cBus::validate_address(a, err), Status::InvalidArgument) << a;
    char hex[16];
    std::snprintf(hex, sizeof hex, "0x%02X", a);
    EXPECT_TRUE(says(err, hex));
    EXPECT_TRUE(says(err, "0x03..0x77"));
  }
  // open() checks the address before touching the device.
  I2cBus bus;
  EXPECT_EQ(bus.open("/dev/null", 0x78), Status::InvalidArgument);
  EXPECT_FALSE(bus.is_open());
  EXPECT_TRUE(says(bus.last_error(), "0x78"));
}

TEST_F(DeviceErrors, I2cBadBusNumberAndPath) {
  I2cBus bus;
  EXPECT_EQ(bus.open(-1, 0x68), Status::InvalidArgument);
  EXPECT_EQ(bus.open(std::string_view(""), 0x68), Status::InvalidArgument);
  EXPECT_EQ(bus.open(std::string(300, 'a'), 0x68), Status::InvalidArgument);
}

TEST_F(DeviceErrors, I2cTransfersBeforeOpenAreRefused) {
  I2cBus bus;
  std::uint8_t b[2];
  EXPECT_EQ(bus.read(0x75, b), Status::InvalidArgument);
  EXPECT_TRUE(says(bus.last_error(), "not open"));
  EXPECT_EQ(bus.write(0x6B, 0x80), Status::InvalidArgument);
}

// ---- SPI ----------------------------------------------------------------------------------

TEST_F(DeviceErrors, SpiMissingDeviceIsNotFound) {
  if (exists("/dev/spidev9.9")) GTEST_SKIP() << "/dev/spidev9.9 exists here";
  SpiBus bus;
  EXPECT_EQ(bus.open(9, 9), Status::NotFound);
  EXPECT_FALSE(bus.is_open());
  EXPECT_TRUE(names(bus.last_error(), "/dev/spidev9.9", ENOENT));
}

TEST_F(DeviceErrors, SpiRegularFileIsWrongDevice) {
  SpiBus bus;
  EXPECT_EQ(bus.open(file), Status::WrongDevice);
  EXPECT_TRUE(names(bus.last_error(), file, 0));
  EXPECT_TRUE(says(bus.last_error(), "regular file"));
}

TEST_F(DeviceErrors, SpiDirectoryIsWrongDevice) {
  SpiBus bus;
  EXPECT_EQ(bus.open(dir.path()), Status::WrongDevice);
  EXPECT_TRUE(names(bus.last_error(), dir.path(), EISDIR));
}

TEST_F(DeviceErrors, SpiDevNullIsWrongDevice) {
  SpiBus bus;
  EXPECT_EQ(bus.open("/dev/null"), Status::WrongDevice);
  EXPECT_FALSE(bus.is_open());
  EXPECT_TRUE(names(bus.last_error(), "/dev/null", 0));
  EXPECT_TRUE(says(bus.last_error(), "mode"));
}

TEST_F(DeviceErrors, SpiSpeedLimits) {
  ErrorInfo err;
  EXPECT_EQ(SpiBus::validate(SpiConfig{}, err), Status::Ok);
  EXPECT_EQ(SpiBus::validate(SpiConfig{1'000'000, 20'000'000}, err), Status::Ok);
  EXPECT_EQ(SpiBus::validate(SpiConfig{100'000, 1'000'000}, err), Status::Ok);

  EXPECT_EQ(SpiBus::validate(SpiConfig{1'000'001, 20'000'000}, err), Status::InvalidArgument);
  EXPECT_TRUE(says(err, "1000001 Hz"));
  EXPECT_TRUE(says(err, "1000000 Hz"));
  EXPECT_TRUE(says(err, "register writes"));
  EXPECT_EQ(SpiBus::validate(SpiConfig{1'000'000, 20'000'001}, err), Status::InvalidArgument);
  EXPECT_TRUE(says(err, "20000001 Hz"));
  EXPECT_TRUE(says(err, "20000000 Hz"));
  EXPECT_EQ(SpiBus::validate(SpiConfig{0, 20'000'000}, err), Status::InvalidArgument);
  EXPECT_EQ(SpiBus::validate(SpiConfig{1'000'000, 0}, err), Status::InvalidArgument);

  // open() validates before opening: no device is touched with a bad speed.
  SpiBus bus;
  EXPECT_EQ(bus.open("/dev/null", SpiConfig{8'000'000, 20'000'000}), Status::InvalidArgument);
  EXPECT_FALSE(bus.is_open());
  EXPECT_TRUE(says(bus.last_error(), "8000000 Hz"));
}

// ---- GPIO ---------------------------------------------------------------------------------

TEST_F(DeviceErrors, GpioMissingChip) {
  if (exists("/dev/gpiochip99")) GTEST_SKIP() << "/dev/gpiochip99 exists here";
  GpioDataReady gpio;
  GpioConfig cfg;
  cfg.chip = "gpiochip99";
  cfg.line = 17;
  if (!GpioDataReady::kAvailable) {
    EXPECT_EQ(gpio.open(cfg), Status::Unsupported);
    EXPECT_TRUE(says(gpio.last_error(), "built without libgpiod"));
    EXPECT_TRUE(names(gpio.last_error(), "/dev/gpiochip99", 0));
    return;
  }
  EXPECT_EQ(gpio.open(cfg), Status::NotFound);
  EXPECT_FALSE(gpio.is_open());
  EXPECT_TRUE(names(gpio.last_error(), "/dev/gpiochip99", ENOENT));
  cfg.chip = "99";  // a number means /dev/gpiochipN
  EXPECT_EQ(gpio.open(cfg), Status::NotFound);
  EXPECT_TRUE(names(gpio.last_error(), "/dev/gpiochip99", ENOENT));
}

TEST_F(DeviceErrors, GpioWrongDevices) {
  GpioDataReady gpio;
  GpioConfig cfg;
  cfg.chip = file;
  if (!GpioDataReady::kAvailable) {
    EXPECT_EQ(gpio.open(cfg), Status::Unsupported);
    EXPECT_TRUE(says(gpio.last_error(), "built without libgpiod"));
    return;
  }
  EXPECT_EQ(gpio.open(cfg), Status::WrongDevice);
  EXPECT_TRUE(names(gpio.last_error(), file, 0));
  EXPECT_TRUE(says(gpio.last_error(), "regular file"));
  const std::string folder = dir.path();  // GpioConfig::chip is a view: keep the string alive
  cfg.chip = folder;
  EXPECT_EQ(gpio.open(cfg), Status::WrongDevice);
  EXPECT_TRUE(says(gpio.last_error(), "directory"));
  cfg.chip = "/dev/null";
  EXPECT_EQ(gpio.open(cfg), Status::WrongDevice);
  EXPECT_TRUE(names(gpio.last_error(), "/dev/null", 0));
  EXPECT_FALSE(gpio.is_open());
}

TEST_F(DeviceErrors, GpioChipNames) {
  char p[GpioDataReady::kMaxPathBytes];
  ASSERT_TRUE(GpioDataReady::chip_path("gpiochip4", p));
  EXPECT_STREQ(p, "/dev/gpiochip4");
  ASSERT_TRUE(GpioDataReady::chip_path("0", p));
  EXPECT_STREQ(p, "/dev/gpiochip0");
  ASSERT_TRUE(GpioDataReady::chip_path("/dev/gpiochip2", p));
  EXPECT_STREQ(p, "/dev/gpiochip2");
  EXPECT_FALSE(GpioDataReady::chip_path("", p));
  EXPECT_FALSE(GpioDataReady::chip_path("a/b", p));
  GpioDataReady gpio;
  GpioConfig cfg;
  cfg.chip = "";
  EXPECT_NE(gpio.open(cfg), Status::Ok);
}

TEST_F(DeviceErrors, GpioWaitBeforeOpenIsAFailureNotATimeout) {
  GpioDataReady gpio;
  ahrs::hal::DataReadyEvent ev;
  const Status s = gpio.wait(1000, ev);
  EXPECT_NE(s, Status::Timeout);
  EXPECT_NE(s, Status::Ok);
  EXPECT_FALSE(ahrs::hal::is_transient(s));
}

// ---- serial -------------------------------------------------------------------------------

TEST_F(DeviceErrors, SerialMissingDeviceIsNotFound) {
  SerialPort port;
  const std::string p = "/dev/ttyAHRS-missing-99";
  ASSERT_FALSE(exists(p));
  EXPECT_EQ(port.open(p), Status::NotFound);
  EXPECT_FALSE(port.is_open());
  EXPECT_TRUE(names(port.last_error(), p, ENOENT));
}

TEST_F(DeviceErrors, SerialRegularFileIsWrongDevice) {
  SerialPort port;
  EXPECT_EQ(port.open(file), Status::WrongDevice);
  EXPECT_TRUE(names(port.last_error(), file, 0));
  EXPECT_TRUE(says(port.last_error(), "not a tty"));
  EXPECT_TRUE(says(port.last_error(), "regular file"));
}

TEST_F(DeviceErrors, SerialDirectoryIsWrongDevice) {
  SerialPort port;
  EXPECT_EQ(port.open(dir.path()), Status::WrongDevice);
  EXPECT_TRUE(names(port.last_error(), dir.path(), EISDIR));
}

TEST_F(DeviceErrors, SerialDevNullIsWrongDevice) {
  SerialPort port;
  EXPECT_EQ(port.open("/dev/null"), Status::WrongDevice);
  EXPECT_TRUE(names(port.last_error(), "/dev/null", 0));
  EXPECT_TRUE(says(port.last_error(), "not a tty"));
  const std::uint8_t b[] = {1};
  EXPECT_EQ(port.write(b).status, Status::Disconnected) << "writes to a port that never opened fail";
}

// ---- file ---------------------------------------------------------------------------------

TEST_F(DeviceErrors, FileSinkDirectoryIsWrongDevice) {
  FileSink sink;
  EXPECT_EQ(sink.open(dir.path()), Status::WrongDevice);
  EXPECT_TRUE(names(sink.last_error(), dir.path(), EISDIR));
}

TEST_F(DeviceErrors, FileSinkMissingFolderIsNotFound) {
  FileSink sink;
  EXPECT_EQ(sink.open(missing_dir_file), Status::NotFound);
  EXPECT_TRUE(names(sink.last_error(), missing_dir_file, ENOENT));
  const std::uint8_t b[] = {1};
  EXPECT_EQ(sink.write(b).status, Status::IoError);
}

TEST_F(DeviceErrors, FileSinkRefusesATty) {
  int m = -1, s = -1;
  char name[128] = {};
  ASSERT_EQ(openpty(&m, &s, name, nullptr, nullptr), 0);
  FileSink sink;
  EXPECT_EQ(sink.open(name), Status::WrongDevice);
  EXPECT_TRUE(says(sink.last_error(), "tty"));
  ::close(m);
  ::close(s);
}

}  // namespace
