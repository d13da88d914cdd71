// FileSink (buffered/unbuffered, append/truncate, flush, reopen after logrotate, write errors
// keep the bytes), StdoutSink on a pipe (exact bytes, short write when full, reader gone =
// Disconnected), and open_sink's choice of backend.
#include "ahrs/hal/linux/file_sinks.hpp"

#include <gtest/gtest.h>

#include <cerrno>
#include <csignal>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <fcntl.h>
#include <pty.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "ahrs/hal/linux/open_sink.hpp"
#include "hal_test_util.hpp"

namespace {

using ahrs::hal::FileMode;
using ahrs::hal::FileSink;
using ahrs::hal::SinkKind;
using ahrs::hal::Status;
using ahrs::hal::StdoutSink;
using ahrs::test::read_all;

std::span<const std::uint8_t> bytes(const std::string& s) {
  return {reinterpret_cast<const std::uint8_t*>(s.data()), s.size()};
}

std::string pattern(std::size_t n) {
  std::string s(n, '\0');
  for (std::size_t i = 0; i < n; ++i) s[i] = static_cast<char>((i * 31 + 7) & 0xFF);
  return s;
}

TEST(FileSink, BufferedWritesAppearOnFlush) {
  ahrs::test::TempDir dir;
  ASSERT_TRUE(dir.ok());
  const std::string p = dir.path("out.txt");
  FileSink sink;
  ASSERT_EQ(sink.open(p, FileMode::Truncate), Status::Ok) << sink.last_error().message;
  const auto r = sink.write(bytes("line 1\n"));
  EXPECT_EQ(r.status, Status::Ok);
  EXPECT_EQ(r.written, 7U);
  EXPECT_EQ(sink.buffered_bytes(), 7U);
  EXPECT_EQ(read_all(p), "") << "buffered until flush";
  ASSERT_EQ(sink.flush(), Status::Ok);
  EXPECT_EQ(sink.buffered_bytes(), 0U);
  EXPECT_EQ(read_all(p), "line 1\n");
}

TEST(FileSink, LargeWritesKeepEveryByteInOrder) {
  ahrs::test::TempDir dir;
  const std::string p = dir.path("big.bin");
  const std::string data = pattern(3 * FileSink::kBufferBytes + 123);
  {
    FileSink sink;
    ASSERT_EQ(sink.open(p), Status::Ok);
    // Odd-sized pieces across the buffer boundary, then one write bigger than the buffer.
    std::size_t off = 0;
    for (std::size_t n : {1U, 4095U, 1U, 1000U}) {
      ASSERT_EQ(sink.write(bytes(data.substr(off, n))).written, n);
      off += n;
    }
    const auto r = sink.write(bytes(data.substr(off)));
    EXPECT_EQ(r.status, Status::Ok);
    EXPECT_EQ(r.written, data.size() - off);
  }  // the destructor flushes
  EXPECT_EQ(read_all(p), data);
}

TEST(FileSink, UnbufferedWritesGoStraightThrough) {
  ahrs::test::TempDir dir;
  const std::string p = dir.path("u.txt");
  FileSink sink;
  ASSERT_EQ(sink.open(p, FileMode::Truncate, false), Status::Ok);
  ASSERT_EQ(sink.write(bytes("abc")).status, Status::Ok);
  EXPECT_EQ(sink.buffered_bytes(), 0U);
  EXPECT_EQ(read_all(p), "abc");
}

TEST(FileSink, AppendKeepsAndTruncateReplaces) {
  ahrs::test::TempDir dir;
  const std::string p = dir.path("a.txt");
  ahrs::test::write_all(p, "old\n");
  {
    FileSink sink;
    ASSERT_EQ(sink.open(p, FileMode::Append), Status::Ok);
    ASSERT_EQ(sink.write(bytes("new\n")).status, Status::Ok);
  }
  EXPECT_EQ(read_all(p), "old\nnew\n");
  {
    FileSink sink;
    ASSERT_EQ(sink.open(p, FileMode::Truncate), Status::Ok);
    ASSERT_EQ(sink.write(bytes("only\n")).status, Status::Ok);
  }
  EXPECT_EQ(read_all(p), "only\n");
}

TEST(FileSink, ReopenAfterLogrotateStartsANewFileAndLosesNothing) {
  ahrs::test::TempDir dir;
  const std::string p = dir.path("ahrs.log");
  FileSink sink;
  ASSERT_EQ(sink.open(p, FileMode::Truncate), Status::Ok);
  ASSERT_EQ(sink.write(bytes("before\n")).status, Status::Ok);
  // logrotate renames the file, then signals the program, which calls reopen().
  std::filesystem::rename(p, p + ".1");
  ASSERT_EQ(sink.write(bytes("pending\n")).status, Status::Ok);  // still buffered for the old file
  ASSERT_EQ(sink.reopen(), Status::Ok) << sink.last_error().message;
  ASSERT_EQ(sink.write(bytes("after\n")).status, Status::Ok);
  ASSERT_EQ(sink.flush(), Status::Ok);
  EXPECT_EQ(read_all(p + ".1"), "before\npending\n");
  EXPECT_EQ(read_all(p), "after\n");
  // A truncating sink's reopen appends: it must not wipe what it wrote.
  ASSERT_EQ(sink.reopen(), Status::Ok);
  ASSERT_EQ(sink.write(bytes("again\n")).status, Status::Ok);
  ASSERT_EQ(sink.flush(), Status::Ok);
  EXPECT_EQ(read_all(p), "after\nagain\n");
}

TEST(FileSink, ReopenWhenTheFolderIsGoneFails) {
  ahrs::test::TempDir dir;
  const std::string sub = dir.path("sub");
  std::filesystem::create_directory(sub);
  FileSink sink;
  ASSERT_EQ(sink.open(sub + "/x.log"), Status::Ok);
  std::filesystem::remove_all(sub);
  EXPECT_EQ(sink.reopen(), Status::NotFound);
  EXPECT_NE(std::string(sink.last_error().message).find(sub + "/x.log"), std::string::npos);
}

TEST(FileSink, WriteErrorsAreReportedAndTheBytesKept) {
  // /dev/full: every write fails with ENOSPC.
  FileSink sink;
  ASSERT_EQ(sink.open("/dev/full", FileMode::Append, false), Status::Ok) << sink.last_error().message;
  const auto r = sink.write(bytes("xyz"));
  EXPECT_EQ(r.status, Status::IoError);
  const std::string msg = sink.last_error().message;
  EXPECT_NE(msg.find("/dev/full"), std::string::npos) << msg;
  EXPECT_NE(msg.find(std::strerror(ENOSPC)), std::string::npos) << msg;
  EXPECT_EQ(sink.buffered_bytes(), 3U) << "the refused bytes stay buffered for a later flush";
  EXPECT_EQ(sink.flush(), Status::IoError);
  EXPECT_EQ(sink.buffered_bytes(), 3U);

  FileSink buffered;
  ASSERT_EQ(buffered.open("/dev/full"), Status::Ok);
  EXPECT_EQ(buffered.write(bytes("abc")).status, Status::Ok);
  EXPECT_EQ(buffered.flush(), Status::IoError);
  EXPECT_EQ(buffered.buffered_bytes(), 3U);
  // A full buffer that cannot be written out stops taking bytes and says how many it took.
  const std::string big(FileSink::kBufferBytes, 'q');
  const auto r2 = buffered.write(bytes(big));
  EXPECT_EQ(r2.status, Status::IoError);
  EXPECT_EQ(r2.written, FileSink::kBufferBytes - 3);
  EXPECT_EQ(buffered.buffered_bytes(), FileSink::kBufferBytes);
}

TEST(FileSink, DevNullIsAcceptedAsAFile) {
  FileSink sink;
  ASSERT_EQ(sink.open("/dev/null"), Status::Ok) << sink.last_error().message;
  EXPECT_EQ(sink.write(bytes(pattern(10000))).status, Status::Ok);
  EXPECT_EQ(sink.flush(), Status::Ok);
}

std::string drain(int fd);

TEST(FileSink, AFifoWithoutAReaderFailsAtOnceInsteadOfBlockingInOpen) {
#ifdef AHRS_TEST_UNDER_EMULATOR
  // qemu-user (aarch64, CI's arm64 stage): the forked child did not finish within the 5 s bound
  // (the non-blocking open itself is checked on the host and in the ASan build).
  GTEST_SKIP() << "qemu-user: a forked child under the emulator";
#endif
  ahrs::test::TempDir dir;
  ASSERT_TRUE(dir.ok());
  const std::string p = dir.path("fifo");
  ASSERT_EQ(::mkfifo(p.c_str(), 0600), 0) << std::strerror(errno);
  // In a child: a blocking open() would never return (bounded here by the parent's wait).
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    FileSink sink;
    const Status s = sink.open(p, FileMode::Truncate);
    const bool said = std::string(sink.last_error().message).find("FIFO") != std::string::npos;
    ::_exit(s == Status::Disconnected && sink.is_fifo() && sink.last_error().errno_value == ENXIO && said
                ? 0
                : 1);
  }
  int st = 0;
  pid_t done = 0;
  for (int i = 0; i < 500 && done == 0; ++i) {  // up to 5 s
    done = ::waitpid(child, &st, WNOHANG);
    if (done == 0) ::usleep(10'000);
  }
  if (done == 0) {
    ::kill(child, SIGKILL);
    (void)::waitpid(child, &st, 0);
    FAIL() << "open() of a FIFO without a reader blocked for 5 s";
  }
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 0) << "expected Disconnected, is_fifo(), ENXIO and a message naming the FIFO";
}

