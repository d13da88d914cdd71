// The exact kernel requests the I2C and SPI backends make, checked through a fake ioctl on
// /dev/null: one I2C_RDWR with two messages per read, one 2-byte message per write, the SPI
// read flag, 1 + N full-duplex bytes, per-transfer speeds; and the errno -> Status mapping.
#include <gtest/gtest.h>

#include <array>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include <linux/i2c-dev.h>
#include <linux/i2c.h>
#include <linux/spi/spidev.h>

#include "ahrs/hal/linux/i2c_bus.hpp"
#include "ahrs/hal/linux/spi_bus.hpp"

namespace {

using ahrs::hal::I2cBus;
using ahrs::hal::Speed;
using ahrs::hal::SpiBus;
using ahrs::hal::SpiConfig;
using ahrs::hal::Status;

// ---- fake i2c-dev -------------------------------------------------------------------------

struct I2cMsgCopy {
  unsigned addr, flags, len;
  std::vector<std::uint8_t> data;  // what was sent (write messages)
};
struct FakeI2c {
  unsigned long funcs = I2C_FUNC_I2C | I2C_FUNC_SMBUS_EMUL;
  int fail_errno = 0;
  int calls = 0;
  std::vector<std::vector<I2cMsgCopy>> transfers;
  std::vector<std::uint8_t> reply;  // bytes the "chip" returns for read messages
};
FakeI2c g_i2c;

int fake_i2c_ioctl(int /*fd*/, unsigned long request, void* arg) noexcept {
  ++g_i2c.calls;
  if (request == I2C_FUNCS) {
    *static_cast<unsigned long*>(arg) = g_i2c.funcs;
    return 0;
  }
  if (request != I2C_RDWR) {
    errno = ENOTTY;
    return -1;
  }
  if (g_i2c.fail_errno != 0) {
    errno = g_i2c.fail_errno;
    return -1;
  }
  auto* data = static_cast<i2c_rdwr_ioctl_data*>(arg);
  std::vector<I2cMsgCopy> msgs;
  for (unsigned i = 0; i < data->nmsgs; ++i) {
    const i2c_msg& m = data->msgs[i];
    I2cMsgCopy c{m.addr, m.flags, m.len, {}};
    if ((m.flags & I2C_M_RD) != 0) {
      for (unsigned k = 0; k < m.len; ++k) m.buf[k] = k < g_i2c.reply.size() ? g_i2c.reply[k] : 0xEE;
    } else {
      c.data.assign(m.buf, m.buf + m.len);
    }
    msgs.push_back(c);
  }
  g_i2c.transfers.push_back(msgs);
  return static_cast<int>(data->nmsgs);
}

class I2cTransfer : public ::testing::Test {
 protected:
  void SetUp() override {
    g_i2c = FakeI2c{};
    ASSERT_EQ(bus.open("/dev/null", 0x68), Status::Ok) << bus.last_error().message;
    g_i2c.calls = 0;
  }
  I2cBus bus{&fake_i2c_ioctl};
};

TEST_F(I2cTransfer, ReadIsOneCombinedWriteThenRead) {
  g_i2c.reply = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14};
  std::array<std::uint8_t, 14> out{};
  ASSERT_EQ(bus.read(0x3B, out, Speed::SensorRead), Status::Ok) << bus.last_error().message;
  ASSERT_EQ(g_i2c.calls, 1) << "one ioctl per read";
  ASSERT_EQ(g_i2c.transfers.size(), 1U);
  const auto& msgs = g_i2c.transfers[0];
  ASSERT_EQ(msgs.size(), 2U) << "write(reg) + read(N) in one I2C_RDWR: repeated start, no stop between";
  EXPECT_EQ(msgs[0].addr, 0x68U);
  EXPECT_EQ(msgs[0].flags, 0U);
  EXPECT_EQ(msgs[0].len, 1U);
  EXPECT_EQ(msgs[0].data, std::vector<std::uint8_t>{0x3B});
  EXPECT_EQ(msgs[1].addr, 0x68U);
  EXPECT_EQ(msgs[1].flags, static_cast<unsigned>(I2C_M_RD));
  EXPECT_EQ(msgs[1].len, 14U);
  for (std::size_t i = 0; i < out.size(); ++i) EXPECT_EQ(out[i], i + 1) << i;
}

TEST_F(I2cTransfer, WriteIsOneTwoByteMessage) {
  ASSERT_EQ(bus.write(0x6B, 0x80), Status::Ok);
  ASSERT_EQ(g_i2c.transfers.size(), 1U);
  const auto& msgs = g_i2c.transfers[0];
  ASSERT_EQ(msgs.size(), 1U);
  EXPECT_EQ(msgs[0].addr, 0x68U);
  EXPECT_EQ(msgs[0].flags, 0U);
  EXPECT_EQ(msgs[0].data, (std::vector<std::uint8_t>{0x6B, 0x80}));
}

