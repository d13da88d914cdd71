// SerialPort (termios) on openpty pairs: raw 8N1 read back with tcgetattr, bytes exact both ways,
// short writes when the queue is full, a closed peer reported as Disconnected, reopen after the
// device node went away and came back.
#include "ahrs/hal/linux/serial_port.hpp"

#include <gtest/gtest.h>

#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <termios.h>
#include <unistd.h>

#include "hal_test_util.hpp"

namespace {

using ahrs::hal::SerialPort;
using ahrs::hal::Status;

struct Pty {
  int master = -1;
  int slave = -1;
  std::string name;
  bool open() {
    char buf[128] = {};
    if (openpty(&master, &slave, buf, nullptr, nullptr) != 0) return false;
    name = buf;
    // The test keeps its own slave fd closed so that only the port holds the slave open.
    ::close(slave);
    slave = -1;
    const int fl = fcntl(master, F_GETFL);
    fcntl(master, F_SETFL, fl | O_NONBLOCK);
    return true;
  }
  void close_master() {
    if (master >= 0) ::close(master);
    master = -1;
  }
  ~Pty() {
    close_master();
    if (slave >= 0) ::close(slave);
  }
};

// Reads until `n` bytes arrived or nothing came for ~2 s of polling (a hang is a failure).
std::vector<std::uint8_t> read_n(int fd, std::size_t n) {
  std::vector<std::uint8_t> got;
  std::uint8_t buf[4096];
  int idle = 0;
  while (got.size() < n && idle < 200) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 10) <= 0) {
      ++idle;
      continue;
    }
    const ssize_t r = ::read(fd, buf, sizeof buf);
    if (r > 0) {
      got.insert(got.end(), buf, buf + r);
      idle = 0;
    } else {
      ++idle;
    }
  }
  return got;
}

std::vector<std::uint8_t> all_byte_values() {
  std::vector<std::uint8_t> v = {0x00, 0x0A, 0x0D, 0x11, 0x13, 0xFF, 0x0D, 0x0A, 0x03, 0x04, 0x1A, 0x7F};
  for (int i = 0; i < 256; ++i) v.push_back(static_cast<std::uint8_t>(i));
  return v;
}

TEST(SerialPty, OpensRaw8N1AndReadsItBack) {
  Pty pty;
  ASSERT_TRUE(pty.open());
  SerialPort port;
  ASSERT_EQ(port.open(pty.name, 115200), Status::Ok) << port.last_error().message;
  ASSERT_TRUE(port.is_open());
  termios t{};
  ASSERT_EQ(tcgetattr(port.native_handle(), &t), 0);
  EXPECT_EQ(t.c_cflag & CSIZE, static_cast<tcflag_t>(CS8));
  EXPECT_EQ(t.c_cflag & PARENB, 0U);
  EXPECT_EQ(t.c_cflag & CSTOPB, 0U);
  EXPECT_EQ(t.c_cflag & CRTSCTS, 0U);
  EXPECT_NE(t.c_cflag & CLOCAL, 0U);
  EXPECT_NE(t.c_cflag & CREAD, 0U);
  EXPECT_EQ(t.c_iflag & (IXON | IXOFF | IXANY | ICRNL | INLCR | IGNCR | ISTRIP | BRKINT | PARMRK), 0U);
  EXPECT_EQ(t.c_oflag & OPOST, 0U);
  EXPECT_EQ(t.c_lflag & (ICANON | ECHO | ECHONL | ISIG | IEXTEN), 0U);
  EXPECT_EQ(t.c_cc[VMIN], 0);
  EXPECT_EQ(t.c_cc[VTIME], 0);
  EXPECT_EQ(cfgetospeed(&t), static_cast<speed_t>(B115200));
  EXPECT_EQ(cfgetispeed(&t), static_cast<speed_t>(B115200));
  const int fl = fcntl(port.native_handle(), F_GETFL);
  EXPECT_NE(fl & O_NONBLOCK, 0);
  EXPECT_EQ(port.path(), pty.name);
  EXPECT_EQ(port.baud(), 115200U);
}

