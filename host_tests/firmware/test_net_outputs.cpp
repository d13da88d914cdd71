// Issue 21 item 1: --output / [[output]] parsing and validation, and the loop with several outputs
// on 127.0.0.1 sockets: MAVLink over udp and NMEA over a tcpin server at once (what each receiver got
// equals the counters), a reconnecting tcp client through the loop, no heap inside RunLoop::run()
// with three network outputs and a TCP client connected.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/devices.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/run/outputs.hpp"
#include "ahrs/firmware/run/pipeline.hpp"
#include "ahrs/firmware/run/telemetry.hpp"
#include "ahrs/hal/linux/linux_clock.hpp"
#include "ahrs/hal/linux/net_sinks.hpp"
#include "loopback.hpp"
#include "test_support.hpp"

using namespace ahrs;
using namespace ahrs::firmware::run;

namespace {

using test::loopback;
using test::port_of;

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

constexpr int kBigRcvBuf = 4 << 20;
int udp_bound() { return test::udp_bound(kBigRcvBuf); }
int tcp_connect(std::uint16_t port) { return test::tcp_connect(port, kBigRcvBuf); }

// Everything queued on `fd` now (the loop has ended: nothing more comes).
std::vector<std::string> drain_datagrams(int fd) {
  std::vector<std::string> out;
  char buf[2048];
  ssize_t n;
  while ((n = ::recv(fd, buf, sizeof buf, MSG_DONTWAIT)) > 0)
    out.emplace_back(buf, static_cast<std::size_t>(n));
  return out;
}
std::string drain_stream(int fd) {
  std::string out;
  char buf[65536];
  for (int idle = 0; idle < 20;) {
    const ssize_t n = ::recv(fd, buf, sizeof buf, MSG_DONTWAIT);
    if (n > 0) {
      out.append(buf, static_cast<std::size_t>(n));
      idle = 0;
    } else {
      ++idle;
      ::usleep(5000);
    }
  }
  return out;
}

// The program's set-up of `texts` on a simulated device (as start_and_run does it).
struct NetRun {
  RunConfig cfg;
  DeviceStack dev;
  std::unique_ptr<Pipeline> p;
  hal::LinuxClock peer_clock;
  std::vector<std::unique_ptr<RunOutput>> outs;

  std::string start(const std::vector<std::string>& texts, double duration_s) {
    cfg.duration_s = duration_s;
    if (std::string e = parse_device("sim-spi:synthetic", cfg.device); !e.empty()) return e;
    for (const std::string& t : texts) {
      OutputSpec o;
      if (std::string e = parse_output(t, o); !e.empty()) return e;
      o.origin = "--output";
      cfg.outputs.push_back(o);
    }
    if (std::string e = validate(cfg); !e.empty()) return e;
    if (std::string e = open_device(cfg, dev); !e.empty()) return e;
    for (const OutputSpec& spec : effective_outputs(cfg)) {
      outs.push_back(std::make_unique<RunOutput>());
      if (std::string e = open_transport(spec, peer_clock, *outs.back()); !e.empty()) return e;
    }
    p = std::make_unique<Pipeline>(cfg.estimator);
    if (std::string e = build_pipeline(cfg, dev, *p); !e.empty()) return e;
    p->loop->set_sink(outs.front()->sink.get());
    return attach_outputs(outs, cfg, dev.sample_rate_hz, *p->loop);
  }
  template <typename T>
  T& sink(std::size_t i) {
    return *dynamic_cast<T*>(outs[i]->sink.get());
  }
};

}  // namespace

