// The live view of `ahrs run --web ADDR:PORT`: an HTTP server (cpp-httplib, its own threads) beside
// the loop, never inside it. It reads the loop's ReportSlot (a seqlock: the loop never waits for it)
// and pushes one JSON frame per push period to each browser over Server-Sent Events (/events); it
// serves the page's files from one folder and three.js from Debian's libjs-three under /three/.
//
// A browser that stops reading holds only its own server thread: its writes time out and its
// stream is closed; the loop does not notice. Requests are bounded: GET/HEAD only, no body (413
// above max_payload), URI and header lines as cpp-httplib's limits (8 KiB), only regular files
// inside the folders (a path with a `..` segment, also %2e%2e-encoded, is refused with 403).
// Connections are bounded too (slow clients, "slowloris"): a request's header must arrive whole
// within header_timeout_ms of its first byte (else 408, closed), a connection without a request
// for idle_timeout_ms is closed, one client address holds at most max_connections_per_address
// connections (one more closes its slowest, see evict_after_ms) and all clients max_connections
// (threads started as needed); more get 503 at once.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "ahrs/firmware/run/report_slot.hpp"

namespace ahrs::firmware::run {

struct WebOptions {
  std::string host = "127.0.0.1";  // a literal IPv4/IPv6 address (parse_listen_address)
  std::uint16_t port = 8080;       // 0 = a free port chosen by the system (port() tells which)
  std::string root;                // the page's folder (index.html, app.js, style.css)
  std::string three_dir = "/usr/share/javascript/three";  // Debian's libjs-three
  std::string info_json = "{}";    // /api/info: what the run is (device, rates, estimator)
  int push_period_ms = 40;         // frames per stream: 25 Hz
  int max_streams = 10;            // /events at once; more get 503
  int write_timeout_ms = 2000;     // a client that takes nothing for this long is dropped
  int read_timeout_ms = 5000;      // a request (its header, then any read) that sends nothing for this long
  int header_timeout_ms = 5000;    // a request header not whole this long after its first byte: 408, closed
  int idle_timeout_ms =
      2000;  // a connection without a request for this long is closed (also before its first)
  // Connections from one client address at once (a browser opens 6 per server; behind an ssh -L
  // tunnel every viewer is 127.0.0.1). One more closes that address's connection that has waited
  // longest for its request header, when that is evict_after_ms or more; else it gets 503 at once.
  int max_connections_per_address = 12;
  int evict_after_ms = 1000;
  // Connections served at once, each its thread (8 MiB stacks, locked too under --mlockall); more
  // get 503 at once.
  int max_connections = 24;
  int send_buffer = 65536;         // SO_SNDBUF of each connection (bounds what a stalled client holds)
  std::size_t max_payload = 1024;  // request bodies above this: 413
};

struct WebStats {
  std::uint64_t requests = 0;         // HTTP requests handled (any status)
  std::uint64_t streams_opened = 0;   // /events streams started
  std::uint64_t streams_refused = 0;  // /events refused: max_streams open
  std::uint64_t streams_dropped = 0;  // streams closed because a write failed or timed out (client gone or stalled)
  std::uint64_t streams_open = 0;     // open now
  std::uint64_t frames_sent = 0;      // frames written to streams
  std::uint64_t refused = 0;          // 403 / 404 / 405 / 413 answers
  std::uint64_t connections_refused_address = 0;  // 503 at once: max_connections_per_address open
  std::uint64_t connections_refused_busy = 0;     // 503 at once: max_connections open
  std::uint64_t header_timeouts = 0;  // requests whose header did not arrive within header_timeout_ms (408)
  std::uint64_t idle_closed = 0;      // connections closed after idle_timeout_ms without a request
  std::uint64_t evicted = 0;          // connections closed to make room for another of their address
  std::uint64_t connections_open = 0;  // admitted and not closed yet (now)
};

// True when this build has the server (cpp-httplib found at configure time).
[[nodiscard]] bool web_available() noexcept;

// The page's folder: `given` if not empty; else <exe>/../share/ahrs/web (installed), else the
// source tree's firmware/web (a build-tree binary). "" with `err` set when none has index.html.
[[nodiscard]] std::string find_web_root(const std::string& given, std::string& err);

// One frame as the page reads it (JSON object, one line). Allocates (server threads only).
[[nodiscard]] std::string live_frame_json(const LiveFrame& f, std::uint32_t seq);

class WebServer {
 public:
  WebServer();
  ~WebServer();  // stop()
  WebServer(const WebServer&) = delete;
  WebServer& operator=(const WebServer&) = delete;

  // Binds, then serves in background threads until stop(). "" or the error (bind failure with
  // errno text, a missing folder or three.js).
  [[nodiscard]] std::string start(const WebOptions& opt, const ReportSlot& slot);
  void stop() noexcept;
  [[nodiscard]] int port() const noexcept;
  [[nodiscard]] WebStats stats() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ahrs::firmware::run
