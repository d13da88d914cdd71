// A recording that cannot be written (file size limit: EFBIG, like a full disk's ENOSPC; /dev/full):
// the writers keep whole lines, count written and dropped rows, and the loop reports the first
// failure at once and goes on (or stops by RecordErrorPolicy::Stop). No root needed: RLIMIT_FSIZE
// with SIGXFSZ ignored stands in for a small disk.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/firmware/io/csv_writers.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "test_support.hpp"

using namespace ahrs;
using namespace ahrs::firmware;

namespace {

// Files of this process may not grow past `bytes` while it lives; writes past it fail with EFBIG.
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    old_handler_ = std::signal(SIGXFSZ, SIG_IGN);
    getrlimit(RLIMIT_FSIZE, &old_);
    rlimit r = old_;
    r.rlim_cur = bytes;
    ok_ = setrlimit(RLIMIT_FSIZE, &r) == 0;
  }
  ~FileSizeLimit() { lift(); }
  void lift() {
    if (!ok_) return;
    setrlimit(RLIMIT_FSIZE, &old_);
    std::signal(SIGXFSZ, old_handler_);
    ok_ = false;
  }
  bool ok() const { return ok_; }

 private:
  rlimit old_{};
  void (*old_handler_)(int) = SIG_DFL;
  bool ok_ = false;
};

std::string tmp_path(const std::string& name) {
  return ::testing::TempDir() + "/rec_errors_" + std::to_string(::getpid()) + "_" + name;
}

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

core::Vec3f v3(float a, float b, float c) { return {a, b, c}; }

}  // namespace

TEST(CsvOutput, AFileThatCannotGrowKeepsWholeLinesAndCountsEveryRow) {
  const std::string path = tmp_path("full.csv");
  io::ReplayCsvWriter w;
  std::string err;
  std::size_t refused = 0, allocs = 0;
  {
    FileSizeLimit limit(10000);
    ASSERT_TRUE(limit.ok());
    ASSERT_TRUE(w.open(path, false, err)) << err;
    ASSERT_TRUE(w.metadata("rate_hz", "200"));
    ASSERT_TRUE(w.header());
    test::HeapGuard guard;
    for (int i = 0; i < 1000; ++i)
      if (!w.write_row(0.005 * i, v3(0.1f, -0.2f, 0.3f), v3(0.0f, 0.0f, 9.80665f), v3(20.0f, 1.0f, -40.0f), 1u))
        ++refused;
    if (!w.flush()) ++refused;
    allocs = guard.allocations();
    EXPECT_TRUE(w.close()) << "flush() left nothing to lose";
  }
  EXPECT_EQ(allocs, 0u) << "heap inside write_row while writes fail";
  EXPECT_GT(refused, 0u);
  EXPECT_EQ(w.error_number(), EFBIG);
  EXPECT_GT(w.write_failures(), 0u);
  EXPECT_GT(w.rows_written(), 10u);
  EXPECT_EQ(w.rows_written() + w.rows_dropped(), 1000u);
  EXPECT_EQ(w.rows_pending(), 0u);
  EXPECT_FALSE(w.torn());
  const std::string text = read_all(path);
  ASSERT_FALSE(text.empty());
  EXPECT_LE(text.size(), 10000u);
  EXPECT_EQ(text.back(), '\n') << "the file ends mid-line";
  io::ReplayData d;
  ASSERT_TRUE(io::read_replay_csv(path, d, err)) << err;
  ASSERT_EQ(d.rows.size(), w.rows_written()) << "rows_written() is what the file holds";
  for (std::size_t i = 0; i < d.rows.size(); ++i) ASSERT_DOUBLE_EQ(d.rows[i].t_s, 0.005 * static_cast<double>(i));
  std::filesystem::remove(path);
}

TEST(CsvOutput, AGzNameIsWrittenGzipWithoutHeapPerRowAndReadsBack) {
  const std::string path = tmp_path("rec.csv.gz");
  io::ReplayCsvWriter w;
  std::string err;
  ASSERT_TRUE(w.open(path, false, err)) << err;
  EXPECT_TRUE(w.compressed());
  ASSERT_TRUE(w.metadata("rate_hz", "200"));
  ASSERT_TRUE(w.header());
  std::size_t allocs = 0;
  {
    test::HeapGuard guard;
    for (int i = 0; i < 5000; ++i)
      ASSERT_TRUE(w.write_row(0.005 * i, v3(0.1f, -0.2f, 0.3f), v3(0.0f, 0.0f, 9.80665f),
                              v3(20.0f, 1.0f, -40.0f), 1u));
    ASSERT_TRUE(w.flush());
    allocs = guard.allocations();
  }
  ASSERT_TRUE(w.close());
  EXPECT_EQ(allocs, 0u) << "heap inside write_row / flush of a .gz file";
  EXPECT_EQ(w.rows_written(), 5000u);
  const std::string bytes = read_all(path);
  ASSERT_GE(bytes.size(), 2u);
  EXPECT_EQ(static_cast<unsigned char>(bytes[0]), 0x1fu) << "not gzip";
  EXPECT_EQ(static_cast<unsigned char>(bytes[1]), 0x8bu) << "not gzip";
  io::ReplayData d;
  ASSERT_TRUE(io::read_replay_csv(path, d, err)) << err;
  ASSERT_EQ(d.rows.size(), 5000u);
  for (std::size_t i = 0; i < d.rows.size(); ++i)
    ASSERT_DOUBLE_EQ(d.rows[i].t_s, 0.005 * static_cast<double>(i));
  std::filesystem::remove(path);
}

