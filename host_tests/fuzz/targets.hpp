// The fuzz targets: each takes one input and aborts (AHRS_FUZZ_CHECK) when a property fails.
// Built as libFuzzer executables (fuzz_entry.cpp, -DAHRS_FUZZ=ON) and replayed over the seed
// corpora by fuzz_corpus_test.
#pragma once

#include <cstddef>
#include <cstdint>

namespace ahrs::fuzz {

// io::parse_replay_csv on the input as text (three option sets).
int fuzz_replay_csv(const std::uint8_t* data, std::size_t size);
// io::read_replay_csv of a .csv.gz file: the input gzip-compressed (must read like the text), or
// the input itself when it starts with the gzip magic (corrupt streams).
int fuzz_replay_csv_gzip(const std::uint8_t* data, std::size_t size);
// run::load_config_string + validate.
int fuzz_run_config(const std::uint8_t* data, std::size_t size);
// io::parse_params_text; what parses formats and parses back to the same text.
int fuzz_params(const std::uint8_t* data, std::size_t size);
// io::parse_calibration_text; what parses formats and parses back to the same text.
int fuzz_calibration(const std::uint8_t* data, std::size_t size);
// run::parse_device, parse_drdy, parse_protocols, parse_fault_spec on the same string.
int fuzz_cli_specs(const std::uint8_t* data, std::size_t size);
// A random core::AttitudeReport through MAVLink, NMEA, text and the registered encoders, decoded by
// decoders.hpp: fields round-trip, checksums valid, length limits kept.
int fuzz_telemetry(const std::uint8_t* data, std::size_t size);
// run::WebServer (the live view) on the input sent as one HTTP request over loopback: an HTTP answer
// or a close, never a file outside the page's folder (nothing to do in a build without the server).
int fuzz_http(const std::uint8_t* data, std::size_t size);
// The writers' strings (io::toml_string, toml_comment, json_string) on arbitrary bytes: valid UTF-8
// reads back identically through format_calibration / format_params, the rest is refused.
int fuzz_toml_strings(const std::uint8_t* data, std::size_t size);
// run::MavlinkComponent on the input as a ground station's byte stream (split at the first byte's
// chunk size): accepted frames have the spec's CRC, every answer is a valid frame, each command acked.
int fuzz_mavlink_in(const std::uint8_t* data, std::size_t size);
// The magnetometer fits (core::solve_quadric, fit_magnetometer, core::MagLearner) on arbitrary field
// samples: a refusal or a finite result; what the learner applies is finite and non-singular.
int fuzz_mag_fit(const std::uint8_t* data, std::size_t size);

}  // namespace ahrs::fuzz
