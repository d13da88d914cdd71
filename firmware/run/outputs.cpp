#include "ahrs/firmware/run/outputs.hpp"

#include <algorithm>
#include <cinttypes>
#include <cmath>
#include <cstdio>

#include <unistd.h>

#include "ahrs/firmware/run/pipeline.hpp"
#include "ahrs/hal/linux/file_sinks.hpp"
#include "ahrs/hal/linux/net_sinks.hpp"
#include "ahrs/hal/linux/serial_port.hpp"

namespace ahrs::firmware::run {

namespace {

template <typename Sink>
std::string open_net(std::unique_ptr<Sink> s, const TransportSpec& t, RunOutput& out) {
  const hal::Status st = s->open(t.host, t.port);
  if (st != hal::Status::Ok) return s->last_error().message;
  out.sink = std::move(s);
  return {};
}

std::int64_t ns_of(double seconds) { return static_cast<std::int64_t>(std::llround(seconds * 1e9)); }

}  // namespace

std::string open_transport(const OutputSpec& spec, hal::Clock& peer_clock, RunOutput& out) {
  const TransportSpec& t = spec.to;
  out.spec = spec;
  std::string err;
  switch (t.kind) {
    case TransportKind::Udp:
      err = open_net(std::make_unique<hal::UdpSink>(), t, out);
      break;
    case TransportKind::UdpIn:
      err = open_net(std::make_unique<hal::UdpInSink>(peer_clock), t, out);
      break;
    case TransportKind::TcpIn:
      err = open_net(std::make_unique<hal::TcpServerSink>(), t, out);
      break;
    case TransportKind::Tcp:
      err = open_net(std::make_unique<hal::TcpClientSink>(), t, out);
      break;
    case TransportKind::Serial: {
      auto port = std::make_unique<hal::SerialPort>();
      if (port->open(t.path, static_cast<std::uint32_t>(t.baud)) != hal::Status::Ok) {
        err = port->last_error().message;
      } else {
        out.sink = std::move(port);
        out.tty = true;
      }
      break;
    }
    case TransportKind::File: {
      auto file = std::make_unique<hal::FileSink>();
      if (file->open(t.path, hal::FileMode::Truncate, true) != hal::Status::Ok) {
        err = file->last_error().message;
      } else {
        out.sink = std::move(file);
      }
      break;
    }
    case TransportKind::Stdout:
      out.sink = std::make_unique<hal::StdoutSink>(STDOUT_FILENO);
      break;
    case TransportKind::Path:
      err = "internal: the --serial shorthand is opened by open_sink";
      break;
  }
  if (!err.empty()) return spec.origin + " " + spec.to_text + ": " + err;
  return {};
}

std::string transport_text(const RunOutput& o) {
  const TransportSpec& t = o.spec.to;
  if ((t.kind == TransportKind::UdpIn || t.kind == TransportKind::TcpIn) && t.port == 0 && o.sink) {
    const auto* n = dynamic_cast<const hal::NetSinkBase*>(o.sink.get());
    if (n != nullptr) {
      const bool v6 = t.host.find(':') != std::string::npos;
      return std::string(to_string(t.kind)) + ":" + (v6 ? "[" + t.host + "]" : t.host) + ":" +
             std::to_string(n->local_port());
    }
  }
  return o.spec.to_text;
}

std::string attach_outputs(std::vector<std::unique_ptr<RunOutput>>& outputs, const RunConfig& cfg,
                           double sample_rate_hz, RunLoop& loop) {
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    RunOutput& o = *outputs[i];
    std::string names;
    for (const std::string& n : o.spec.protocols) names += (names.empty() ? "" : ",") + n;
    o.what = names + "@" + transport_text(o);
    o.label = "output " + std::to_string(i + 1) + " (" + o.what + ")";
    if (i == 0) continue;  // the first output is the loop's own sink (set_sink, the pipeline's encoders)
    if (std::string e = o.encoders.create(o.spec.protocols, encoder_settings(cfg)); !e.empty())
      return o.spec.origin + " " + o.spec.to_text + ": " + e;
    const double hz = std::min(o.spec.rate_hz, sample_rate_hz);
    o.channel.set(o.encoders.list(), o.sink.get(), ns_of(1.0 / hz), o.label.c_str(),
                  ns_of(cfg.reopen_backoff_min_s), ns_of(cfg.reopen_backoff_max_s), stderr);
    if (!loop.add_output(&o.channel)) return "at most " + std::to_string(kMaxOutputs) + " outputs";
  }
  return {};
}

void print_output_summary(std::FILE* o, std::size_t index, const RunOutput& out, const OutputCounters& c) {
  std::fprintf(o,
               "  output %zu       %s: %" PRIu64 " slots, %" PRIu64 " messages (%" PRIu64
               " not sent: a non-finite value), %" PRIu64 " bytes written, %" PRIu64
               " bytes dropped, %" PRIu64 " write failures, %" PRIu64 " reopens\n",
               index + 1, out.what.c_str(), c.slots, c.messages, c.suppressed, c.bytes, c.dropped,
               c.write_failures, c.reopens);
  if (out.sink != nullptr && out.sink->fanout() != nullptr)
    std::fprintf(o,
                 "                 receivers: %u now, %" PRIu64 " seen, %" PRIu64
                 " closed as slow (did not read); %" PRIu64
                 " bytes received from them (bytes written and dropped are summed over the receivers)\n",
                 static_cast<unsigned>(c.clients), c.clients_seen, c.clients_dropped, c.received);
}

}  // namespace ahrs::firmware::run
