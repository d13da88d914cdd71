// The live view's HTTP server (cpp-httplib): the page, three.js, /api/info and the /events stream
// of LiveFrames read from the loop's seqlock slot. Runs in its own threads; allocates freely.
#include "ahrs/firmware/run/web_server.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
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
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <thread>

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

}  // namespace

struct WebServer::Impl {
  httplib::Server svr;
  std::thread thread;
  const ReportSlot* slot = nullptr;
  WebOptions opt;
  std::string root_real, three_real;
  int port = -1;
  std::atomic<bool> stopping{false};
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
    // One thread per open stream, two more for the page and /api. Their stacks stay glibc's 8 MiB:
    // httplib parses a Range header with std::regex, recursively, and an 8 KiB one (its longest
    // header line) needs 3-4 MiB of stack on x86-64 (tested by RefusesAbsurdRequestsAndStaysUp).
    const std::size_t threads = static_cast<std::size_t>(opt.max_streams) + 2;
    svr.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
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
    svr.set_keep_alive_max_count(20);
    svr.set_keep_alive_timeout(1);
    svr.set_read_timeout(5, 0);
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
