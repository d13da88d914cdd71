// io::parse_params_text on arbitrary TOML over the built-in defaults. A failure names the file; a
// success holds finite numbers only, and format_params -> parse_params_text -> format_params gives
// the same text (what `ahrs tune` writes reads back as the same parameters).
#include <cmath>
#include <string>

#include "ahrs/core/robust_estimator.hpp"
#include "ahrs/firmware/io/params_file.hpp"
#include "fuzz_check.hpp"
#include "targets.hpp"

namespace ahrs::fuzz {

namespace {

namespace io = firmware::io;

void finite(float v, const char* what) {
  AHRS_FUZZ_CHECK(std::isfinite(v), std::string(what) + " accepted as " + std::to_string(v));
}
void finite(const core::Vec3f& v, const char* what) {
  for (float x : v) finite(x, what);
}

void check_finite(const core::EstimatorParams& p) {
  finite(p.ekf.sigma_g_rads, "ekf.sigma_g_rads");
  finite(p.ekf.kc, "ekf.kc");
  finite(p.ekf.kr_per_rad, "ekf.kr_per_rad");
  finite(p.ekf.c_mag, "ekf.c_mag");
  finite(p.ekf.sigma0_rad, "ekf.sigma0_rad");
  finite(p.ekf.init_window_s, "ekf.init_window_s");
  finite(p.ekf.dt_max_s, "ekf.dt_max_s");
  finite(p.comp.kp, "compensator.kp");
  finite(p.comp.ki, "compensator.ki");
  finite(p.comp.eps_deg, "compensator.eps_deg");
  finite(p.comp.psi0_deg, "compensator.psi0_deg");
  finite(p.gyro_bias.window_s, "gyro_bias.window_s");
  finite(p.gyro_bias.min_rest_s, "gyro_bias.min_rest_s");
  finite(p.gyro_bias.rest_gyr_rads, "gyro_bias.rest_gyr_rads");
  finite(p.gyro_bias.rest_acc_ms2, "gyro_bias.rest_acc_ms2");
  for (const auto& f : core::kRobustFields)
    if (f.type == core::ParamType::Number) finite(p.robust.*f.num, f.key);
  finite(p.robust.bias_seed_rads, "robust.bias_seed_rads");
}

}  // namespace

int fuzz_params(const std::uint8_t* data, std::size_t size) {
  static const core::EstimatorParams kBase = io::default_params();
  const std::string name = "fuzz.params";
  const std::string text(reinterpret_cast<const char*>(data), size);
  core::EstimatorParams p = kBase;
  std::string err;
  if (!io::parse_params_text(name, text, p, err)) {
    AHRS_FUZZ_CHECK(err.rfind(name + ":", 0) == 0, "error does not name the file: '" + err + "'");
    return 0;
  }
  check_finite(p);
  const std::string once = io::format_params(p, "fuzz");
  core::EstimatorParams q = kBase;
  std::string err2;
  AHRS_FUZZ_CHECK(io::parse_params_text("formatted", once, q, err2), "the formatted parameters do not parse: " + err2 +
                                                                         "\n" + once);
  const std::string twice = io::format_params(q, "fuzz");
  AHRS_FUZZ_CHECK(once == twice, "format -> parse -> format differs:\n" + once + "\n---\n" + twice);
  return 0;
}

}  // namespace ahrs::fuzz
