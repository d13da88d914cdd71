// libahrs-core's C API (ahrs_core.h) over the C++ API: the handle is an ahrs::lib::Estimator
// constructed in the caller's buffer.
#include "ahrs_core.h"

#include <cstdint>
#include <cstring>
#include <new>
#include <string>

#include "ahrs/ahrs_core.hpp"

static_assert(sizeof(ahrs::lib::Estimator) <= AHRS_CORE_STATE_BYTES, "AHRS_CORE_STATE_BYTES too small (ABI)");
static_assert(alignof(ahrs::lib::Estimator) <= AHRS_CORE_STATE_ALIGN,
              "AHRS_CORE_STATE_ALIGN too small (ABI)");

namespace {

ahrs::lib::Estimator* est(ahrs_core* e) noexcept {
  return std::launder(static_cast<ahrs::lib::Estimator*>(static_cast<void*>(e)));
}
const ahrs::lib::Estimator* est(const ahrs_core* e) noexcept {
  return std::launder(static_cast<const ahrs::lib::Estimator*>(static_cast<const void*>(e)));
}

void set_error(char* err, std::size_t n, const std::string& msg) noexcept {
  if (err == nullptr || n == 0) return;
  const std::size_t k = msg.size() < n - 1 ? msg.size() : n - 1;
  std::memcpy(err, msg.data(), k);
  err[k] = '\0';
}

// Runs f (which may allocate) and turns an exception into an error: none crosses the C boundary.
template <class F>
bool guarded(char* err, std::size_t n, F&& f) noexcept {
  try {
    std::string error;
    if (f(error)) return true;
    set_error(err, n, error);
  } catch (const std::exception& x) {
    set_error(err, n, std::string("out of memory or internal error: ") + x.what());
  }
  return false;
}

// The estimator, constructed in the caller's buffer (checked for size and alignment).
ahrs::lib::Estimator* construct_in(void* buf) noexcept { return ::new (buf) ahrs::lib::Estimator(); }

void copy3(const ahrs::lib::Vec3f& v, float* out) noexcept {
  for (std::size_t i = 0; i < 3; ++i) out[i] = v[i];
}

}  // namespace

