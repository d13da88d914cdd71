// drivers::SampleSource over a replay CSV recording, read row by row (io::ReplayStream, memory
// independent of the file's length): what feeds the simulated chip for
// `ahrs run --device sim-spi:REC.csv[.gz]`.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>

#include "ahrs/drivers/sample_source.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"

namespace ahrs::firmware::io {

class RecordingSource final : public drivers::SampleSource {
 public:
  // `stream` (opened) must outlive the source. Rows whose sensor values are not finite (a dropout
  // the recorder flagged) are passed on as they are; the chip model quantises/saturates them. A
  // malformed row found on the way ends the source with Status::InvalidArgument; its full message
  // ("file:line:column: ...") is written once to `report` (when not null) and kept in
  // last_error() (cut to its size).
  explicit RecordingSource(ReplayStream& stream, std::FILE* report = stderr) noexcept
      : stream_(stream), report_(report) {}
  [[nodiscard]] hal::Status next(drivers::TruthSample& out) noexcept override;
  [[nodiscard]] const hal::ErrorInfo& last_error() const noexcept override { return err_; }
  [[nodiscard]] std::size_t index() const noexcept { return index_; }

 private:
  ReplayStream& stream_;
  std::FILE* report_;
  std::size_t index_ = 0;
  bool failed_ = false;
  hal::ErrorInfo err_{};
};

}  // namespace ahrs::firmware::io
