#include "ahrs/hal/status.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace ahrs::hal {

std::string_view to_string(Status s) noexcept {
  switch (s) {
    case Status::Ok: return "ok";
    case Status::NoData: return "no data yet";
    case Status::Timeout: return "timeout";
    case Status::ShortWrite: return "short write";
    case Status::Disconnected: return "disconnected";
    case Status::BusError: return "bus error";
    case Status::Nack: return "not acknowledged";
    case Status::NotFound: return "not found";
    case Status::PermissionDenied: return "permission denied";
    case Status::WrongDevice: return "wrong kind of device";
    case Status::InvalidArgument: return "invalid argument";
    case Status::Unsupported: return "unsupported";
    case Status::IoError: return "I/O error";
  }
  return "unknown status";
}

Status status_from_errno(int e) noexcept {
  switch (e) {
    case 0: return Status::Ok;
    case EAGAIN: return Status::NoData;
    case ETIMEDOUT: return Status::Timeout;
    case ENOENT:
    case ENODEV:
    case ENXIO: return Status::NotFound;
    case EACCES:
    case EPERM: return Status::PermissionDenied;
    case ENOTTY:
    case EISDIR:
    case ENOTDIR:
    case ENOTSOCK: return Status::WrongDevice;
    case EINVAL:
    case ERANGE: return Status::InvalidArgument;
    case EREMOTEIO: return Status::Nack;
    case EIO: return Status::BusError;
    case EPIPE:
    case ECONNRESET:
    case EHOSTDOWN: return Status::Disconnected;
    case EOPNOTSUPP: return Status::Unsupported;
    default: return Status::IoError;
  }
}

Status ErrorInfo::set(Status s, std::string_view what, std::string_view path, int e,
                      std::string_view detail) noexcept {
  status = s;
  errno_value = e;
  // "what path: ..." or, without a path, "what: ..."
  const char* sep = path.empty() ? "" : " ";
  if (e != 0) {
    char buf[96];
    // GNU strerror_r returns a pointer that may or may not be buf.
    const char* text = strerror_r(e, buf, sizeof buf);
    std::snprintf(message, sizeof message, "%.*s%s%.*s: %s (errno %d)", static_cast<int>(what.size()),
                  what.data(), sep, static_cast<int>(path.size()), path.data(), text, e);
  } else {
    std::snprintf(message, sizeof message, "%.*s%s%.*s: %.*s", static_cast<int>(what.size()), what.data(),
                  sep, static_cast<int>(path.size()), path.data(), static_cast<int>(detail.size()),
                  detail.data());
  }
  return s;
}

}  // namespace ahrs::hal
