// libahrs-core's C++ API (ahrs/ahrs_core.hpp) over core/ and the readers of firmware/io.
#include "ahrs/ahrs_core.hpp"

#include <cmath>
#include <new>

#include "ahrs/core/attitude_estimator.hpp"
#include "ahrs/core/estimator_params.hpp"
#include "ahrs/core/estimator_registry.hpp"
#include "ahrs/core/metrics.hpp"
#include "ahrs/core/sample_conditioner.hpp"
#include "ahrs/firmware/io/calibration_file.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "ahrs/firmware/io/replay_csv.hpp"

namespace ahrs::lib {
namespace {

struct Impl {
  core::AnyEstimator est;
  core::SampleConditioner cond;
  Conditioning conditioning{};
  Params params{};
  Output out{};
  std::int64_t t_ns = 0;  // update(dt): the running timestamp
  bool have_t = false;
  bool configured = false;
};
static_assert(sizeof(Impl) <= Estimator::kImplBytes, "raise Estimator::kImplBytes (an ABI change)");
static_assert(alignof(Impl) <= 64, "Estimator's storage is 64-byte aligned");

// (through void*: the storage is alignas(64), which -Wcast-align cannot see on 32-bit ARM)
Impl& impl(unsigned char* p) noexcept { return *std::launder(static_cast<Impl*>(static_cast<void*>(p))); }
const Impl& impl(const unsigned char* p) noexcept {
  return *std::launder(static_cast<const Impl*>(static_cast<const void*>(p)));
}

core::ConditionerConfig conditioner_config(const Conditioning& c) noexcept {
  core::ConditionerConfig cc;
  cc.mount = c.mount;
  cc.calibration.gyro_bias_rads = c.gyro_bias_rads;
  cc.calibration.acc_offset_ms2 = c.acc_offset_ms2;
  cc.calibration.acc_matrix = c.acc_matrix;
  cc.calibration.mag_offset_uT = c.mag_offset_uT;
  cc.calibration.mag_matrix = c.mag_matrix;
  cc.mag_hold = c.mag_hold;
  cc.frozen_samples = 0;  // as `ahrs replay`
  return cc;
}

bool finite3(const Vec3f& v) noexcept {
  return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]);
}

}  // namespace

const char* version() noexcept { return AHRS_VERSION; }
std::string_view estimator_names() noexcept { return core::estimator_kind_names(); }
std::string_view default_estimator() noexcept {
  static const core::EstimatorKind kind = firmware::io::default_params().kind;
  return core::to_string(kind);
}

bool default_params(std::string_view name, Params& out, std::string& error) {
  Params p = firmware::io::default_params();
  if (!name.empty() && !core::parse_estimator_kind(name, p.kind)) {
    error = "estimator: expected " + std::string(core::estimator_kind_names()) + ", found '" +
            std::string(name) + "'";
    return false;
  }
  out = p;
  return true;
}

bool load_params(const std::string& path, Params& params, std::string& error) {
  return firmware::io::load_params_file(path, params, error);
}

bool check_params(const Params& params, std::string& error) {
  const core::ParamProblem why = core::validate_params(params);
  if (why.empty()) return true;
  error = std::string(why.message());
  return false;
}

bool load_calibration(const std::string& path, Conditioning& c, std::string& error) {
  firmware::io::CalibrationFile f;
  if (!firmware::io::load_calibration_file(path, f, error)) return false;
  c.gyro_bias_rads = f.cal.gyro_bias_rads;
  c.acc_offset_ms2 = f.cal.acc_offset_ms2;
  c.acc_matrix = f.cal.acc_matrix;
  c.mag_offset_uT = f.cal.mag_offset_uT;
  c.mag_matrix = f.cal.mag_matrix;
  return true;
}

Health health_of(std::uint32_t flags, float mag_age_s) noexcept {
  Health h;
  h.flags = flags;
  h.attitude_valid = core::attitude_valid(flags);
  h.heading_valid = core::heading_valid(flags);
  h.initialising = (flags & core::kFlagInitialising) != 0;
  h.rest = (flags & core::kFlagRest) != 0;
  h.acc_rejected = (flags & core::kFlagAccRejected) != 0;
  h.mag_rejected = (flags & core::kFlagMagRejected) != 0;
  h.mag_disturbed = (flags & core::kFlagMagDisturbed) != 0;
  h.mag_stale = (flags & core::kFlagMagStale) != 0;
  h.gyro_invalid = (flags & core::kFlagGyroInvalid) != 0;
  h.mag_age_s = mag_age_s;
  return h;
}

