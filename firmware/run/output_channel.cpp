#include "ahrs/firmware/run/output_channel.hpp"

#include <cstring>

namespace ahrs::firmware::run {

void merge_sink_counters(const hal::ByteSink* sink, OutputCounters& c) noexcept {
  if (sink == nullptr) return;
  if (const hal::FanoutCounters* f = sink->fanout()) {
    c.bytes = f->bytes_sent;
    c.dropped = f->bytes_dropped;
    c.clients = f->clients;
    c.clients_seen = f->clients_seen;
    c.clients_dropped = f->clients_dropped;
    c.received = f->bytes_received;
    return;
  }
  c.clients = sink->is_open() ? 1u : 0u;
}

void OutputChannel::set(std::span<Encoder* const> encoders, hal::ByteSink* sink, std::int64_t period_ns,
                        const char* label, std::int64_t backoff_min_ns, std::int64_t backoff_max_ns,
                        std::FILE* report) noexcept {
  n_encoders_ = 0;
  for (Encoder* e : encoders)
    if (e != nullptr && n_encoders_ < encoders_.size()) encoders_[n_encoders_++] = e;
  sink_ = sink;
  period_ns_ = period_ns > 0 ? period_ns : 1;
  backoff_min_ns_ = backoff_min_ns;
  backoff_max_ns_ = backoff_max_ns;
  backoff_ns_ = backoff_min_ns;
  report_ = report;
  std::snprintf(label_, sizeof label_, "%s", label != nullptr ? label : "output");
}

void OutputChannel::emit(const core::AttitudeReport& r) noexcept {
  ++c_.slots;
  // A new receiver (a TCP client accepted, a connection made, a UDP peer heard) has seen nothing
  // yet: the encoders send their start-up messages again (the text protocol's metadata line).
  if (const hal::FanoutCounters* f = sink_ != nullptr ? sink_->fanout() : nullptr;
      f != nullptr && f->clients_seen != seen_) {
    seen_ = f->clients_seen;
    for (std::size_t i = 0; i < n_encoders_; ++i) encoders_[i]->output_reopened();
  }
  for (std::size_t i = 0; i < n_encoders_; ++i) encoders_[i]->encode(r, *this);
}

void OutputChannel::message(std::span<const std::uint8_t> bytes) noexcept {
  if (bytes.empty()) return;
  ++c_.messages;
  if (sink_ == nullptr) return;
  if (down_) {
    c_.dropped += bytes.size();
    down_dropped_ += bytes.size();
    return;
  }
  const hal::WriteResult r = sink_->write(bytes);
  c_.bytes += r.written;
  if (r.written < bytes.size()) c_.dropped += bytes.size() - r.written;
  if (r.status == hal::Status::Ok || r.status == hal::Status::ShortWrite) return;
  ++c_.write_failures;
  down_ = true;
  reopen_pending_ = true;
  failed();
}

// The first failure is said at once; later ones are counted.
void OutputChannel::failed() noexcept {
  if (error_[0] != '\0') return;
  const char* m = sink_->last_error().message;
  std::snprintf(error_, sizeof error_, "%s", m[0] != '\0' ? m : "write failed");
  if (report_ == nullptr) return;
  std::fprintf(report_,
               "ahrs run: telemetry %s: %s; its messages are dropped while it fails (reopened with back-off; "
               "counted in the summary)\n",
               label_, error_);
  std::fflush(report_);
}

void OutputChannel::service(std::int64_t now_ns) noexcept {
  if (!down_ || sink_ == nullptr) return;
  if (reopen_pending_) {
    reopen_pending_ = false;
    reopen_at_ns_ = now_ns + backoff_ns_;
    return;
  }
  if (now_ns < reopen_at_ns_) return;
  if (sink_->reopen() == hal::Status::Ok) {
    ++c_.reopens;
    down_ = false;
    backoff_ns_ = backoff_min_ns_;
    for (std::size_t i = 0; i < n_encoders_; ++i) encoders_[i]->output_reopened();
    return;
  }
  backoff_ns_ = backoff_ns_ * 2 > backoff_max_ns_ ? backoff_max_ns_ : backoff_ns_ * 2;
  reopen_at_ns_ = now_ns + backoff_ns_;
}

OutputCounters OutputChannel::counters() const noexcept {
  OutputCounters c = c_;
  if (sink_ != nullptr && sink_->fanout() != nullptr) {
    // A socket counts per receiver; the messages dropped while the output was down are the channel's.
    merge_sink_counters(sink_, c);
    c.dropped += down_dropped_;
  } else {
    c.clients = sink_ != nullptr && sink_->is_open() && !down_ ? 1u : 0u;
  }
  return c;
}

}  // namespace ahrs::firmware::run