extern "C" {

const char* ahrs_core_version(void) { return ahrs::lib::version(); }
size_t ahrs_core_state_bytes(void) { return sizeof(ahrs::lib::Estimator); }
const char* ahrs_core_estimator_names(void) { return ahrs::lib::estimator_names().data(); }

ahrs_core* ahrs_core_create(void* buf, size_t buf_bytes, const char* name, const char* params_path, char* err,
                            size_t err_bytes) {
  if (buf == nullptr || buf_bytes < sizeof(ahrs::lib::Estimator) ||
      reinterpret_cast<std::uintptr_t>(buf) % AHRS_CORE_STATE_ALIGN != 0) {
    set_error(err, err_bytes,
              "ahrs_core_create: the buffer must be " + std::to_string(sizeof(ahrs::lib::Estimator)) +
                  " bytes or more (AHRS_CORE_STATE_BYTES) aligned to AHRS_CORE_STATE_ALIGN (" +
                  std::to_string(AHRS_CORE_STATE_ALIGN) + ")");
    return nullptr;
  }
  ahrs::lib::Estimator* e = construct_in(buf);
  const std::string_view n = name != nullptr ? std::string_view(name) : std::string_view();
  const bool ok = guarded(err, err_bytes, [&](std::string& error) {
    return params_path != nullptr ? e->configure(n, std::string(params_path), error) : e->configure(n, error);
  });
  if (!ok) {
    e->~Estimator();
    return nullptr;
  }
  return static_cast<ahrs_core*>(static_cast<void*>(e));
}

int ahrs_core_load_calibration(ahrs_core* e, const char* path, char* err, size_t err_bytes) {
  if (e == nullptr || path == nullptr) {
    set_error(err, err_bytes, "ahrs_core_load_calibration: NULL handle or path");
    return -1;
  }
  return guarded(err, err_bytes,
                 [&](std::string& error) {
                   ahrs::lib::Conditioning c = est(e)->conditioning();
                   return ahrs::lib::load_calibration(path, c, error) && est(e)->set_conditioning(c, error);
                 })
             ? 0
             : -1;
}

int ahrs_core_set_mount(ahrs_core* e, const float mount[9], char* err, size_t err_bytes) {
  if (e == nullptr || mount == nullptr) {
    set_error(err, err_bytes, "ahrs_core_set_mount: NULL handle or matrix");
    return -1;
  }
  return guarded(err, err_bytes,
                 [&](std::string& error) {
                   ahrs::lib::Conditioning c = est(e)->conditioning();
                   for (std::size_t r = 0; r < 3; ++r)
                     for (std::size_t k = 0; k < 3; ++k) c.mount[r][k] = mount[3 * r + k];
                   return est(e)->set_conditioning(c, error);
                 })
             ? 0
             : -1;
}

void ahrs_core_set_mag_hold(ahrs_core* e, int hold) {
  if (e == nullptr) return;
  (void)guarded(nullptr, 0, [&](std::string& error) {
    ahrs::lib::Conditioning c = est(e)->conditioning();
    c.mag_hold = hold != 0;
    return est(e)->set_conditioning(c, error);
  });
}

void ahrs_core_destroy(ahrs_core* e) {
  if (e != nullptr) est(e)->~Estimator();
}

void ahrs_core_reset(ahrs_core* e) {
  if (e != nullptr) est(e)->reset();
}

int ahrs_core_update(ahrs_core* e, float dt_s, const float gyr_rads[3], const float acc_ms2[3],
                     const float* mag_uT) {
  if (e == nullptr) return AHRS_CORE_NOT_CONFIGURED;
  const ahrs::lib::Vec3f g{gyr_rads[0], gyr_rads[1], gyr_rads[2]};
  const ahrs::lib::Vec3f a{acc_ms2[0], acc_ms2[1], acc_ms2[2]};
  ahrs::lib::Vec3f m{};
  if (mag_uT != nullptr) m = {mag_uT[0], mag_uT[1], mag_uT[2]};
  return static_cast<int>(est(e)->update(dt_s, g, a, mag_uT != nullptr ? &m : nullptr));
}

int ahrs_core_update_at(ahrs_core* e, double t_s, const float gyr_rads[3], const float acc_ms2[3],
                        const float* mag_uT, int mag_state) {
  if (e == nullptr) return AHRS_CORE_NOT_CONFIGURED;
  const ahrs::lib::Vec3f g{gyr_rads[0], gyr_rads[1], gyr_rads[2]};
  const ahrs::lib::Vec3f a{acc_ms2[0], acc_ms2[1], acc_ms2[2]};
  ahrs::lib::Vec3f m{};
  if (mag_uT != nullptr) m = {mag_uT[0], mag_uT[1], mag_uT[2]};
  const auto ms = mag_state == AHRS_CORE_MAG_HELD      ? ahrs::lib::MagInput::Held
                  : mag_state == AHRS_CORE_MAG_INVALID ? ahrs::lib::MagInput::Invalid
                                                       : ahrs::lib::MagInput::Fresh;
  return static_cast<int>(est(e)->update_at(t_s, g, a, mag_uT != nullptr ? &m : nullptr, ms));
}

void ahrs_core_quaternion(const ahrs_core* e, float q[4]) {
  const ahrs::lib::Quatf v = est(e)->quaternion();
  for (std::size_t i = 0; i < 4; ++i) q[i] = v[i];
}
void ahrs_core_euler_deg(const ahrs_core* e, float rpy_deg[3]) { copy3(est(e)->euler_deg(), rpy_deg); }
void ahrs_core_gyro_bias(const ahrs_core* e, float bias_rads[3]) {
  copy3(est(e)->gyro_bias_rads(), bias_rads);
}
uint32_t ahrs_core_flags(const ahrs_core* e) { return est(e)->flags(); }

void ahrs_core_get_output(const ahrs_core* e, ahrs_core_output* out) {
  const ahrs::lib::Output& o = est(e)->output();
  for (std::size_t i = 0; i < 4; ++i) out->q[i] = o.q[i];
  copy3(o.euler_deg, out->euler_deg);
  copy3(o.euler_comp_deg, out->euler_comp_deg);
  copy3(o.gyro_bias_rads, out->gyro_bias_rads);
  out->flags = o.flags;
  out->mag_age_s = o.mag_age_s;
  out->attitude_valid = ahrs::core::attitude_valid(o.flags) ? 1 : 0;
  out->heading_valid = ahrs::core::heading_valid(o.flags) ? 1 : 0;
}

}  // extern "C"