TEST(OutputSpecs, EveryTransportParses) {
  OutputSpec o;
  ASSERT_EQ(parse_output("mavlink@udp:127.0.0.1:14550", o), "");
  EXPECT_EQ(o.protocols, std::vector<std::string>{"mavlink"});
  EXPECT_EQ(o.to.kind, TransportKind::Udp);
  EXPECT_EQ(o.to.host, "127.0.0.1");
  EXPECT_EQ(o.to.port, 14550);
  EXPECT_EQ(o.rate_hz, 0.0) << "the run's --output-rate";
  ASSERT_EQ(parse_output("nmea,text/10@tcpin:0.0.0.0:10110", o), "");
  EXPECT_EQ(o.protocols, (std::vector<std::string>{"nmea", "text"}));
  EXPECT_EQ(o.to.kind, TransportKind::TcpIn);
  EXPECT_EQ(o.rate_hz, 10.0);
  ASSERT_EQ(parse_output("mavlink@udpin:[::1]:0", o), "");
  EXPECT_EQ(o.to.kind, TransportKind::UdpIn);
  EXPECT_EQ(o.to.host, "::1");
  ASSERT_EQ(parse_output("nmea@tcp:localhost:2947", o), "");
  EXPECT_EQ(o.to.host, "127.0.0.1");
  ASSERT_EQ(parse_output("mavlink@serial:/dev/ttyUSB0:57600", o), "");
  EXPECT_EQ(o.to.kind, TransportKind::Serial);
  EXPECT_EQ(o.to.path, "/dev/ttyUSB0");
  EXPECT_EQ(o.to.baud, 57600);
  ASSERT_EQ(parse_output("mavlink@serial:/dev/ttyAMA0", o), "");
  EXPECT_EQ(o.to.baud, 115200);
  ASSERT_EQ(parse_output("text@file:/tmp/a@b.txt", o), "") << "a path may hold '@'";
  EXPECT_EQ(o.to.kind, TransportKind::File);
  EXPECT_EQ(o.to.path, "/tmp/a@b.txt");
  ASSERT_EQ(parse_output("text@-", o), "");
  EXPECT_EQ(o.to.kind, TransportKind::Stdout);
  ASSERT_EQ(parse_output("signalk@udp:127.0.0.1:4123", o), "")
      << "the name is known (its encoder comes later)";
}

TEST(OutputSpecs, BadAddressesPortsAndProtocolsSayWhatIsWrong) {
  OutputSpec o;
  struct Case {
    const char* text;
    const char* expect;
  };
  const Case cases[] = {
      {"mavlink", "PROTOCOLS[/RATE_HZ]@TRANSPORT"},
      {"mavlink@", "PROTOCOLS[/RATE_HZ]@TRANSPORT"},
      {"mavlonk@udp:127.0.0.1:14550", "protocol 'mavlonk' is not one of"},
      {"none@udp:127.0.0.1:14550", "none is not an output"},
      {"mavlink@udp:127.0.0.1", "expected udp:HOST:PORT"},
      {"mavlink@udp:127.0.0.1:0", "port '0' is not an integer in [1, 65535]"},
      {"mavlink@udp:127.0.0.1:65536", "port '65536'"},
      {"mavlink@udp:127.0.0.1:14x50", "port '14x50'"},
      {"mavlink@udp:ground.local:14550", "'ground.local' is not an IPv4 address"},
      {"mavlink@udp:300.1.1.1:14550", "'300.1.1.1' is not an IPv4 address"},
      {"mavlink@udp:[::g]:14550", "'::g' is not an IPv6 address"},
      {"mavlink@udp:0.0.0.0:14550", "not a destination"},
      {"nmea@tcpin:127.0.0.1:-1", "port '-1'"},
      {"nmea@tcpx:127.0.0.1:1", "unknown transport 'tcpx'"},
      {"nmea@serial:", "device path is empty"},
      {"nmea@serial:/dev/ttyS0:12345", "baud 12345 is not a supported rate"},
      {"nmea@file:", "the path is empty"},
      {"nmea/0@udp:127.0.0.1:1", "rate: 0 is out of range (0, 1000]"},
      {"nmea/fast@udp:127.0.0.1:1", "rate 'fast' is not a number"},
      {"nmea@/dev/ttyS0", "expected udp:HOST:PORT, udpin:ADDR:PORT"},
  };
  for (const Case& c : cases) {
    const std::string e = parse_output(c.text, o);
    EXPECT_TRUE(contains(e, c.expect)) << c.text << " -> " << e;
    EXPECT_TRUE(contains(e, c.text)) << "the error quotes the value: " << e;
  }
}

