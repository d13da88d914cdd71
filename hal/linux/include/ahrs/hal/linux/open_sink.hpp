// Picks the ByteSink for an output path (start-up only: allocates the sink once).
//   "-"                                   -> StdoutSink (fd 1)
//   an existing tty / pty (char device)   -> SerialPort at options.baud
//   a path under /dev/ that does not exist-> SerialPort (NotFound; an unplugged USB adapter is
//                                            not turned into a regular file under /dev)
//   an existing char device that is not a tty (/dev/null, /dev/full) -> FileSink
//   anything else (a FIFO too)            -> FileSink (created if missing; options.file_mode); a FIFO
//                                            without a reader fails at once: Disconnected, ENXIO
#pragma once

#include <cstdint>
#include <memory>
#include <string_view>

#include "ahrs/hal/byte_sink.hpp"
#include "ahrs/hal/linux/file_sinks.hpp"
#include "ahrs/hal/status.hpp"

namespace ahrs::hal {

enum class SinkKind : std::uint8_t { Stdout, Serial, File };

struct SinkOptions {
  std::uint32_t baud = 115200;            // SerialPort only
  FileMode file_mode = FileMode::Append;  // FileSink only
  bool file_buffered = true;              // FileSink only
};

struct OpenedSink {
  std::unique_ptr<ByteSink> sink;  // null on failure
  SinkKind kind = SinkKind::File;  // the kind that was chosen (also on failure)
  Status status = Status::Ok;
  ErrorInfo error{};               // why it failed
};

[[nodiscard]] OpenedSink open_sink(std::string_view path, const SinkOptions& options = {});

[[nodiscard]] std::string_view to_string(SinkKind k) noexcept;

}  // namespace ahrs::hal