TEST(CsvOutput, AGzFileThatCannotGrowIsCutAfterItsLastWholeBlockAndSaysSo) {
  const std::string path = tmp_path("full.csv.gz");
  io::ReplayCsvWriter w;
  std::string err;
  {
    FileSizeLimit limit(6000);
    ASSERT_TRUE(limit.ok());
    ASSERT_TRUE(w.open(path, false, err)) << err;
    ASSERT_TRUE(w.header());
    for (int i = 0; i < 5000; ++i)
      (void)w.write_row(0.005 * i, v3(0.1f * static_cast<float>(i % 7), -0.2f, 0.3f),
                        v3(0.0f, 0.0f, 9.80665f), v3(20.0f, 1.0f, -40.0f), 1u);
    EXPECT_FALSE(w.close());
  }
  EXPECT_EQ(w.error_number(), EFBIG);
  EXPECT_TRUE(w.torn()) << "a cut .gz stream takes nothing more";
  EXPECT_TRUE(w.compressed());
  EXPECT_GT(w.rows_written(), 10u);
  EXPECT_EQ(w.rows_written() + w.rows_dropped(), 5000u);
  EXPECT_LE(read_all(path).size(), 6000u);
  std::filesystem::remove(path);
}

TEST(CsvOutput, WritingGoesOnWhenTheFileHasRoomAgain) {
  const std::string path = tmp_path("resume.csv");
  io::EstimateCsvWriter w;
  std::string err;
  core::Output o;
  o.q = {1.0f, 0.0f, 0.0f, 0.0f};
  {
    FileSizeLimit limit(8000);
    ASSERT_TRUE(limit.ok());
    ASSERT_TRUE(w.open(path, err)) << err;
    ASSERT_TRUE(w.header());
    for (int i = 0; i < 300; ++i) (void)w.write_row(0.01 * i, o);
    EXPECT_FALSE(w.flush());
    EXPECT_GT(w.rows_dropped(), 0u);
    limit.lift();
    for (int i = 300; i < 600; ++i) EXPECT_TRUE(w.write_row(0.01 * i, o)) << i;
  }
  EXPECT_TRUE(w.close());
  EXPECT_EQ(w.rows_written() + w.rows_dropped(), 600u);
  std::ifstream in(path);
  std::string line, last;
  std::size_t rows = 0;
  bool header = false;
  while (std::getline(in, line)) {
    if (line.rfind("t_s,", 0) == 0) {
      header = true;
      continue;
    }
    ASSERT_EQ(std::count(line.begin(), line.end(), ','), 15) << "a torn row: " << line;
    ++rows;
    last = line;
  }
  EXPECT_TRUE(header);
  EXPECT_EQ(rows, w.rows_written());
  EXPECT_EQ(last.rfind("5.990000000,", 0), 0u) << last;
  std::filesystem::remove(path);
}

TEST(CsvOutput, ADeviceWithNoSpaceFailsAtTheHeaderWithItsErrno) {
  if (!std::filesystem::exists("/dev/full")) GTEST_SKIP() << "no /dev/full";
  io::ReplayCsvWriter w;
  std::string err;
  ASSERT_TRUE(w.open("/dev/full", false, err)) << err;
  ASSERT_TRUE(w.metadata("rate_hz", "200"));
  EXPECT_FALSE(w.header()) << "the header is written at once: start-up sees the failure";
  EXPECT_EQ(w.error_number(), ENOSPC);
  EXPECT_FALSE(w.write_row(0.0, v3(0, 0, 0), v3(0, 0, 9.8f), v3(1, 2, 3), 0u));
  EXPECT_EQ(w.rows_written(), 0u);
  EXPECT_EQ(w.rows_dropped(), 1u);
  EXPECT_TRUE(w.close()) << "nothing pending";
}