TEST(OutputSpecs, ConfigTablesParseWithFileLineErrors) {
  RunConfig c;
  const std::string ok =
      "[telemetry]\nrate_hz = 25\n\n[[output]]\nprotocols = [\"mavlink\"]\nto = \"udp:127.0.0.1:14550\"\n\n"
      "[[output]]\nprotocols = [\"nmea\", \"text\"]\nto = \"tcpin:127.0.0.1:10110\"\nrate_hz = 5\n";
  ASSERT_EQ(load_config_string(ok, "o.toml", c), "");
  ASSERT_EQ(c.outputs.size(), 2u);
  EXPECT_EQ(c.outputs[0].to.kind, TransportKind::Udp);
  EXPECT_EQ(c.outputs[1].protocols, (std::vector<std::string>{"nmea", "text"}));
  EXPECT_EQ(c.outputs[1].rate_hz, 5.0);
  EXPECT_TRUE(contains(c.outputs[1].origin, "o.toml:8")) << c.outputs[1].origin;
  const std::vector<OutputSpec> eff = effective_outputs(c);
  ASSERT_EQ(eff.size(), 2u);
  EXPECT_EQ(eff[0].rate_hz, 25.0) << "[telemetry] rate_hz is the default";
  EXPECT_EQ(validate(c), "");

  struct Case {
    const char* toml;
    const char* expect;
  };
  const Case bad[] = {
      {"[[output]]\nprotocols = [\"mavlink\"]\nto = \"udp:127.0.0.1:99999\"\n",
       "b.toml:3:6: output.to: transport"},
      {"[[output]]\nprotocols = [\"mavlink\"]\n", "b.toml:1:1 [[output]]: to = \"TRANSPORT\" is missing"},
      {"[[output]]\nto = \"udp:127.0.0.1:1\"\n", "protocols = [...] is missing"},
      {"[[output]]\nprotocols = [1]\nto = \"udp:127.0.0.1:1\"\n",
       "b.toml:2:13: output.protocols: expected an array"},
      {"[[output]]\nprotocols = []\nto = \"udp:127.0.0.1:1\"\n", "output.protocols: empty"},
      {"[[output]]\nprotocols = [\"nmea\"]\nto = \"udp:127.0.0.1:1\"\nport = 3\n",
       "b.toml:4:1: unknown key 'output.port'"},
      {"[[output]]\nprotocols = [\"nmea\"]\nto = \"udp:127.0.0.1:1\"\nrate_hz = 0\n",
       "output.rate_hz: 0 is out of range"},
      {"[output]\nserial = \"-\"\n[[output]]\nprotocols = [\"nmea\"]\nto = \"-\"\n", "b.toml"},
  };
  for (const Case& b : bad) {
    RunConfig d;
    const std::string e = load_config_string(b.toml, "b.toml", d);
    EXPECT_TRUE(contains(e, b.expect)) << b.toml << " -> " << e;
  }
  RunConfig d;
  ASSERT_EQ(load_config_string(
                "[[output]]\nprotocols = [\"nmea\"]\nto = \"udp:127.0.0.1:1\"\nrate_hz = 400\n", "r.toml", d),
            "");
  EXPECT_TRUE(contains(validate(d),
                       "r.toml:1:1 [[output]] udp:127.0.0.1:1: rate 400 Hz is above the sample rate 200 Hz"))
      << validate(d);
}