Estimator::Estimator() noexcept { ::new (impl_) Impl(); }
Estimator::~Estimator() { impl(impl_).~Impl(); }

bool Estimator::configure(std::string_view name, std::string& error) {
  Params p;
  return default_params(name, p, error) && configure(p, error);
}

bool Estimator::configure(std::string_view name, const std::string& params_path, std::string& error) {
  Params p = firmware::io::default_params();
  if (!load_params(params_path, p, error)) return false;
  if (!name.empty() && !core::parse_estimator_kind(name, p.kind)) {
    error = "estimator: expected " + std::string(core::estimator_kind_names()) + ", found '" +
            std::string(name) + "'";
    return false;
  }
  return configure(p, error);
}

bool Estimator::configure(const Params& params, std::string& error) {
  Impl& m = impl(impl_);
  m.configured = false;
  if (!check_params(params, error)) return false;
  if (core::find_estimator(params.kind) == nullptr) {
    error = "estimator: unknown kind";
    return false;
  }
  m.params = params;
  m.est.configure(params);
  const char* why = m.cond.configure(conditioner_config(m.conditioning));
  if (*why != '\0') {
    error = why;
    return false;
  }
  m.configured = true;
  reset();
  return true;
}

bool Estimator::set_conditioning(const Conditioning& c, std::string& error) {
  Impl& m = impl(impl_);
  core::SampleConditioner probe;
  const char* why = probe.configure(conditioner_config(c));
  if (*why != '\0') {
    error = std::string("conditioning: ") + why;
    return false;
  }
  m.conditioning = c;
  (void)m.cond.configure(conditioner_config(c));
  reset();
  return true;
}

void Estimator::reset() noexcept {
  Impl& m = impl(impl_);
  m.est.configure(m.params);  // as a fresh AnyEstimator(params): `ahrs replay` starts so
  m.cond.reset();
  m.out = Output{};
  m.t_ns = 0;
  m.have_t = false;
}

Status Estimator::update(float dt_s, const Vec3f& gyr_rads, const Vec3f& acc_ms2,
                         const Vec3f* mag_uT) noexcept {
  Impl& m = impl(impl_);
  if (m.have_t) {
    const double dt = static_cast<double>(dt_s);
    m.t_ns += std::isfinite(dt) ? std::llround(dt * 1e9) : 0;
  }
  const double t = static_cast<double>(m.t_ns) * 1e-9;
  return update_at(t, gyr_rads, acc_ms2, mag_uT, MagInput::Fresh);
}

Status Estimator::update_at(double t_s, const Vec3f& gyr_rads, const Vec3f& acc_ms2, const Vec3f* mag_uT,
                            MagInput mag_state) noexcept {
  Impl& m = impl(impl_);
  if (!m.configured) return Status::NotConfigured;
  core::SensorSample s;
  s.t_ns = std::llround(t_s * 1e9);
  s.gyr_rads = gyr_rads;
  s.acc_ms2 = acc_ms2;
  if (mag_uT == nullptr) {
    s.mag_uT = {0.0f, 0.0f, 0.0f};
    s.mag = core::MagState::Invalid;
  } else {
    s.mag_uT = *mag_uT;
    s.mag = !finite3(*mag_uT) || mag_state == MagInput::Invalid ? core::MagState::Invalid
            : mag_state == MagInput::Held                       ? core::MagState::Held
                                                                : core::MagState::Fresh;
  }
  core::ConditionedSample cs;
  switch (m.cond.condition(s, cs)) {
    case core::Conditioned::Step:
      break;
    case core::Conditioned::Duplicate:
      return Status::Duplicate;
    case core::Conditioned::Backwards:
      return Status::Backwards;
  }
  m.t_ns = s.t_ns;
  m.have_t = true;
  m.out = m.est.step(cs.in);
  return Status::Ok;
}

