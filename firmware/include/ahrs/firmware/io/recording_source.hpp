// drivers::SampleSource over a replay CSV recording (loaded at start-up by the TOOLS reader):
// what feeds the simulated chip for `ahrs run --device sim-spi:REC.csv[.gz]`.
#pragma once

#include <cstddef>
#include <cstdint>

#include "ahrs/drivers/sample_source.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"

namespace ahrs::firmware::io {

class RecordingSource final : public drivers::SampleSource {
 public:
  // `data` must outlive the source. Rows whose sensor values are not finite (a dropout the
  // recorder flagged) are passed on as they are; the chip model quantises/saturates them.
  explicit RecordingSource(const io::ReplayData& data) noexcept : data_(data) {}
  [[nodiscard]] hal::Status next(drivers::TruthSample& out) noexcept override;
  [[nodiscard]] const hal::ErrorInfo& last_error() const noexcept override { return err_; }
  [[nodiscard]] std::size_t index() const noexcept { return index_; }

 private:
  const io::ReplayData& data_;
  std::size_t index_ = 0;
  hal::ErrorInfo err_{};
};

}  // namespace ahrs::firmware::io