TEST(OutputSpecs, TheShorthandIsTheOnlyOutputWhenNoneIsListedAndSignalkIsRefusedUntilItsEncoderExists) {
  RunConfig c;
  std::vector<OutputSpec> eff = effective_outputs(c);
  ASSERT_EQ(eff.size(), 1u);
  EXPECT_EQ(eff[0].to.kind, TransportKind::Path);
  EXPECT_EQ(eff[0].to.path, "-");
  EXPECT_EQ(eff[0].protocols, std::vector<std::string>{"text"});
  EXPECT_EQ(eff[0].rate_hz, 50.0);
  ASSERT_EQ(parse_protocols("none", c.protocols), "");
  EXPECT_TRUE(effective_outputs(c).empty());
  OutputSpec o;
  ASSERT_EQ(parse_output("signalk@udp:127.0.0.1:4123", o), "");
  o.origin = "--output";
  c.outputs.push_back(o);
  const EncoderEntry* sk = find_encoder("signalk");
  ASSERT_NE(sk, nullptr);
  if (sk->make == nullptr) {
    EXPECT_TRUE(contains(validate(c), "--output udp:127.0.0.1:4123: protocol 'signalk'")) << validate(c);
  } else {
    EXPECT_EQ(validate(c), "") << "signalk's encoder is in";
  }
}

TEST(NetOutputs, MavlinkOverUdpAndNmeaOverTcpinAtOnceEveryReceiverGetsWhatIsCounted) {
  SKIP_UNDER_EMULATOR();
  const int gcs = udp_bound();
  NetRun run;
  ASSERT_EQ(
      run.start({"mavlink@udp:127.0.0.1:" + std::to_string(port_of(gcs)), "nmea/10@tcpin:127.0.0.1:0"}, 5.0),
      "");
  const int plotter = tcp_connect(run.sink<hal::TcpServerSink>(1).local_port());
  LoopSignals sig;
  run.p->loop->run(sig);
  const OutputCounters mav = run.p->loop->primary_counters();
  const OutputCounters nmea = run.outs[1]->channel.counters();
  EXPECT_EQ(mav.slots, 251u) << "50 Hz over 5 s";
  EXPECT_EQ(nmea.slots, 51u) << "10 Hz over 5 s: its own rate";
  const std::vector<std::string> dgrams = drain_datagrams(gcs);
  EXPECT_EQ(dgrams.size(), mav.messages) << "one MAVLink frame per datagram";
  std::uint64_t mav_bytes = 0;
  for (const std::string& d : dgrams) {
    mav_bytes += d.size();
    ASSERT_FALSE(d.empty());
    EXPECT_EQ(static_cast<std::uint8_t>(d[0]), mavlink::kStx);
  }
  EXPECT_EQ(mav_bytes, mav.bytes);
  EXPECT_EQ(mav.dropped, 0u);
  const std::string stream = drain_stream(plotter);
  EXPECT_EQ(stream.size(), nmea.bytes);
  EXPECT_EQ(nmea.clients, 1u);
  EXPECT_EQ(nmea.dropped, 0u);
  std::size_t lines = 0;
  for (std::size_t at = 0; (at = stream.find("\r\n", at)) != std::string::npos; at += 2) ++lines;
  EXPECT_EQ(lines, nmea.messages);
  EXPECT_EQ(stream.rfind("$HC", 0), 0u) << stream.substr(0, 40);
  ::close(gcs);
  ::close(plotter);
}