TEST(FileSink, AFifoIsWrittenThroughAndAFullOneKeepsTheBytesUntilTheReaderTakesThem) {
  ahrs::test::TempDir dir;
  ASSERT_TRUE(dir.ok());
  const std::string p = dir.path("fifo");
  ASSERT_EQ(::mkfifo(p.c_str(), 0600), 0) << std::strerror(errno);
  const int r = ::open(p.c_str(), O_RDONLY | O_NONBLOCK);
  ASSERT_GE(r, 0);
  FileSink sink;
  ASSERT_EQ(sink.open(p, FileMode::Truncate), Status::Ok) << sink.last_error().message;
  EXPECT_TRUE(sink.is_fifo());
  const auto w = sink.write(bytes("line 1\n"));
  EXPECT_EQ(w.status, Status::Ok);
  std::string got = drain(r);
  EXPECT_EQ(got, "line 1\n") << "written through, not buffered";
  // Fill the pipe: a ShortWrite, never a failure, every accepted byte kept in order.
  const std::string chunk = pattern(1000);
  std::string accepted;
  bool saw_short = false;
  for (int i = 0; i < 10000 && !saw_short; ++i) {
    const auto wr = sink.write(bytes(chunk));
    ASSERT_TRUE(wr.status == Status::Ok || wr.status == Status::ShortWrite) << sink.last_error().message;
    accepted += chunk.substr(0, wr.written);
    saw_short = wr.status == Status::ShortWrite;
  }
  ASSERT_TRUE(saw_short);
  EXPECT_GT(sink.pending_bytes(), 0u) << "the refused rest of the message is kept";
  EXPECT_EQ(sink.wait_writable(10'000'000), Status::Timeout) << "nobody reads: the wait ends at its timeout";
  got = drain(r);
  EXPECT_EQ(sink.wait_writable(10'000'000), Status::Ok);
  for (int i = 0; i < 1000 && sink.pending_bytes() > 0; ++i) {
    (void)sink.flush();
    got += drain(r);
  }
  EXPECT_EQ(sink.pending_bytes(), 0u);
  EXPECT_EQ(got, accepted) << "exactly the bytes reported as taken, in order";
  ::close(r);
}