TEST_F(I2cTransfer, ErrnoMapsToNackOrBusErrorWithContext) {
  struct Case {
    int e;
    Status want;
  };
  for (const Case c : {Case{ENXIO, Status::Nack}, Case{EREMOTEIO, Status::Nack}, Case{EIO, Status::BusError},
                       Case{ETIMEDOUT, Status::BusError}, Case{EAGAIN, Status::BusError},
                       Case{ENODEV, Status::NotFound}, Case{EINVAL, Status::InvalidArgument}}) {
    g_i2c.fail_errno = c.e;
    std::array<std::uint8_t, 6> out{};
    EXPECT_EQ(bus.read(0x03, out), c.want) << std::strerror(c.e);
    const std::string msg = bus.last_error().message;
    EXPECT_NE(msg.find("/dev/null"), std::string::npos) << msg;
    EXPECT_NE(msg.find("0x68"), std::string::npos) << "address in: " << msg;
    EXPECT_NE(msg.find("0x03"), std::string::npos) << "register in: " << msg;
    EXPECT_NE(msg.find(std::strerror(c.e)), std::string::npos) << msg;
    EXPECT_EQ(bus.last_error().errno_value, c.e);
    EXPECT_EQ(bus.write(0x6A, 0x10), c.want);
    EXPECT_NE(std::string(bus.last_error().message).find("0x6A"), std::string::npos) << bus.last_error().message;
  }
  EXPECT_NE(Status::Nack, Status::Timeout);
  EXPECT_FALSE(ahrs::hal::is_transient(Status::Nack));
}

TEST_F(I2cTransfer, ReadLengthLimits) {
  std::vector<std::uint8_t> big(I2cBus::kMaxReadBytes + 1);
  EXPECT_EQ(bus.read(0x74, big), Status::InvalidArgument);
  EXPECT_EQ(bus.read(0x74, std::span<std::uint8_t>{}), Status::InvalidArgument);
  EXPECT_EQ(g_i2c.calls, 0) << "nothing reaches the kernel";
  big.resize(I2cBus::kMaxReadBytes);
  EXPECT_EQ(bus.read(0x74, big), Status::Ok);
}

TEST(I2cOpen, AdapterWithoutPlainI2cIsUnsupported) {
  g_i2c = FakeI2c{};
  g_i2c.funcs = I2C_FUNC_SMBUS_BYTE_DATA;  // an SMBus-only adapter
  I2cBus bus(&fake_i2c_ioctl);
  EXPECT_EQ(bus.open("/dev/null", 0x68), Status::Unsupported);
  EXPECT_FALSE(bus.is_open());
  EXPECT_NE(std::string(bus.last_error().message).find("I2C_FUNC_I2C"), std::string::npos);
}

// ---- fake spidev --------------------------------------------------------------------------

struct SpiXfer {
  std::vector<std::uint8_t> tx;
  std::uint32_t speed_hz;
  std::uint8_t bits;
};
struct FakeSpi {
  std::uint8_t mode = 0, bits = 0;
  std::uint32_t max_hz = 0;
  bool mode_sticks = true;  // false: the driver ignores the mode we set
  int fail_errno = 0;
  std::vector<SpiXfer> xfers;
  std::vector<std::uint8_t> reply;  // bytes clocked in, including the one during the address
};
FakeSpi g_spi;

int fake_spi_ioctl(int /*fd*/, unsigned long request, void* arg) noexcept {
  if (request == SPI_IOC_WR_MODE) {
    if (g_spi.mode_sticks) g_spi.mode = *static_cast<std::uint8_t*>(arg);
    return 0;
  }
  if (request == SPI_IOC_RD_MODE) {
    *static_cast<std::uint8_t*>(arg) = g_spi.mode;
    return 0;
  }
  if (request == SPI_IOC_WR_BITS_PER_WORD) {
    g_spi.bits = *static_cast<std::uint8_t*>(arg);
    return 0;
  }
  if (request == SPI_IOC_RD_BITS_PER_WORD) {
    *static_cast<std::uint8_t*>(arg) = g_spi.bits;
    return 0;
  }
  if (request == SPI_IOC_WR_MAX_SPEED_HZ) {
    g_spi.max_hz = *static_cast<std::uint32_t*>(arg);
    return 0;
  }
  if (request == SPI_IOC_MESSAGE(1)) {
    if (g_spi.fail_errno != 0) {
      errno = g_spi.fail_errno;
      return -1;
    }
    const auto* t = static_cast<const spi_ioc_transfer*>(arg);
    const auto* tx = reinterpret_cast<const std::uint8_t*>(static_cast<std::uintptr_t>(t->tx_buf));
    auto* rx = reinterpret_cast<std::uint8_t*>(static_cast<std::uintptr_t>(t->rx_buf));
    g_spi.xfers.push_back({std::vector<std::uint8_t>(tx, tx + t->len), t->speed_hz, t->bits_per_word});
    for (unsigned k = 0; k < t->len; ++k) rx[k] = k < g_spi.reply.size() ? g_spi.reply[k] : 0xEE;
    return static_cast<int>(t->len);
  }
  errno = ENOTTY;
  return -1;
}