bool Estimator::configured() const noexcept { return impl(impl_).configured; }
const Params& Estimator::params() const noexcept { return impl(impl_).params; }
const Conditioning& Estimator::conditioning() const noexcept { return impl(impl_).conditioning; }
const Output& Estimator::output() const noexcept { return impl(impl_).out; }

bool run(Estimator& est, std::size_t n, const double* t_s, const float* gyr, const float* acc,
         const float* mag, const std::uint8_t* mag_state, float* quat, std::uint32_t* flags, float* euler_deg,
         std::string& error) noexcept {
  if (!est.configured()) {
    error = "the estimator is not configured";
    return false;
  }
  est.reset();
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3f g{gyr[3 * i], gyr[3 * i + 1], gyr[3 * i + 2]};
    const Vec3f a{acc[3 * i], acc[3 * i + 1], acc[3 * i + 2]};
    Vec3f mv{};
    if (mag != nullptr) mv = {mag[3 * i], mag[3 * i + 1], mag[3 * i + 2]};
    const MagInput ms = mag_state != nullptr ? static_cast<MagInput>(mag_state[i]) : MagInput::Fresh;
    const Status st = est.update_at(t_s[i], g, a, mag != nullptr ? &mv : nullptr, ms);
    if (st != Status::Ok) {
      error = "row " + std::to_string(i + 1) + ": t_s " + std::to_string(t_s[i]) +
              (st == Status::Duplicate ? " s is within 1 ns of the previous row's"
                                       : " s is before the previous row's");
      return false;
    }
    const Output& o = est.output();
    for (std::size_t k = 0; k < 4; ++k) quat[4 * i + k] = o.q[k];
    if (flags != nullptr) flags[i] = o.flags;
    if (euler_deg != nullptr)
      for (std::size_t k = 0; k < 3; ++k) euler_deg[3 * i + k] = o.euler_deg[k];
  }
  return true;
}

bool read_recording(const std::string& path, Recording& out, std::string& error) {
  firmware::io::ReplayData d;
  if (!firmware::io::read_replay_csv(path, d, error)) return false;
  bool hold = false;
  if (!firmware::io::recording_mag_hold(d, hold, error)) return false;
  Recording r;
  r.path = d.path;
  r.metadata = d.metadata;
  r.rate_hz = d.rate_hz;
  r.mag_hold = hold;
  const std::size_t n = d.rows.size();
  r.t_s.reserve(n);
  r.gyr_rads.reserve(n);
  r.acc_ms2.reserve(n);
  r.mag_uT.reserve(n);
  r.ref_q.reserve(n);
  r.moving.reserve(n);
  r.mag_state.reserve(n);
  for (const firmware::io::ReplayRow& row : d.rows) {
    const core::SensorSample s = firmware::io::sensor_sample(row);
    r.t_s.push_back(row.t_s);
    r.gyr_rads.push_back(row.gyr_rads);
    r.acc_ms2.push_back(row.acc_ms2);
    r.mag_uT.push_back(row.mag_uT);
    r.ref_q.push_back(row.ref_q);
    r.moving.push_back(row.moving);
    r.mag_state.push_back(static_cast<std::uint8_t>(s.mag == core::MagState::Fresh  ? MagInput::Fresh
                                                    : s.mag == core::MagState::Held ? MagInput::Held
                                                                                    : MagInput::Invalid));
  }
  for (const auto& w : d.warnings) r.warnings.push_back(w.text);
  out = std::move(r);
  return true;
}

BroadRmse broad_rmse(std::size_t n, const float* quat, const float* ref_q,
                     const std::int8_t* moving) noexcept {
  core::AccuracyMetric m;
  for (std::size_t i = 0; i < n; ++i) {
    const Quatf q{quat[4 * i], quat[4 * i + 1], quat[4 * i + 2], quat[4 * i + 3]};
    const Quatf r{ref_q[4 * i], ref_q[4 * i + 1], ref_q[4 * i + 2], ref_q[4 * i + 3]};
    m.add(q, Vec3f{}, r, moving[i] == 1, core::NavFrame::Enu);
  }
  const core::BroadRmse b = m.broad();
  return {b.total_deg, b.heading_deg, b.inclination_deg, b.n};
}

}  // namespace ahrs::lib