TEST(NetOutputs, ATcpClientOutputThroughTheLoopReconnectsWithBackOff) {
  SKIP_UNDER_EMULATOR();
  // The output's channel stepped by hand on a clock of its own (the loop's calls: emit per slot,
  // service per iteration): refused while nobody listens (down, the failure said once), reopened
  // with back-off once a server listens, and the new connection gets the text metadata line.
  const int server = ::socket(AF_INET, SOCK_STREAM, 0);
  const sockaddr_in any = loopback(0);
  ASSERT_EQ(::bind(server, reinterpret_cast<const sockaddr*>(&any), sizeof any), 0);
  const std::uint16_t port = port_of(server);
  ::close(server);  // nobody listens: refused at first
  NetRun run;
  ASSERT_EQ(run.start({"text@file:/dev/null", "text@tcp:127.0.0.1:" + std::to_string(port)}, 60.0), "");
  // The loop on a virtual clock, stepped by hand: the back-off runs on the loop clock.
  hal::TcpClientSink& client = run.sink<hal::TcpClientSink>(1);
  OutputChannel& ch = run.outs[1]->channel;
  std::int64_t now = 0;
  const core::AttitudeReport r{};
  ch.start(0);
  for (int i = 0; i < 5; ++i) {
    ch.emit(r);
    ch.service(now += 1'000'000);
  }
  EXPECT_TRUE(ch.down()) << "refused";
  EXPECT_GE(ch.counters().write_failures, 1u);
  EXPECT_TRUE(contains(ch.first_error(), std::to_string(port))) << ch.first_error();
  const int listener = ::socket(AF_INET, SOCK_STREAM, 0);
  const int one = 1;
  setsockopt(listener, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  const sockaddr_in at = loopback(port);
  ASSERT_EQ(::bind(listener, reinterpret_cast<const sockaddr*>(&at), sizeof at), 0);
  ASSERT_EQ(::listen(listener, 4), 0);
  for (int i = 0; i < 50 && ch.down(); ++i) ch.service(now += 100'000'000);  // back-off 0.1 .. 2 s
  ASSERT_FALSE(ch.down());
  EXPECT_EQ(ch.counters().reopens, 1u);
  pollfd p{listener, POLLIN, 0};
  ASSERT_EQ(poll(&p, 1, 2000), 1);
  const int conn = ::accept(listener, nullptr, nullptr);
  for (int i = 0; i < 100 && !client.connected(); ++i) {
    ch.emit(r);
    ::usleep(1000);
  }
  ASSERT_TRUE(client.connected());
  ch.emit(r);
  const std::string got = drain_stream(conn);
  EXPECT_TRUE(contains(got, "# ahrs text:"))
      << "after a reconnect the metadata line is sent again: " << got.substr(0, 80);
  EXPECT_TRUE(contains(got, "\nt=")) << got.substr(0, 200);
  ::close(conn);
  ::close(listener);
}

// The no-heap guarantee with the network: three socket outputs (udp, tcpin with a client connected,
// udpin with a peer) for 60 s of samples.
TEST(NetOutputs, NoHeapInTheLoopWithThreeNetworkOutputsAndATcpClientConnected) {
  SKIP_UNDER_EMULATOR();
  const int gcs = udp_bound();
  NetRun run;
  ASSERT_EQ(run.start({"mavlink@udp:127.0.0.1:" + std::to_string(port_of(gcs)), "nmea@tcpin:127.0.0.1:0",
                       "text@udpin:127.0.0.1:0"},
                      60.0),
            "");
  const int plotter = tcp_connect(run.sink<hal::TcpServerSink>(1).local_port());
  const int peer = udp_bound();
  const sockaddr_in to = loopback(run.sink<hal::UdpInSink>(2).local_port());
  ASSERT_EQ(::sendto(peer, "hi", 2, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to), 2);
  LoopSignals sig;
  {
    test::HeapGuard guard;
    run.p->loop->run(sig);
    EXPECT_EQ(guard.allocations(), 0u) << "heap allocations inside RunLoop::run() with network outputs";
  }
  EXPECT_EQ(run.p->loop->stats().samples, 12001u);
  EXPECT_EQ(run.outs[1]->channel.counters().clients, 1u) << "the TCP client was accepted and served";
  EXPECT_GT(run.outs[1]->channel.counters().bytes, 0u);
  EXPECT_EQ(run.outs[2]->channel.counters().clients, 1u) << "the udpin peer was heard";
  EXPECT_EQ(run.outs[2]->channel.counters().received, 2u);
  EXPECT_GT(run.outs[2]->channel.counters().bytes, 0u);
  ::close(gcs);
  ::close(plotter);
  ::close(peer);
}