class SpiTransfer : public ::testing::Test {
 protected:
  void SetUp() override {
    g_spi = FakeSpi{};
    ASSERT_EQ(bus.open("/dev/null", SpiConfig{500'000, 16'000'000}), Status::Ok) << bus.last_error().message;
  }
  SpiBus bus{&fake_spi_ioctl};
};

TEST_F(SpiTransfer, OpenSetsMode3And8Bits) {
  EXPECT_EQ(g_spi.mode, SPI_MODE_3);
  EXPECT_EQ(g_spi.bits, 8);
  EXPECT_EQ(g_spi.max_hz, 500'000U) << "the device default (transfers without a speed): the config speed";
  EXPECT_EQ(bus.config().config_hz, 500'000U);
  EXPECT_EQ(bus.config().sensor_read_hz, 16'000'000U);
}

TEST_F(SpiTransfer, SensorReadIsOneFullDuplexTransferWithTheReadFlagAtSensorSpeed) {
  g_spi.reply = {0xAA, 10, 20, 30, 40, 50, 60};  // first byte arrives while the address goes out
  std::array<std::uint8_t, 6> out{};
  ASSERT_EQ(bus.read(0x3B, out, Speed::SensorRead), Status::Ok) << bus.last_error().message;
  ASSERT_EQ(g_spi.xfers.size(), 1U);
  const SpiXfer& x = g_spi.xfers[0];
  EXPECT_EQ(x.tx, (std::vector<std::uint8_t>{0xBB, 0, 0, 0, 0, 0, 0})) << "0x3B | 0x80, then N dummy bytes";
  EXPECT_EQ(x.speed_hz, 16'000'000U);
  EXPECT_EQ(x.bits, 8);
  EXPECT_EQ(out, (std::array<std::uint8_t, 6>{10, 20, 30, 40, 50, 60}));
}

TEST_F(SpiTransfer, ConfigReadsAndAllWritesUseTheConfigSpeed) {
  std::array<std::uint8_t, 1> who{};
  g_spi.reply = {0, 0x71};
  ASSERT_EQ(bus.read(0x75, who), Status::Ok);
  EXPECT_EQ(who[0], 0x71);
  ASSERT_EQ(bus.write(0x6B, 0x80), Status::Ok);
  ASSERT_EQ(g_spi.xfers.size(), 2U);
  EXPECT_EQ(g_spi.xfers[0].tx, (std::vector<std::uint8_t>{0xF5, 0}));
  EXPECT_EQ(g_spi.xfers[0].speed_hz, 500'000U);
  EXPECT_EQ(g_spi.xfers[1].tx, (std::vector<std::uint8_t>{0x6B, 0x80})) << "no read flag on a write";
  EXPECT_EQ(g_spi.xfers[1].speed_hz, 500'000U);
}

TEST_F(SpiTransfer, RegistersWithBit7AndBadLengthsAreRefused) {
  std::array<std::uint8_t, 2> out{};
  EXPECT_EQ(bus.read(0x80, out), Status::InvalidArgument);
  EXPECT_EQ(bus.write(0xFF, 1), Status::InvalidArgument);
  std::vector<std::uint8_t> big(SpiBus::kMaxReadBytes + 1);
  EXPECT_EQ(bus.read(0x74, big), Status::InvalidArgument);
  EXPECT_EQ(bus.read(0x74, std::span<std::uint8_t>{}), Status::InvalidArgument);
  EXPECT_TRUE(g_spi.xfers.empty());
  big.resize(SpiBus::kMaxReadBytes);
  EXPECT_EQ(bus.read(0x74, big, Speed::SensorRead), Status::Ok);
  ASSERT_EQ(g_spi.xfers.size(), 1U);
  EXPECT_EQ(g_spi.xfers[0].tx.size(), SpiBus::kMaxReadBytes + 1);
}

TEST_F(SpiTransfer, TransferErrorIsBusErrorWithContext) {
  g_spi.fail_errno = EIO;
  std::array<std::uint8_t, 14> out{};
  EXPECT_EQ(bus.read(0x3B, out, Speed::SensorRead), Status::BusError);
  const std::string msg = bus.last_error().message;
  EXPECT_NE(msg.find("/dev/null"), std::string::npos) << msg;
  EXPECT_NE(msg.find("0x3B"), std::string::npos) << msg;
  EXPECT_NE(msg.find("16000000 Hz"), std::string::npos) << msg;
  EXPECT_NE(msg.find(std::strerror(EIO)), std::string::npos) << msg;
}

TEST(SpiOpen, ModeThatDoesNotStickIsWrongDevice) {
  g_spi = FakeSpi{};
  g_spi.mode_sticks = false;
  SpiBus bus(&fake_spi_ioctl);
  EXPECT_EQ(bus.open("/dev/null"), Status::WrongDevice);
  EXPECT_FALSE(bus.is_open());
  EXPECT_NE(std::string(bus.last_error().message).find("mode reads back as 0 after setting 3"), std::string::npos)
      << bus.last_error().message;
}

}  // namespace