TEST(FileSink, BytesAFullDeviceRefusedArePendingNotWritten) {
  FileSink sink;
  ASSERT_EQ(sink.open("/dev/full"), Status::Ok);
  EXPECT_EQ(sink.write(bytes("abc")).status, Status::Ok);
  EXPECT_EQ(sink.flush(), Status::IoError);
  EXPECT_EQ(sink.pending_bytes(), 3u) << "accepted, never written: the loop counts them as dropped";
}

// ---- StdoutSink ---------------------------------------------------------------------------

struct Pipe {
  int r = -1, w = -1;
  Pipe() {
    int fds[2];
    if (pipe(fds) == 0) {
      r = fds[0];
      w = fds[1];
    }
  }
  ~Pipe() {
    if (r >= 0) ::close(r);
    if (w >= 0) ::close(w);
  }
};

std::string drain(int fd) {
  const int fl = fcntl(fd, F_GETFL);
  fcntl(fd, F_SETFL, fl | O_NONBLOCK);
  std::string s;
  char buf[4096];
  ssize_t n;
  while ((n = ::read(fd, buf, sizeof buf)) > 0) s.append(buf, static_cast<std::size_t>(n));
  return s;
}

TEST(StdoutSink, WritesExactBytesToItsFd) {
  Pipe p;
  ASSERT_GE(p.w, 0);
  StdoutSink sink(p.w);
  const std::string data = pattern(3000);
  const auto r = sink.write(bytes(data));
  EXPECT_EQ(r.status, Status::Ok);
  EXPECT_EQ(r.written, data.size());
  EXPECT_EQ(drain(p.r), data);
}

