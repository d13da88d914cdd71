// The live view's HTTP server (cpp-httplib): the page, three.js, /api/info and the /events stream
// of LiveFrames read from the loop's seqlock slot. Runs in its own threads; allocates freely.
#include "ahrs/firmware/run/web_server.hpp"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <climits>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>
#include <functional>
#include <iterator>
#include <list>
#include <map>
#include <mutex>
#include <thread>
#include <vector>

#if AHRS_HAVE_WEB
#include <httplib.h>
#endif

namespace ahrs::firmware::run {

namespace {

constexpr double kRadToDeg = 57.29577951308232;

// A JSON number, or null for a non-finite value (JSON has no NaN).
void num(std::string& o, double v, int decimals) {
  if (!std::isfinite(v)) {
    o += "null";
    return;
  }
  char b[40];
  std::snprintf(b, sizeof b, "%.*f", decimals, v);
  o += b;
}
void vec(std::string& o, const core::Vec3f& v, double scale, int decimals) {
  o += '[';
  for (std::size_t i = 0; i < 3; ++i) {
    if (i) o += ',';
    num(o, static_cast<double>(v[i]) * scale, decimals);
  }
  o += ']';
}
void key(std::string& o, const char* k) {
  o += ",\"";
  o += k;
  o += "\":";
}
void u64(std::string& o, const char* k, std::uint64_t v) {
  key(o, k);
  o += std::to_string(v);
}

std::string realpath_of(const std::string& p) {
  char buf[PATH_MAX];
  return ::realpath(p.c_str(), buf) != nullptr ? std::string(buf) : std::string();
}

bool is_regular(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

}  // namespace

// The online magnetometer fit (0: off; 1 collecting, 2 consistent, 3 candidate, 4 accepted) and,
// when on, its quality signals.
void mag_learn_json(std::string& o, const LiveFrame& f) {
  u64(o, "mag_learn", f.mag_learn);
  if (f.mag_learn == 0) return;
  key(o, "mag_learn_coverage");
  num(o, static_cast<double>(f.mag_learn_coverage), 3);
  key(o, "mag_learn_residual");
  num(o, static_cast<double>(f.mag_learn_residual_uT), 2);
  key(o, "mag_learn_field");
  num(o, static_cast<double>(f.mag_learn_field_uT), 2);
  key(o, "mag_learn_dip");
  num(o, static_cast<double>(f.mag_learn_dip_deg), 2);
  key(o, "mag_learn_age");
  num(o, static_cast<double>(f.mag_learn_age_s), 1);
}

std::string live_frame_json(const LiveFrame& f, std::uint32_t seq) {
  const core::AttitudeReport& r = f.report;
  std::string o;
  o.reserve(900);
  o += "{\"seq\":";
  o += std::to_string(seq / 2u);
  key(o, "t");
  num(o, static_cast<double>(r.t_ns) * 1e-9, 4);
  key(o, "init");
  o += r.initialising ? "true" : "false";
  key(o, "valid");  // core::attitude_valid(): false while initialising, frozen or the gyro invalid
  o += core::attitude_valid(r.est_flags) ? "true" : "false";
  key(o, "heading_valid");
  o += core::heading_valid(r.est_flags) ? "true" : "false";
  key(o, "q_ned");
  o += '[';
  for (std::size_t i = 0; i < 4; ++i) {
    if (i) o += ',';
    num(o, static_cast<double>(r.q_ned[i]), 6);
  }
  o += ']';
  key(o, "rpy");
  vec(o, r.rpy_rad, kRadToDeg, 3);
  key(o, "heading");
  num(o, static_cast<double>(r.heading_deg), 3);
  key(o, "rate");
  vec(o, r.rate_rads, kRadToDeg, 3);
  key(o, "acc");
  vec(o, r.acc_ms2, 1.0, 3);
  key(o, "mag");
  vec(o, r.mag_uT, 1.0, 2);
  key(o, "bias");
  vec(o, r.gyro_bias_rads, kRadToDeg, 4);
  key(o, "dip");
  num(o, static_cast<double>(r.mag_dip_deg), 2);
  key(o, "field");
  num(o, static_cast<double>(r.mag_norm_uT), 2);
  key(o, "temp");
  num(o, static_cast<double>(r.temp_degC), 2);
  key(o, "mag_age");
  num(o, static_cast<double>(r.mag_age_s), 2);
  u64(o, "est", r.est_flags);
  u64(o, "imu", r.sample_flags);
  u64(o, "samples", f.samples);
  key(o, "span");
  num(o, static_cast<double>(f.span_ns) * 1e-9, 4);
  u64(o, "missed", f.missed_events);
  u64(o, "late", f.late_events);
  u64(o, "gaps", f.gaps);
  u64(o, "read_failures", f.read_failures);
  u64(o, "bus_errors", f.bus_errors);
  u64(o, "drdy_missed_driver", f.drdy_missed_driver);
  u64(o, "resets", f.resets);
  u64(o, "mag_overflows", f.mag_overflows);
  u64(o, "mag_used", f.mag_used);
  u64(o, "mag_rejected", f.mag_rejected);
  u64(o, "outputs", f.outputs);
  u64(o, "bytes_dropped", f.bytes_dropped);
  mag_learn_json(o, f);
  // Per output (--output / [[output]] order; /api/info's "outputs" has their labels).
  key(o, "out");
  o += '[';
  for (std::uint32_t i = 0; i < f.n_outputs && i < f.per_output.size(); ++i) {
    const LiveOutput& l = f.per_output[i];
    o += i ? ",{\"bytes\":" : "{\"bytes\":";
    o += std::to_string(l.bytes);
    u64(o, "messages", l.messages);
    u64(o, "dropped", l.dropped);
    u64(o, "clients", l.clients);
    u64(o, "slow", l.clients_dropped);
    o += '}';
  }
  o += ']';
  o += '}';
  return o;
}

std::string find_web_root(const std::string& given, std::string& err) {
  auto has_page = [](const std::string& d) { return is_regular(d + "/index.html"); };
  if (!given.empty()) {
    if (has_page(given)) return given;
    err = "web root " + given + ": no index.html there (the page's folder: firmware/web in the source tree, "
          "/usr/share/ahrs/web when installed)";
    return {};
  }
  std::string tried;
  char exe[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (n > 0) {
    exe[n] = '\0';
    std::string dir(exe);
    if (const auto slash = dir.rfind('/'); slash != std::string::npos) dir.resize(slash);
    const std::string installed = dir + "/../share/ahrs/web";
    if (has_page(installed)) return realpath_of(installed);
    tried = installed;
  }
#ifdef AHRS_WEB_SOURCE_DIR
  if (has_page(AHRS_WEB_SOURCE_DIR)) return AHRS_WEB_SOURCE_DIR;
  tried += std::string(tried.empty() ? "" : ", ") + AHRS_WEB_SOURCE_DIR;
#endif
  err = "the live view's page was not found (looked in " + tried + "); give its folder with --web-root DIR";
  return {};
}

#if AHRS_HAVE_WEB

bool web_available() noexcept { return true; }

namespace {

const char* mime_of(const std::string& path) {
  const auto dot = path.rfind('.');
  const std::string ext = dot == std::string::npos ? std::string() : path.substr(dot + 1);
  if (ext == "html") return "text/html; charset=utf-8";
  if (ext == "js" || ext == "mjs") return "text/javascript; charset=utf-8";
  if (ext == "css") return "text/css; charset=utf-8";
  if (ext == "png") return "image/png";
  if (ext == "svg") return "image/svg+xml";
  if (ext == "json") return "application/json";
  return "application/octet-stream";
}

// A request path (decoded by httplib: %2e%2e is already "..") that may name a file: '/'-separated
// segments of [A-Za-z0-9._-], none of them "." or "..". 0 = fine, else the HTTP status to answer.
int check_path(const std::string& p) {
  if (p.empty() || p[0] != '/' || p.size() > 256) return 404;
  std::size_t start = 1;
  while (start <= p.size()) {
    std::size_t end = p.find('/', start);
    if (end == std::string::npos) end = p.size();
    const std::string seg = p.substr(start, end - start);
    if (seg == ".." || seg == ".") return 403;
    for (char c : seg)
      if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-')) return 404;
    start = end + 1;
  }
  return 0;
}

// Probes a bind of host:port for the errno of a failure (httplib only says false).
std::string bind_error(const std::string& host, int port) {
  const bool v6 = host.find(':') != std::string::npos;
  const int fd = ::socket(v6 ? AF_INET6 : AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return std::string("socket: ") + std::strerror(errno);
  int yes = 1;
  (void)::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  int rc = -1;
  if (v6) {
    sockaddr_in6 a{};
    a.sin6_family = AF_INET6;
    a.sin6_port = htons(static_cast<std::uint16_t>(port));
    if (::inet_pton(AF_INET6, host.c_str(), &a.sin6_addr) == 1) rc = ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  } else {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    if (::inet_pton(AF_INET, host.c_str(), &a.sin_addr) == 1) rc = ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  }
  const int e = errno;
  ::close(fd);
  if (rc == 0) return "cannot listen (the address is usable now: another program took it in between?)";
  return std::string("cannot listen: ") + std::strerror(e) +
         (e == EADDRINUSE ? " (another program uses the port: choose another)"
          : e == EACCES   ? " (ports below 1024 need CAP_NET_BIND_SERVICE: choose one above 1023)"
          : e == EADDRNOTAVAIL ? " (not an address of this machine)" : "");
}

// ---- connections: a header deadline, an idle timeout, a limit per address and in all --------------
//
// cpp-httplib's read timeout bounds each recv(), not a request: a client that sends one byte a
// second keeps a server thread for as long as it likes, and its fixed thread pool is then taken
// by a dozen of them. GuardedServer serves each connection itself (process_and_close_socket,
// over a Stream of its own) and hands each request to httplib's process_request(): the request
// header must arrive whole within header_timeout_ms of its first byte (else 408 and closed), a
// connection without a request for idle_timeout_ms is closed, and the connections of one client
// address and of all clients are limited (more get 503 at once). GrowingPool starts threads as
// connections need them, up to max_connections, and refuses beyond that in the accepting
// thread (a 503 written without waiting), so that slow clients never queue the others.

constexpr int kSliceMs = 100;  // waits are cut into slices of this length to notice stop()

// Set by GrowingPool while it runs a connection's job in the accepting thread: refuse it at once.
thread_local bool t_refuse_busy = false;

class GrowingPool final : public httplib::TaskQueue {
 public:
  explicit GrowingPool(std::size_t max_threads) : max_(max_threads > 0 ? max_threads : 1) {}
  ~GrowingPool() override = default;

  void enqueue(std::function<void()> fn) override {
    std::unique_lock<std::mutex> lock(m_);
    if (busy_ + jobs_.size() >= max_) {
      lock.unlock();
      t_refuse_busy = true;  // the job only answers 503 and closes: no wait in this thread
      fn();
      t_refuse_busy = false;
      return;
    }
    if (idle_ <= jobs_.size() && threads_.size() < max_) {
      try {
        threads_.emplace_back([this] { work(); });
        ++idle_;                         // under the lock: the new thread counts as idle until it takes a job
      } catch (const std::exception&) {  // no thread (memory, RLIMIT_NPROC): refused, never thrown on
        if (idle_ <= jobs_.size()) {
          lock.unlock();
          t_refuse_busy = true;
          fn();
          t_refuse_busy = false;
          return;
        }
      }
    }
    jobs_.push_back(std::move(fn));
    lock.unlock();
    cv_.notify_one();
  }

  void shutdown() override {
    {
      std::lock_guard<std::mutex> lock(m_);
      stop_ = true;
    }
    cv_.notify_all();
    for (std::thread& t : threads_) t.join();
  }

 private:
  void work() {
    std::unique_lock<std::mutex> lock(m_);
    for (;;) {
      cv_.wait(lock, [this] { return stop_ || !jobs_.empty(); });
      if (jobs_.empty()) {
        --idle_;
        return;
      }
      std::function<void()> fn = std::move(jobs_.front());
      jobs_.pop_front();
      --idle_;
      ++busy_;
      lock.unlock();
      fn();
      lock.lock();
      --busy_;
      ++idle_;
    }
  }

  const std::size_t max_;
  std::mutex m_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> jobs_;
  std::vector<std::thread> threads_;
  std::size_t busy_ = 0, idle_ = 0;
  bool stop_ = false;
};

using SteadyClock = std::chrono::steady_clock;

int ms_until(SteadyClock::time_point t) {
  const auto d = std::chrono::duration_cast<std::chrono::milliseconds>(t - SteadyClock::now()).count();
  return d <= 0 ? 0 : d > INT_MAX ? INT_MAX : static_cast<int>(d);
}

// One connection's socket as httplib reads and writes it, with the request header's deadline.
class GuardedStream final : public httplib::Stream {
 public:
  GuardedStream(int sock, int read_timeout_ms, int write_timeout_ms, const std::atomic<bool>& stopping)
      : sock_(sock), read_ms_(read_timeout_ms), write_ms_(write_timeout_ms), stopping_(stopping) {}

  // A request starts (its first byte is there or buffered): its header is due by `deadline`.
  void start_request(SteadyClock::time_point deadline) {
    deadline_ = deadline;
    in_header_ = true;
  }
  void header_done() { in_header_ = false; }
  // False when the last request's header did not parse (httplib answered 400 / 414 or nothing).
  [[nodiscard]] bool header_parsed() const { return !in_header_; }
  [[nodiscard]] bool expired() const { return expired_; }
  [[nodiscard]] bool has_buffered() const { return off_ < len_; }

  // Waits up to `ms` for bytes (or the peer closing): true when there are some to read.
  bool wait_readable(int ms) {
    if (has_buffered()) return true;
    const auto end = SteadyClock::now() + std::chrono::milliseconds(ms);
    for (;;) {
      if (stopping_.load()) return false;
      const int left = ms_until(end);
      pollfd p{sock_, POLLIN, 0};
      const int r = ::poll(&p, 1, std::min(left, kSliceMs));
      if (r > 0) return true;
      if (r < 0 && errno != EINTR) return false;
      if (left == 0) return false;
    }
  }

  bool is_readable() const override { return has_buffered() || wait_fd(POLLIN, read_ms_); }
  bool is_writable() const override { return !expired_ && wait_fd(POLLOUT, write_ms_); }

  ssize_t read(char* ptr, size_t size) override {
    if (!has_buffered()) {
      if (expired_) return -1;
      if (!wait_for_bytes()) return -1;
      ssize_t n;
      do {
        n = ::recv(sock_, buf_, sizeof buf_, 0);
      } while (n < 0 && errno == EINTR);
      if (n <= 0) return n;
      off_ = 0;
      len_ = static_cast<std::size_t>(n);
    }
    const std::size_t k = std::min(size, len_ - off_);
    std::memcpy(ptr, buf_ + off_, k);
    off_ += k;
    return static_cast<ssize_t>(k);
  }

  ssize_t write(const char* ptr, size_t size) override {
    if (expired_ || !wait_fd(POLLOUT, write_ms_)) return -1;
    ssize_t n;
    do {
      n = ::send(sock_, ptr, size, MSG_NOSIGNAL);
    } while (n < 0 && errno == EINTR);
    return n;
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override { name_of(true, ip, port); }
  void get_local_ip_and_port(std::string& ip, int& port) const override { name_of(false, ip, port); }
  socket_t socket() const override { return sock_; }

 private:
  // Bytes to read within the read timeout and, in a request header, before its deadline.
  bool wait_for_bytes() {
    const auto end = SteadyClock::now() + std::chrono::milliseconds(read_ms_);
    for (;;) {
      if (stopping_.load()) return false;
      int left = ms_until(end);
      if (in_header_) {
        const int to_deadline = ms_until(deadline_);
        if (to_deadline == 0) {
          expired_ = true;  // nothing more is read or written: the connection gets its 408
          return false;
        }
        left = std::min(left, to_deadline);
      }
      pollfd p{sock_, POLLIN, 0};
      const int r = ::poll(&p, 1, std::min(left, kSliceMs));
      if (r > 0) return true;
      if (r < 0 && errno != EINTR) return false;
      if (ms_until(end) == 0) return false;
    }
  }

  bool wait_fd(short events, int ms) const {
    const auto end = SteadyClock::now() + std::chrono::milliseconds(ms);
    for (;;) {
      if (stopping_.load()) return false;
      const int left = ms_until(end);
      pollfd p{sock_, events, 0};
      const int r = ::poll(&p, 1, std::min(left, kSliceMs));
      if (r > 0) return (p.revents & (POLLERR | POLLNVAL)) == 0 || (p.revents & events) != 0;
      if (r < 0 && errno != EINTR) return false;
      if (left == 0) return false;
    }
  }

  void name_of(bool peer, std::string& ip, int& port) const {
    sockaddr_storage a{};
    socklen_t len = sizeof a;
    const int rc = peer ? ::getpeername(sock_, reinterpret_cast<sockaddr*>(&a), &len)
                        : ::getsockname(sock_, reinterpret_cast<sockaddr*>(&a), &len);
    char host[NI_MAXHOST], serv[NI_MAXSERV];
    if (rc != 0 || ::getnameinfo(reinterpret_cast<sockaddr*>(&a), len, host, sizeof host, serv, sizeof serv,
                                 NI_NUMERICHOST | NI_NUMERICSERV) != 0) {
      ip.clear();
      port = 0;
      return;
    }
    ip = host;
    port = static_cast<int>(std::strtol(serv, nullptr, 10));  // NI_NUMERICSERV: digits only
  }

  int sock_;
  int read_ms_, write_ms_;
  const std::atomic<bool>& stopping_;
  SteadyClock::time_point deadline_{};
  bool in_header_ = false;
  bool expired_ = false;
  char buf_[4096] = {};
  std::size_t off_ = 0, len_ = 0;
};

// What GuardedServer counts (the WebStats fields of the connections).
struct ConnectionCounters {
  std::atomic<std::uint64_t> refused_address{0}, refused_busy{0}, header_timeouts{0}, idle_closed{0},
      evicted{0}, open{0};
};

class GuardedServer final : public httplib::Server {
 public:
  GuardedServer(const WebOptions& opt, const std::atomic<bool>& stopping, ConnectionCounters& counters)
      : opt_(opt), stopping_(stopping), counters_(counters) {}

  // httplib listens with a backlog of 5: a burst of connections (a page load, slow clients) then
  // has its handshakes dropped and retried by the clients' TCP timers, seconds late. listen()
  // again on the bound socket sets a longer queue (Linux).
  void raise_backlog(int n) {
    const int fd = svr_sock_.load();
    if (fd != INVALID_SOCKET) (void)::listen(fd, n);
  }

 private:
  // A short answer without waiting (the client may be the slow one): what it sent is discarded.
  static void answer_and_close(int sock, const char* status, const char* why) {
    char msg[256];
    const int n =
        std::snprintf(msg, sizeof msg,
                      "HTTP/1.1 %s\r\nContent-Type: text/plain; charset=utf-8\r\nContent-Length: %zu\r\n"
                      "Connection: close\r\nRetry-After: 5\r\n\r\n%s\n",
                      status, std::strlen(why) + 1, why);
    if (n > 0) (void)::send(sock, msg, static_cast<std::size_t>(n), MSG_NOSIGNAL | MSG_DONTWAIT);
    char sink[4096];
    while (::recv(sock, sink, sizeof sink, MSG_DONTWAIT) > 0) {
    }
    (void)::shutdown(sock, SHUT_RDWR);
    (void)::close(sock);
  }

  static std::string peer_address(int sock) {
    sockaddr_storage a{};
    socklen_t len = sizeof a;
    char host[NI_MAXHOST];
    if (::getpeername(sock, reinterpret_cast<sockaddr*>(&a), &len) != 0 ||
        ::getnameinfo(reinterpret_cast<sockaddr*>(&a), len, host, sizeof host, nullptr, 0, NI_NUMERICHOST) !=
            0)
      return "?";
    return host;
  }

  bool process_and_close_socket(socket_t sock) override {
    if (t_refuse_busy) {
      ++counters_.refused_busy;
      answer_and_close(sock, "503 Service Unavailable", "the live view serves as many connections as it can");
      return false;
    }
    const std::string who = peer_address(sock);
    std::list<Conn>::iterator self;
    bool admitted = false;
    {
      std::lock_guard<std::mutex> lock(m_);
      int& n = per_address_[who];
      admitted = n < opt_.max_connections_per_address || evict_slowest(who);
      if (admitted) {
        ++n;
        self = conns_.insert(conns_.end(), Conn{sock, who, true, SteadyClock::now()});
        ++counters_.open;
      } else if (n == 0) {
        per_address_.erase(who);
      }
    }
    if (!admitted) {
      ++counters_.refused_address;
      answer_and_close(sock, "503 Service Unavailable", "too many connections from this address");
      return false;
    }
    const bool ret = serve(sock, self);
    {
      std::lock_guard<std::mutex> lock(m_);
      conns_.erase(self);
      --counters_.open;
      if (--per_address_[who] <= 0) per_address_.erase(who);
    }
    (void)::shutdown(sock, SHUT_RDWR);
    (void)::close(sock);
    return ret;
  }

  // One connection of the registry: waiting = no request header yet (idle, or arriving).
  struct Conn {
    int fd;
    std::string address;
    bool waiting;
    SteadyClock::time_point since;  // when it started waiting
  };

  // Under m_: the connection of `who` that has waited longest for its request header, if that is
  // at least evict_after_ms, is shut down (its thread then ends it) to make room: a slow client
  // never keeps a prompt one of the same address (behind an ssh tunnel: every viewer) out.
  bool evict_slowest(const std::string& who) {
    const auto now = SteadyClock::now();
    Conn* victim = nullptr;
    for (Conn& c : conns_)
      if (c.address == who && c.waiting && now - c.since >= std::chrono::milliseconds(opt_.evict_after_ms) &&
          (victim == nullptr || c.since < victim->since))
        victim = &c;
    if (victim == nullptr) return false;
    victim->waiting = false;  // chosen once
    (void)::shutdown(victim->fd, SHUT_RDWR);
    ++counters_.evicted;
    return true;
  }

  void set_waiting(std::list<Conn>::iterator c, bool waiting) {
    std::lock_guard<std::mutex> lock(m_);
    c->waiting = waiting;
    if (waiting) c->since = SteadyClock::now();
  }

  // The connection's requests (keep-alive), each with its header deadline; idle ones are closed.
  bool serve(int sock, std::list<Conn>::iterator self) {
    GuardedStream strm(sock, opt_.read_timeout_ms, opt_.write_timeout_ms, stopping_);
    bool ret = false;
    for (std::size_t count = keep_alive_max_count_; count > 0 && !stopping_.load(); --count) {
      if (count != keep_alive_max_count_)
        set_waiting(self, true);  // the next request of a keep-alive connection
      if (!strm.wait_readable(opt_.idle_timeout_ms)) {
        if (!stopping_.load()) ++counters_.idle_closed;
        break;
      }
      strm.start_request(SteadyClock::now() + std::chrono::milliseconds(opt_.header_timeout_ms));
      bool closed = false;
      ret = process_request(strm, count == 1, closed, [this, &strm, self](httplib::Request&) {
        strm.header_done();
        set_waiting(self, false);
      });
      if (strm.expired()) {
        ++counters_.header_timeouts;
        char msg[] = "HTTP/1.1 408 Request Timeout\r\nContent-Length: 0\r\nConnection: close\r\n\r\n";
        (void)::send(sock, msg, sizeof msg - 1, MSG_NOSIGNAL | MSG_DONTWAIT);
        return false;
      }
      if (!ret || closed || !strm.header_parsed()) break;  // a malformed request ends the connection
    }
    return ret;
  }

  const WebOptions& opt_;
  const std::atomic<bool>& stopping_;
  ConnectionCounters& counters_;
  std::mutex m_;
  std::map<std::string, int> per_address_;
  std::list<Conn> conns_;  // every admitted connection (m_)
};

}  // namespace

struct WebServer::Impl {
  ConnectionCounters conns;
  std::atomic<bool> stopping{false};
  WebOptions opt;
  GuardedServer svr{opt, stopping, conns};
  std::thread thread;
  const ReportSlot* slot = nullptr;
  std::string root_real, three_real;
  int port = -1;
  std::atomic<std::uint64_t> requests{0}, opened{0}, refused_streams{0}, dropped{0}, open{0}, frames{0}, refused{0};

  // Reads `dir`/`rel` when it resolves to a regular file inside `dir_real`; false otherwise.
  static bool read_inside(const std::string& dir_real, const std::string& rel, std::string& body) {
    const std::string real = realpath_of(dir_real + "/" + rel);
    if (real.empty() || real.compare(0, dir_real.size() + 1, dir_real + "/") != 0 || !is_regular(real)) return false;
    std::ifstream in(real, std::ios::binary);
    if (!in) return false;
    body.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    return static_cast<bool>(in) || in.eof();
  }

  void refuse(httplib::Response& res, int status, const char* why) {
    ++refused;
    res.status = status;
    res.set_content(std::string(why) + "\n", "text/plain; charset=utf-8");
  }

  void file(const httplib::Request& req, httplib::Response& res) {
    const std::string& p = req.path;
    if (const int bad = check_path(p); bad != 0) return refuse(res, bad, bad == 403 ? "forbidden path" : "not found");
    std::string body;
    bool ok = false;
    if (p == "/") ok = read_inside(root_real, "index.html", body);
    else if (p.rfind("/three/", 0) == 0) ok = read_inside(three_real, p.substr(7), body);
    else ok = read_inside(root_real, p.substr(1), body);
    if (!ok) return refuse(res, 404, "not found");
    res.set_header("Cache-Control", "no-cache");
    res.set_content(body, mime_of(p == "/" ? std::string("index.html") : p));
  }

  void events(httplib::Response& res) {
    // one place taken atomically: two requests at once cannot both get the last one
    if (open.fetch_add(1) >= static_cast<std::uint64_t>(opt.max_streams)) {
      --open;
      ++refused_streams;
      res.status = 503;
      res.set_header("Retry-After", "5");
      res.set_content("too many live view clients\n", "text/plain; charset=utf-8");
      return;
    }
    ++opened;
    res.set_header("Cache-Control", "no-store");
    res.set_header("X-Accel-Buffering", "no");
    const auto period = std::chrono::milliseconds(opt.push_period_ms);
    std::uint32_t last = 0;
    int idle = 0;
    // An absolute schedule (steady clock): one frame per period on average, whatever a write took.
    auto next = std::chrono::steady_clock::now();
    res.set_chunked_content_provider(
        "text/event-stream",
        [this, period, last, idle, next](std::size_t, httplib::DataSink& sink) mutable -> bool {
          if (stopping.load()) {
            sink.done();
            return true;
          }
          next += period;
          const auto now = std::chrono::steady_clock::now();
          if (next < now) next = now;  // behind (a slow client): no burst to catch up
          std::this_thread::sleep_until(next);
          LiveFrame f;
          std::uint32_t seq = 0;
          std::string msg;
          const bool frame = slot->read(f, seq) && seq != last;
          if (frame) {
            last = seq;
            idle = 0;
            msg = "data: " + live_frame_json(f, seq) + "\n\n";
          } else if (++idle * opt.push_period_ms >= 1000) {
            idle = 0;
            msg = ": no new frame\n\n";  // a comment: keeps checking that the client is there
          }
          if (msg.empty()) return true;
          if (!sink.write(msg.data(), msg.size())) {
            ++dropped;
            return false;
          }
          if (frame) ++frames;
          return true;
        },
        [this](bool) { --open; });
  }

  void setup() {
    // A thread per connection, started as connections come (GrowingPool), at most max_connections
    // (and never fewer than the streams and two more for the page and /api). Their stacks stay glibc's 8 MiB:
    // httplib parses a Range header with std::regex, recursively, and an 8 KiB one (its longest
    // header line) needs 3-4 MiB of stack on x86-64 (tested by RefusesAbsurdRequestsAndStaysUp).
    const std::size_t threads = static_cast<std::size_t>(std::max(opt.max_connections, opt.max_streams + 2));
    svr.new_task_queue = [threads] { return new GrowingPool(threads); };
    const long wt_ms = opt.write_timeout_ms;
    const int sndbuf = opt.send_buffer;
    // SO_REUSEADDR (a restart binds again at once) but not httplib's default SO_REUSEPORT (a second
    // program on the same port must fail, not share it); SO_SNDTIMEO bounds every send of the
    // accepted sockets and SO_SNDBUF what each holds (Linux copies both from the listening socket),
    // so a stalled client's thread never blocks for longer than the write timeout.
    svr.set_socket_options([wt_ms, sndbuf](int s) {
      int yes = 1;
      (void)::setsockopt(s, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
      if (sndbuf > 0) (void)::setsockopt(s, SOL_SOCKET, SO_SNDBUF, &sndbuf, sizeof sndbuf);
      timeval tv{};
      tv.tv_sec = wt_ms / 1000;
      tv.tv_usec = static_cast<suseconds_t>((wt_ms % 1000) * 1000);
      (void)::setsockopt(s, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
    });
    svr.set_payload_max_length(opt.max_payload);
    svr.set_keep_alive_max_count(20);  // requests per connection (GuardedServer::serve)
    // read, header and idle timeouts: opt (GuardedStream), not httplib's per-recv ones
    svr.set_write_timeout(opt.write_timeout_ms / 1000, (opt.write_timeout_ms % 1000) * 1000);
    // Files are served here, before httplib's routing: its routes are regular expressions, and a
    // catch-all one would run std::regex (recursive) over any path a client sends.
    svr.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
      ++requests;
      if (req.path.size() > 512) {
        refuse(res, 414, "path too long");
        return httplib::Server::HandlerResponse::Handled;
      }
      if (req.method != "GET" && req.method != "HEAD") {
        res.set_header("Allow", "GET, HEAD");
        refuse(res, 405, "only GET and HEAD");
        return httplib::Server::HandlerResponse::Handled;
      }
      if (req.headers.size() > 64) {
        refuse(res, 431, "too many header fields");
        return httplib::Server::HandlerResponse::Handled;
      }
      // A body is never needed: refused whatever its length (httplib refuses lengths above
      // max_payload itself, for the routes that read one).
      const std::string length = req.get_header_value("Content-Length");
      if (!req.body.empty() || req.has_header("Transfer-Encoding") || (!length.empty() && length != "0")) {
        refuse(res, 413, "no request body is accepted");
        return httplib::Server::HandlerResponse::Handled;
      }
      if (req.path == "/events" || req.path.rfind("/api/", 0) == 0) return httplib::Server::HandlerResponse::Unhandled;
      file(req, res);
      return httplib::Server::HandlerResponse::Handled;
    });
    svr.Get("/events", [this](const httplib::Request&, httplib::Response& res) { events(res); });
    svr.Get("/api/info", [this](const httplib::Request&, httplib::Response& res) {
      res.set_header("Cache-Control", "no-store");
      res.set_content(opt.info_json, "application/json");
    });
    svr.Get("/api/frame", [this](const httplib::Request&, httplib::Response& res) {
      LiveFrame f;
      std::uint32_t seq = 0;
      res.set_header("Cache-Control", "no-store");
      if (!slot->read(f, seq)) return refuse(res, 503, "no frame yet");
      res.set_content(live_frame_json(f, seq), "application/json");
    });
    svr.set_exception_handler([this](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
      refuse(res, 500, "internal error");
    });
  }
};

WebServer::WebServer() : impl_(std::make_unique<Impl>()) {}
WebServer::~WebServer() { stop(); }

std::string WebServer::start(const WebOptions& opt, const ReportSlot& slot) {
  Impl& m = *impl_;
  if (m.thread.joinable()) return "the web server is running already";
  m.opt = opt;
  m.slot = &slot;
  m.root_real = realpath_of(opt.root);
  if (m.root_real.empty() || !is_regular(m.root_real + "/index.html"))
    return "web root " + opt.root + ": no index.html there";
  m.three_real = realpath_of(opt.three_dir);
  if (m.three_real.empty() || !is_regular(m.three_real + "/three.min.js"))
    return "three.js not found: " + opt.three_dir + "/three.min.js (install the Debian package libjs-three)";
  m.setup();
  if (opt.port == 0) {
    m.port = m.svr.bind_to_any_port(opt.host);
    if (m.port <= 0) return opt.host + ":0: " + bind_error(opt.host, 0);
  } else {
    if (!m.svr.bind_to_port(opt.host, opt.port)) return opt.host + ":" + std::to_string(opt.port) + ": " + bind_error(opt.host, opt.port);
    m.port = opt.port;
  }
  m.svr.raise_backlog(128);
  m.thread = std::thread([&m] { (void)m.svr.listen_after_bind(); });
  // Serving before start() returns: a stop() that came before listen_after_bind() set it running
  // would not stop it.
  for (int i = 0; i < 2000 && !m.svr.is_running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  if (!m.svr.is_running()) {
    m.svr.stop();
    return "the web server did not start";
  }
  return {};
}

void WebServer::stop() noexcept {
  Impl& m = *impl_;
  if (!m.thread.joinable()) return;
  m.stopping = true;
  m.svr.stop();
  m.thread.join();
}

int WebServer::port() const noexcept { return impl_->port; }

WebStats WebServer::stats() const noexcept {
  const Impl& m = *impl_;
  WebStats s;
  s.requests = m.requests.load();
  s.streams_opened = m.opened.load();
  s.streams_refused = m.refused_streams.load();
  s.streams_dropped = m.dropped.load();
  s.streams_open = m.open.load();
  s.frames_sent = m.frames.load();
  s.refused = m.refused.load();
  s.connections_refused_address = m.conns.refused_address.load();
  s.connections_refused_busy = m.conns.refused_busy.load();
  s.header_timeouts = m.conns.header_timeouts.load();
  s.idle_closed = m.conns.idle_closed.load();
  s.evicted = m.conns.evicted.load();
  s.connections_open = m.conns.open.load();
  return s;
}

#else  // built without cpp-httplib

bool web_available() noexcept { return false; }

struct WebServer::Impl {};
WebServer::WebServer() : impl_(std::make_unique<Impl>()) {}
WebServer::~WebServer() = default;
std::string WebServer::start(const WebOptions&, const ReportSlot&) {
  return "the live view is not in this build (cpp-httplib was not found when it was configured: install "
         "libcpp-httplib-dev for the target and configure again)";
}
void WebServer::stop() noexcept {}
int WebServer::port() const noexcept { return -1; }
WebStats WebServer::stats() const noexcept { return {}; }

#endif

}  // namespace ahrs::firmware::run
