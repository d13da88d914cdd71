#include "ahrs/hal/linux/open_sink.hpp"

#include <cerrno>
#include <new>

#include <sys/stat.h>
#include <unistd.h>

#include "ahrs/hal/linux/serial_port.hpp"
#include "util.hpp"

namespace ahrs::hal {

std::string_view to_string(SinkKind k) noexcept {
  switch (k) {
    case SinkKind::Stdout: return "stdout";
    case SinkKind::Serial: return "serial";
    case SinkKind::File: return "file";
  }
  return "unknown";
}


OpenedSink open_sink(std::string_view path, const SinkOptions& options) {
  OpenedSink r;
  if (path == "-") {
    r.kind = SinkKind::Stdout;
    r.sink = std::make_unique<StdoutSink>(STDOUT_FILENO);
    return r;
  }
  char p[FileSink::kMaxPathBytes];
  if (!detail::copy_path(path, p)) {
    r.status = detail::bad_path(r.error, "open sink", path, sizeof p);
    return r;
  }
  struct stat st {};
  const bool exists = ::stat(p, &st) == 0;
  const bool under_dev = path.substr(0, 5) == "/dev/";
  if ((exists && S_ISCHR(st.st_mode)) || (!exists && under_dev)) {
    // Opened once as a tty (opening a UART twice would toggle its modem lines twice).
    auto port = std::make_unique<SerialPort>();
    r.status = port->open(path, options.baud);
    const bool not_a_tty = exists && r.status == Status::WrongDevice && port->last_error().errno_value == ENOTTY;
    if (!not_a_tty) {
      r.kind = SinkKind::Serial;
      if (r.status != Status::Ok) {
        r.error = port->last_error();
        return r;
      }
      r.sink = std::move(port);
      return r;
    }
    // A character device that is not a tty (/dev/null, /dev/full): written like a file.
  }
  r.kind = SinkKind::File;
  auto file = std::make_unique<FileSink>();
  r.status = file->open(path, options.file_mode, options.file_buffered);
  if (r.status != Status::Ok) {
    r.error = file->last_error();
    return r;
  }
  r.sink = std::move(file);
  return r;
}

}  // namespace ahrs::hal