// ---- the loop --------------------------------------------------------------------------------
namespace {
constexpr std::int64_t kPeriod = 5'000'000;  // 200 Hz

class TickDrdy final : public hal::DataReady {
 public:
  explicit TickDrdy(hal::VirtualClock& c) : clock_(c) {}
  hal::Status wait(std::int64_t, hal::DataReadyEvent& ev) noexcept override {
    t_ += kPeriod;
    clock_.set(t_);
    ev = {};
    ev.timestamp_ns = t_;
    return hal::Status::Ok;
  }
  const hal::ErrorInfo& last_error() const noexcept override { return err_; }

 private:
  hal::VirtualClock& clock_;
  std::int64_t t_ = 1'000'000'000;
  hal::ErrorInfo err_{};
};

class RestingImu final : public run::ImuSource {
 public:
  explicit RestingImu(std::uint64_t n) : n_(n) {}
  hal::Status read(const hal::DataReadyEvent& ev, drivers::ImuSample& out) noexcept override {
    if (i_ >= n_) {
      done_ = true;
      return hal::Status::NoData;
    }
    ++i_;
    out = {};
    out.t_ns = ev.timestamp_ns;
    out.acc_ms2 = {0.0f, 0.0f, 9.81f};
    out.mag_uT = {20.0f, 0.0f, -40.0f};
    out.flags = drivers::kSampleMagFresh;
    return hal::Status::Ok;
  }
  bool finished() const noexcept override { return done_; }
  drivers::HealthCounters health() const noexcept override { return {}; }
  const char* last_error() const noexcept override { return ""; }

 private:
  std::uint64_t n_, i_ = 0;
  bool done_ = false;
};

class LineSink final : public hal::ByteSink {
 public:
  hal::WriteResult write(std::span<const std::uint8_t> b) noexcept override {
    for (auto c : b) lines += c == '\n';
    return {hal::Status::Ok, b.size()};
  }
  hal::Status reopen() noexcept override { return hal::Status::Ok; }
  bool is_open() const noexcept override { return true; }
  const hal::ErrorInfo& last_error() const noexcept override { return err; }
  std::size_t lines = 0;
  hal::ErrorInfo err{};
};

struct LoopRun {
  run::LoopStats stats;
  std::size_t sink_lines = 0;
  std::string report;
  std::size_t allocs = 0;
};

// 2000 samples (10 s) with text telemetry, a recorder and an estimate writer on files that may not
// grow past `limit` bytes; the loop's report goes to a file that is read back.
LoopRun run_with_limit(rlim_t limit, run::RecordErrorPolicy policy, io::ReplayCsvWriter& rec,
                       io::EstimateCsvWriter& est, const std::string& rec_path, const std::string& est_path) {
  LoopRun r;
  hal::VirtualClock clock;
  TickDrdy drdy(clock);
  RestingImu imu(2000);
  core::AttitudeEstimator estimator;
  run::LoopOptions o;
  o.output_period_ns = 20'000'000;
  o.nominal_period_ns = kPeriod;
  run::RunLoop loop(o, clock, drdy, imu, estimator);
  run::EncoderSet encoders;
  const std::vector<std::string> names{"text"};
  EXPECT_EQ(encoders.create(names, run::EncoderSettings{}), "");
  loop.set_encoders(encoders.list());
  LineSink sink;
  loop.set_sink(&sink);
  std::string err;
  EXPECT_TRUE(rec.open(rec_path, false, err)) << err;
  EXPECT_TRUE(est.open(est_path, err)) << err;
  EXPECT_TRUE(rec.header());
  EXPECT_TRUE(est.header());
  loop.set_recorder(&rec);
  loop.set_estimates(&est);
  std::FILE* report = std::tmpfile();
  EXPECT_NE(report, nullptr);
  std::setvbuf(report, nullptr, _IONBF, 0);  // unbuffered, as stderr: no stdio buffer allocated
  loop.set_record_errors(policy, report);
  run::LoopSignals sig;
  {
    FileSizeLimit fs(limit);
    EXPECT_TRUE(fs.ok());
    test::HeapGuard guard;
    loop.run(sig);
    r.allocs = guard.allocations();
    (void)rec.close();
    (void)est.close();
  }
  r.stats = loop.stats();
  r.sink_lines = sink.lines;
  std::rewind(report);
  char buf[4096];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, report)) > 0) r.report.append(buf, n);
  std::fclose(report);
  return r;
}

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}
}  // namespace