TEST(StdoutSink, FullPipeGivesAShortWriteInsteadOfBlocking) {
  Pipe p;
  ASSERT_GE(p.w, 0);
  StdoutSink sink(p.w);
  const std::string chunk = pattern(1000);
  std::string accepted;
  bool saw_short = false;
  for (int i = 0; i < 10000 && !saw_short; ++i) {
    const auto r = sink.write(bytes(chunk));
    ASSERT_TRUE(r.status == Status::Ok || r.status == Status::ShortWrite);
    accepted += chunk.substr(0, r.written);
    saw_short = r.status == Status::ShortWrite;
  }
  ASSERT_TRUE(saw_short);
  EXPECT_TRUE(sink.is_open());
  EXPECT_EQ(drain(p.r), accepted) << "exactly the bytes reported as written";
}

TEST(StdoutSink, ReaderGoneIsDisconnected) {
  std::signal(SIGPIPE, SIG_IGN);  // as the firmware does
  Pipe p;
  ASSERT_GE(p.w, 0);
  StdoutSink sink(p.w);
  ::close(p.r);
  p.r = -1;
  const auto r = sink.write(bytes("x"));
  EXPECT_EQ(r.status, Status::Disconnected);
  EXPECT_EQ(r.written, 0U);
  EXPECT_FALSE(sink.is_open());
  EXPECT_EQ(sink.reopen(), Status::Disconnected) << "the pipe is still broken";
  StdoutSink bad(9999);
  EXPECT_EQ(bad.reopen(), Status::Disconnected);
  EXPECT_NE(std::string(bad.last_error().message).find("fd 9999"), std::string::npos);
}

// ---- open_sink ----------------------------------------------------------------------------

TEST(OpenSink, ChoosesStdoutSerialOrFile) {
  ahrs::test::TempDir dir;
  {
    auto s = ahrs::hal::open_sink("-");
    EXPECT_EQ(s.status, Status::Ok);
    EXPECT_EQ(s.kind, SinkKind::Stdout);
    EXPECT_NE(dynamic_cast<StdoutSink*>(s.sink.get()), nullptr);
  }
  {
    const std::string p = dir.path("rec.csv");
    auto s = ahrs::hal::open_sink(p);
    ASSERT_EQ(s.status, Status::Ok) << s.error.message;
    EXPECT_EQ(s.kind, SinkKind::File);
    ASSERT_NE(s.sink, nullptr);
    EXPECT_EQ(s.sink->write(bytes("q")).status, Status::Ok);
    EXPECT_EQ(s.sink->flush(), Status::Ok);
    EXPECT_EQ(read_all(p), "q");
  }
  {
    int m = -1, sl = -1;
    char name[128] = {};
    ASSERT_EQ(openpty(&m, &sl, name, nullptr, nullptr), 0);
    ahrs::hal::SinkOptions opt;
    opt.baud = 230400;
    auto s = ahrs::hal::open_sink(name, opt);
    ASSERT_EQ(s.status, Status::Ok) << s.error.message;
    EXPECT_EQ(s.kind, SinkKind::Serial);
    EXPECT_TRUE(s.sink->is_open());
    s.sink.reset();
    ::close(m);
    ::close(sl);
  }
  {
    auto s = ahrs::hal::open_sink("/dev/null");
    EXPECT_EQ(s.status, Status::Ok) << s.error.message;
    EXPECT_EQ(s.kind, SinkKind::File) << "a character device that is not a tty";
  }
}

TEST(OpenSink, MissingDevicePathIsASerialPortNotANewFile) {
  const std::string p = "/dev/ttyAHRS-missing-42";
  auto s = ahrs::hal::open_sink(p);
  EXPECT_EQ(s.status, Status::NotFound);
  EXPECT_EQ(s.kind, SinkKind::Serial);
  EXPECT_EQ(s.sink, nullptr);
  EXPECT_NE(std::string(s.error.message).find(p), std::string::npos) << s.error.message;
  EXPECT_FALSE(std::filesystem::exists(p));
}

TEST(OpenSink, DirectoryFails) {
  ahrs::test::TempDir dir;
  auto s = ahrs::hal::open_sink(dir.path());
  EXPECT_EQ(s.status, Status::WrongDevice);
  EXPECT_EQ(s.sink, nullptr);
  EXPECT_NE(std::string(s.error.message).find(dir.path()), std::string::npos);
  auto e = ahrs::hal::open_sink("");
  EXPECT_EQ(e.status, Status::InvalidArgument);
}

}  // namespace
