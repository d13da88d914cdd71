#include "ahrs/firmware/tools/progress.hpp"

#include <unistd.h>

#include <cmath>

namespace ahrs::firmware::tools {

std::string duration_text(double seconds) {
  if (!(seconds >= 0.0) || !std::isfinite(seconds)) return "?";
  const auto s = static_cast<long long>(std::llround(seconds));
  char buf[48];
  if (s < 60)
    std::snprintf(buf, sizeof buf, "%lld s", s);
  else if (s < 3600)
    std::snprintf(buf, sizeof buf, "%lld min %02lld s", s / 60, s % 60);
  else
    std::snprintf(buf, sizeof buf, "%lld h %02lld min", s / 3600, (s % 3600) / 60);
  return buf;
}

Progress::Progress(std::string what, std::size_t total, bool quiet, std::FILE* out)
    : what_(std::move(what)),
      total_(total),
      quiet_(quiet),
      tty_(out != nullptr && isatty(fileno(out)) == 1),
      out_(out),
      start_(std::chrono::steady_clock::now()) {}

Progress::~Progress() { finish(); }

void Progress::set_bound(std::size_t lower_remaining, std::size_t bound) {
  std::lock_guard<std::mutex> lock(m_);
  lower_ = lower_remaining;
  bound_ = bound;
}

std::string Progress::line(const std::string& what, std::size_t done, std::size_t total,
                           std::size_t lower_remaining, std::size_t bound, double elapsed_s,
                           const std::string& item) {
  std::string s = "[" + what + " " + std::to_string(done);
  const double per = done > 0 ? elapsed_s / static_cast<double>(done) : 0.0;
  std::string left;
  if (total > 0) {
    s += "/" + std::to_string(total);
    if (done < total) left = "~" + duration_text(per * static_cast<double>(total - done)) + " left";
  } else if (bound > 0) {
    s += "/<=" + std::to_string(bound);
    const std::size_t upper = bound > done ? bound - done : 0;
    const std::size_t lower = lower_remaining < upper ? lower_remaining : upper;
    left = duration_text(per * static_cast<double>(lower)) + " to " +
           duration_text(per * static_cast<double>(upper)) + " left";
  }
  s += "] " + item + " · " + duration_text(elapsed_s) + " elapsed";
  if (!left.empty()) s += ", " + left;
  return s;
}

void Progress::step(const std::string& item) {
  if (quiet_ || out_ == nullptr) return;
  std::lock_guard<std::mutex> lock(m_);
  ++done_;
  const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const std::string l = line(what_, done_, total_, lower_, bound_, el, item);
  if (tty_) {
    std::fprintf(out_, "\r%s\033[K", l.c_str());
    open_line_ = true;
  } else {
    std::fprintf(out_, "%s\n", l.c_str());
  }
  std::fflush(out_);
}

void Progress::finish() {
  std::lock_guard<std::mutex> lock(m_);
  if (open_line_) {
    std::fprintf(out_, "\n");
    std::fflush(out_);
    open_line_ = false;
  }
}

}  // namespace ahrs::firmware::tools