TEST(SerialPty, ConfigurableBaud) {
  // Rates up to 460800: qemu-user 7.2 (the cross test runner) drops the baud bits of higher
  // rates in its termios translation, which the port's read-back check reports as WrongDevice.
  struct Case {
    std::uint32_t baud;
    speed_t code;
  };
  for (const Case c :
       {Case{9600, B9600}, Case{57600, B57600}, Case{230400, B230400}, Case{460800, B460800}}) {
    Pty pty;
    ASSERT_TRUE(pty.open());
    SerialPort port;
    ASSERT_EQ(port.open(pty.name, c.baud), Status::Ok) << port.last_error().message;
    termios t{};
    ASSERT_EQ(tcgetattr(port.native_handle(), &t), 0);
    EXPECT_EQ(cfgetospeed(&t), c.code) << c.baud;
    EXPECT_EQ(cfgetispeed(&t), c.code) << c.baud;
    EXPECT_EQ(port.baud(), c.baud);
  }
}

TEST(SerialPty, UnsupportedBaudIsRejectedWithTheValue) {
  Pty pty;
  ASSERT_TRUE(pty.open());
  SerialPort port;
  EXPECT_EQ(port.open(pty.name, 12345), Status::InvalidArgument);
  EXPECT_FALSE(port.is_open());
  const std::string msg = port.last_error().message;
  EXPECT_NE(msg.find("12345"), std::string::npos) << msg;
  EXPECT_NE(msg.find(pty.name), std::string::npos) << msg;
  EXPECT_FALSE(SerialPort::baud_supported(0));
  EXPECT_FALSE(SerialPort::baud_supported(115201));
  EXPECT_TRUE(SerialPort::baud_supported(9600));
  EXPECT_TRUE(SerialPort::baud_supported(115200));
  EXPECT_TRUE(SerialPort::baud_supported(921600));
  EXPECT_NE(SerialPort::supported_bauds().find("115200"), std::string_view::npos);
}

TEST(SerialPty, BytesAreExactPortToPeer) {
  Pty pty;
  ASSERT_TRUE(pty.open());
  SerialPort port;
  ASSERT_EQ(port.open(pty.name), Status::Ok) << port.last_error().message;
  const std::vector<std::uint8_t> out = all_byte_values();
  const auto r = port.write(out);
  ASSERT_EQ(r.status, Status::Ok);
  ASSERT_EQ(r.written, out.size());
  EXPECT_EQ(read_n(pty.master, out.size()), out) << "no CR/LF translation, no XON/XOFF eaten, no bytes added";
  EXPECT_EQ(port.counters().bytes_written, out.size());
}

TEST(SerialPty, BytesAreExactPeerToPort) {
  Pty pty;
  ASSERT_TRUE(pty.open());
  SerialPort port;
  ASSERT_EQ(port.open(pty.name), Status::Ok) << port.last_error().message;
  const std::vector<std::uint8_t> in = all_byte_values();
  ASSERT_EQ(::write(pty.master, in.data(), in.size()), static_cast<ssize_t>(in.size()));
  EXPECT_EQ(read_n(port.native_handle(), in.size()), in) << "raw input: no ICRNL, no IXON, no ISIG";
}

TEST(SerialPty, ReadGetsThePeersBytesWithoutBlocking) {
  Pty pty;
  ASSERT_TRUE(pty.open());
  SerialPort port;
  ASSERT_EQ(port.open(pty.name), Status::Ok) << port.last_error().message;
  std::uint8_t buf[512];
  const auto none = port.read(buf);
  EXPECT_EQ(none.status, Status::Ok) << "nothing arrived is not an error";
  EXPECT_EQ(none.got, 0U);
  const std::vector<std::uint8_t> in = all_byte_values();
  ASSERT_EQ(::write(pty.master, in.data(), in.size()), static_cast<ssize_t>(in.size()));
  std::vector<std::uint8_t> got;
  for (int i = 0; i < 200 && got.size() < in.size(); ++i) {
    pollfd p{port.native_handle(), POLLIN, 10};
    (void)poll(&p, 1, 10);
    const auto r = port.read(buf);
    ASSERT_EQ(r.status, Status::Ok) << port.last_error().message;
    got.insert(got.end(), buf, buf + r.got);
  }
  EXPECT_EQ(got, in);
  EXPECT_EQ(port.counters().bytes_read, in.size());
  EXPECT_EQ(port.read(buf).got, 0U) << "drained";
  pty.close_master();
  EXPECT_EQ(port.read(buf).status, Status::Disconnected) << "a closed peer reads as a disconnect";
  EXPECT_FALSE(port.is_open());
}