TEST(RunLoop, AFullRecordingIsReportedOnceAtOnceAndTheRunAndItsTelemetryGoOn) {
  const std::string rp = tmp_path("loop_rec.csv"), ep = tmp_path("loop_est.csv");
  io::ReplayCsvWriter rec;
  io::EstimateCsvWriter est;
  const LoopRun r = run_with_limit(30000, run::RecordErrorPolicy::Continue, rec, est, rp, ep);
  io::ReplayCsvWriter rec_ok;
  io::EstimateCsvWriter est_ok;
  const LoopRun ok = run_with_limit(RLIM_INFINITY, run::RecordErrorPolicy::Continue, rec_ok, est_ok, rp + ".ok", ep + ".ok");
  EXPECT_EQ(r.allocs, 0u) << "heap inside RunLoop::run() while the recording fails";
  EXPECT_TRUE(r.stats.source_finished);
  EXPECT_FALSE(r.stats.failed);
  EXPECT_FALSE(r.stats.record_stopped);
  EXPECT_EQ(r.stats.samples, 2000u);
  EXPECT_EQ(r.stats.outputs, 500u);  // 10 s at 50 Hz
  EXPECT_EQ(r.stats.messages, ok.stats.messages);
  EXPECT_GE(ok.sink_lines, 500u);
  EXPECT_EQ(r.sink_lines, ok.sink_lines) << "attitude streams on while the recording fails";
  EXPECT_GT(r.stats.record_failures, 0u);
  // once per writer, with the path and the errno text
  EXPECT_EQ(count(r.report, "\n"), 2u) << r.report;
  EXPECT_EQ(count(r.report, "ahrs run: --record " + rp + ": write failed: File too large (EFBIG)"), 1u) << r.report;
  EXPECT_EQ(count(r.report, "ahrs run: --estimates " + ep + ": write failed: File too large (EFBIG)"), 1u) << r.report;
  EXPECT_NE(r.report.find("the run goes on"), std::string::npos) << r.report;
  for (const io::CsvOutput* w : {static_cast<const io::CsvOutput*>(&rec), static_cast<const io::CsvOutput*>(&est)}) {
    EXPECT_GT(w->rows_written(), 0u);
    EXPECT_GT(w->rows_dropped(), 0u);
    EXPECT_EQ(w->rows_written() + w->rows_dropped(), 2000u);
  }
  io::ReplayData d;
  std::string err;
  ASSERT_TRUE(io::read_replay_csv(rp, d, err)) << err;
  EXPECT_EQ(d.rows.size(), rec.rows_written());
  // The file is filled up to the limit but for less than one block and one line: the writes went on
  // to the first failure.
  const auto size = std::filesystem::file_size(rp);
  EXPECT_LE(size, 30000u);
  EXPECT_GT(size + io::CsvOutput::kBlockBytes + io::CsvOutput::kMaxLine, 30000u);
  for (const std::string& f : {rp, ep, rp + ".ok", ep + ".ok"}) std::filesystem::remove(f);
}

TEST(RunLoop, AFullRecordingEndsTheRunWhenThePolicySaysStop) {
  const std::string rp = tmp_path("stop_rec.csv"), ep = tmp_path("stop_est.csv");
  io::ReplayCsvWriter rec;
  io::EstimateCsvWriter est;
  const LoopRun r = run_with_limit(30000, run::RecordErrorPolicy::Stop, rec, est, rp, ep);
  EXPECT_TRUE(r.stats.failed);
  EXPECT_TRUE(r.stats.record_stopped);
  EXPECT_FALSE(r.stats.source_finished);
  EXPECT_LT(r.stats.samples, 2000u);
  EXPECT_GT(r.stats.samples, 100u);
  EXPECT_NE(std::string(r.stats.failure).find("recording: --"), std::string::npos) << r.stats.failure;
  EXPECT_NE(std::string(r.stats.failure).find("File too large"), std::string::npos) << r.stats.failure;
  EXPECT_EQ(count(r.report, "\n"), 1u) << r.report;
  EXPECT_NE(r.report.find("the run stops (--on-record-error stop)"), std::string::npos) << r.report;
  EXPECT_EQ(rec.rows_written() + rec.rows_dropped(), r.stats.samples);
  EXPECT_EQ(est.rows_written() + est.rows_dropped(), r.stats.samples);
  std::filesystem::remove(rp);
  std::filesystem::remove(ep);
}

TEST(RunLoop, ARecordingWithRoomReportsNothing) {
  const std::string rp = tmp_path("ok_rec.csv"), ep = tmp_path("ok_est.csv");
  io::ReplayCsvWriter rec;
  io::EstimateCsvWriter est;
  const LoopRun r = run_with_limit(RLIM_INFINITY, run::RecordErrorPolicy::Stop, rec, est, rp, ep);
  EXPECT_TRUE(r.stats.source_finished);
  EXPECT_EQ(r.stats.record_failures, 0u);
  EXPECT_EQ(r.report, "");
  EXPECT_EQ(rec.rows_written(), 2000u);
  EXPECT_EQ(est.rows_written(), 2000u);
  EXPECT_EQ(rec.rows_dropped() + est.rows_dropped(), 0u);
  std::filesystem::remove(rp);
  std::filesystem::remove(ep);
}
