// The outputs of `ahrs run` at start-up (may allocate): one sink per --output / [[output]] on its
// transport, the encoders of each output after the first (the first's are the pipeline's), their
// OutputChannels handed to the loop; the summary's and the start line's text of each output.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "ahrs/firmware/run/config.hpp"
#include "ahrs/firmware/run/encoder.hpp"
#include "ahrs/firmware/run/loop.hpp"
#include "ahrs/firmware/run/output_channel.hpp"
#include "ahrs/hal/byte_sink.hpp"
#include "ahrs/hal/clock.hpp"

namespace ahrs::firmware::run {

struct RunOutput {
  OutputSpec spec;
  std::unique_ptr<hal::ByteSink> sink;
  bool tty = false;       // a serial device: a real-time device, never waited for
  EncoderSet encoders;    // outputs after the first
  OutputChannel channel;  // outputs after the first
  std::string what;       // "nmea@tcpin:127.0.0.1:10110" (the port the system chose when 0 was given)
  std::string label;      // "output 2 (nmea@tcpin:127.0.0.1:10110)"
};

// Opens the sink of `spec` (not a Path: that is the shorthand's --serial, opened by open_sink).
// `peer_clock` times udpin's peers. "" or the error: "<origin> <transport>: <why>".
[[nodiscard]] std::string open_transport(const OutputSpec& spec, hal::Clock& peer_clock, RunOutput& out);

// The outputs after the first: encoders built, channels set and added to the loop. "" or the error.
[[nodiscard]] std::string attach_outputs(std::vector<std::unique_ptr<RunOutput>>& outputs,
                                         const RunConfig& cfg, double sample_rate_hz, RunLoop& loop);

// "udp:127.0.0.1:14550", "tcpin:127.0.0.1:10110" (the port the system chose when 0 was given).
[[nodiscard]] std::string transport_text(const RunOutput& o);

// The summary's line of one output ("  output 1 ...").
void print_output_summary(std::FILE* o, std::size_t index, const RunOutput& out, const OutputCounters& c);

}  // namespace ahrs::firmware::run