TEST(SerialPty, FullQueueGivesShortWritesAndNothingIsLost) {
  Pty pty;
  ASSERT_TRUE(pty.open());
  SerialPort port;
  ASSERT_EQ(port.open(pty.name), Status::Ok) << port.last_error().message;
  std::vector<std::uint8_t> chunk(1000);
  for (std::size_t i = 0; i < chunk.size(); ++i) chunk[i] = static_cast<std::uint8_t>(i * 7 + 1);
  std::size_t accepted = 0;
  bool saw_short = false;
  std::vector<std::uint8_t> expected;
  for (int i = 0; i < 2000 && !saw_short; ++i) {  // the peer does not read: the queue fills up
    const auto r = port.write(chunk);
    ASSERT_TRUE(r.status == Status::Ok || r.status == Status::ShortWrite) << port.last_error().message;
    expected.insert(expected.end(), chunk.begin(), chunk.begin() + static_cast<std::ptrdiff_t>(r.written));
    accepted += r.written;
    if (r.status == Status::ShortWrite) {
      saw_short = true;
      EXPECT_LT(r.written, chunk.size());
    }
  }
  ASSERT_TRUE(saw_short) << "a pty queue is finite; " << accepted << " bytes accepted without a short write";
  EXPECT_GE(port.counters().short_writes, 1U);
  EXPECT_TRUE(port.is_open()) << "a full queue is not a disconnect";
  EXPECT_EQ(read_n(pty.master, accepted), expected);
}

TEST(SerialPty, ClosedPeerIsReportedAsDisconnected) {
  Pty pty;
  ASSERT_TRUE(pty.open());
  SerialPort port;
  ASSERT_EQ(port.open(pty.name), Status::Ok) << port.last_error().message;
  const std::uint8_t hello[] = {'h', 'i', '\n'};
  ASSERT_EQ(port.write(hello).status, Status::Ok);
  pty.close_master();
  const auto r = port.write(hello);
  EXPECT_EQ(r.status, Status::Disconnected);
  EXPECT_EQ(r.written, 0U);
  EXPECT_FALSE(port.is_open()) << "the fd is closed after a disconnect";
  EXPECT_EQ(port.last_error().status, Status::Disconnected);
  const std::string msg = port.last_error().message;
  EXPECT_NE(msg.find(pty.name), std::string::npos) << msg;
  EXPECT_EQ(port.write(hello).status, Status::Disconnected) << "stays disconnected until reopen()";
  EXPECT_EQ(port.counters().disconnects, 1U);
}

TEST(SerialPty, ReopenAfterTheDeviceDisappearsAndComesBack) {
  ahrs::test::TempDir dir;
  ASSERT_TRUE(dir.ok());
  const std::string link = dir.path("ttyUSB-test");
  Pty first;
  ASSERT_TRUE(first.open());
  ASSERT_EQ(symlink(first.name.c_str(), link.c_str()), 0);
  SerialPort port;
  ASSERT_EQ(port.open(link, 57600), Status::Ok) << port.last_error().message;
  const std::uint8_t a[] = {0x00, 0xFF, 'A'};
  ASSERT_EQ(port.write(a).status, Status::Ok);
  EXPECT_EQ(read_n(first.master, 3), std::vector<std::uint8_t>(a, a + 3));

  // "Unplug": the peer goes away and the device node disappears.
  first.close_master();
  EXPECT_EQ(port.write(a).status, Status::Disconnected);
  ASSERT_EQ(unlink(link.c_str()), 0);
  EXPECT_EQ(port.reopen(), Status::NotFound);
  const std::string msg = port.last_error().message;
  EXPECT_NE(msg.find(link), std::string::npos) << msg;
  EXPECT_NE(msg.find(std::strerror(ENOENT)), std::string::npos) << msg;
  EXPECT_EQ(port.write(a).status, Status::Disconnected);

  // "Plug in again": a new device appears at the same path.
  Pty second;
  ASSERT_TRUE(second.open());
  ASSERT_EQ(symlink(second.name.c_str(), link.c_str()), 0);
  ASSERT_EQ(port.reopen(), Status::Ok) << port.last_error().message;
  EXPECT_TRUE(port.is_open());
  termios t{};
  ASSERT_EQ(tcgetattr(port.native_handle(), &t), 0);
  EXPECT_EQ(cfgetospeed(&t), static_cast<speed_t>(B57600)) << "same baud after reopen";
  EXPECT_EQ(t.c_lflag & ICANON, 0U) << "raw again after reopen";
  const std::uint8_t b[] = {'B', 0x0D, 0x0A};
  ASSERT_EQ(port.write(b).status, Status::Ok);
  EXPECT_EQ(read_n(second.master, 3), std::vector<std::uint8_t>(b, b + 3));
  EXPECT_EQ(port.counters().reopens, 1U);
}

}  // namespace
