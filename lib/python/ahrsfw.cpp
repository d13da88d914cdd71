// The Python module ahrsfw (pybind11) over libahrs-core's C++ API (ahrs/ahrs_core.hpp).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <memory>
#include <optional>
#include <string>

#include "ahrs/ahrs_core.hpp"

namespace py = pybind11;
using ahrs::lib::Vec3f;

namespace {

using F32 = py::array_t<float, py::array::c_style | py::array::forcecast>;
using F64 = py::array_t<double, py::array::c_style | py::array::forcecast>;
using U8 = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>;

std::unique_ptr<ahrs::lib::Estimator> make_estimator(const std::string& name,
                                                     const std::optional<std::string>& params) {
  auto e = std::make_unique<ahrs::lib::Estimator>();
  std::string error;
  const bool ok = params ? e->configure(name, *params, error) : e->configure(name, error);
  if (!ok) throw py::value_error(error);
  return e;
}

// A 3-vector from any sequence of three numbers (fast path for tuples and lists).
Vec3f vec3(const py::handle& h, const char* what) {
  Vec3f v{};
  if (PyTuple_Check(h.ptr()) && PyTuple_GET_SIZE(h.ptr()) == 3) {
    for (Py_ssize_t i = 0; i < 3; ++i)
      v[static_cast<std::size_t>(i)] = static_cast<float>(PyFloat_AsDouble(PyTuple_GET_ITEM(h.ptr(), i)));
  } else if (PyList_Check(h.ptr()) && PyList_GET_SIZE(h.ptr()) == 3) {
    for (Py_ssize_t i = 0; i < 3; ++i)
      v[static_cast<std::size_t>(i)] = static_cast<float>(PyFloat_AsDouble(PyList_GET_ITEM(h.ptr(), i)));
  } else {
    const F32 a = py::cast<F32>(h);
    if (a.size() != 3)
      throw py::value_error(std::string(what) + ": expected 3 values, found " + std::to_string(a.size()));
    for (std::size_t i = 0; i < 3; ++i) v[i] = a.data()[i];
  }
  if (PyErr_Occurred() != nullptr) throw py::error_already_set();
  return v;
}

py::tuple quat_tuple(const ahrs::lib::Quatf& q) { return py::make_tuple(q[0], q[1], q[2], q[3]); }

class PyEstimator {
 public:
  PyEstimator(const std::string& name, double rate_hz, const std::optional<std::string>& params,
              const std::optional<std::string>& calibration)
      : est_(make_estimator(name, params)), name_(name), dt_(static_cast<float>(1.0 / rate_hz)) {
    if (!(rate_hz > 0.0) || !std::isfinite(rate_hz))
      throw py::value_error("rate_hz: expected a positive finite sample rate [Hz], found " +
                            std::to_string(rate_hz));
    if (calibration) {
      ahrs::lib::Conditioning c = est_->conditioning();
      std::string error;
      if (!ahrs::lib::load_calibration(*calibration, c, error) || !est_->set_conditioning(c, error))
        throw py::value_error(error);
    }
  }

  py::tuple update(const py::handle& gyr, const py::handle& acc, const py::handle& mag, const py::handle& t_s,
                   const py::handle& dt_s) {
    const Vec3f g = vec3(gyr, "gyr");
    const Vec3f a = vec3(acc, "acc");
    Vec3f m{};
    const bool has_mag = !mag.is_none();
    if (has_mag) m = vec3(mag, "mag");
    ahrs::lib::Status st;
    if (!t_s.is_none()) {
      st = est_->update_at(py::cast<double>(t_s), g, a, has_mag ? &m : nullptr);
    } else {
      const float dt = dt_s.is_none() ? dt_ : py::cast<float>(dt_s);
      st = est_->update(dt, g, a, has_mag ? &m : nullptr);
    }
    if (st == ahrs::lib::Status::Duplicate)
      throw py::value_error("t_s: within 1 ns of the previous sample's");
    if (st == ahrs::lib::Status::Backwards) throw py::value_error("t_s: before the previous sample's");
    return quat_tuple(est_->quaternion());
  }

  ahrs::lib::Estimator& get() { return *est_; }
  const std::string& name() const { return name_; }

 private:
  std::unique_ptr<ahrs::lib::Estimator> est_;
  std::string name_;
  float dt_;
};

struct RunResult {
  py::array_t<float> quat, euler_deg;
  py::array_t<std::uint32_t> flags;
};

F32 rows3(const py::object& o, const char* what, py::ssize_t n) {
  F32 a = py::cast<F32>(o);
  if (a.ndim() != 2 || a.shape(1) != 3 || (n >= 0 && a.shape(0) != n))
    throw py::value_error(std::string(what) + ": expected an (N, 3) array" +
                          (n >= 0 ? " with N = " + std::to_string(n) : std::string()));
  return a;
}

RunResult run(const std::string& name, const py::object& t_s, const py::object& gyr, const py::object& acc,
              const py::object& mag, const std::optional<std::string>& params, const py::object& mag_state,
              bool mag_hold, const std::optional<std::string>& calibration) {
  auto est = make_estimator(name, params);
  ahrs::lib::Conditioning c = est->conditioning();
  std::string error;
  if (calibration && !ahrs::lib::load_calibration(*calibration, c, error)) throw py::value_error(error);
  c.mag_hold = mag_hold;
  if (!est->set_conditioning(c, error)) throw py::value_error(error);
  const F64 t = py::cast<F64>(t_s);
  if (t.ndim() != 1) throw py::value_error("t_s: expected an (N,) array of seconds");
  const py::ssize_t n = t.shape(0);
  const F32 g = rows3(gyr, "gyr", n), a = rows3(acc, "acc", n);
  std::optional<F32> m;
  if (!mag.is_none()) m = rows3(mag, "mag", n);
  std::optional<U8> ms;
  if (!mag_state.is_none()) {
    ms = py::cast<U8>(mag_state);
    if (ms->ndim() != 1 || ms->shape(0) != n)
      throw py::value_error("mag_state: expected an (N,) array of 0 (fresh), 1 (held), 2 (invalid)");
  }
  RunResult r{py::array_t<float>({n, py::ssize_t{4}}), py::array_t<float>({n, py::ssize_t{3}}),
              py::array_t<std::uint32_t>(n)};
  float* q = r.quat.mutable_data();
  float* e = r.euler_deg.mutable_data();
  std::uint32_t* f = r.flags.mutable_data();
  const float* mp = m ? m->data() : nullptr;
  const std::uint8_t* msp = ms ? ms->data() : nullptr;
  bool ok = false;
  {
    py::gil_scoped_release nogil;
    ok = ahrs::lib::run(*est, static_cast<std::size_t>(n), t.data(), g.data(), a.data(), mp, msp, q, f, e,
                        error);
  }
  if (!ok) throw py::value_error(error);
  return r;
}

struct PyRecording {
  std::string path;
  double rate_hz = 0.0;
  bool mag_hold = false;
  py::dict metadata;
  py::array_t<double> t_s;
  py::array_t<float> gyr, acc, mag, ref_q;
  py::array_t<std::int8_t> moving;
  py::array_t<std::uint8_t> mag_state;
  py::list warnings;
};

template <class T, std::size_t K>
py::array_t<float> rows_of(const std::vector<std::array<T, K>>& v) {
  py::array_t<float> a({static_cast<py::ssize_t>(v.size()), static_cast<py::ssize_t>(K)});
  float* p = a.mutable_data();
  for (std::size_t i = 0; i < v.size(); ++i)
    for (std::size_t k = 0; k < K; ++k) p[K * i + k] = v[i][k];
  return a;
}

PyRecording read_replay(const std::string& path) {
  ahrs::lib::Recording r;
  std::string error;
  bool ok = false;
  {
    py::gil_scoped_release nogil;
    ok = ahrs::lib::read_recording(path, r, error);
  }
  if (!ok) throw py::value_error(error);
  PyRecording p;
  p.path = r.path;
  p.rate_hz = r.rate_hz;
  p.mag_hold = r.mag_hold;
  for (const auto& [k, v] : r.metadata) p.metadata[py::str(k)] = v;
  p.t_s = py::array_t<double>(static_cast<py::ssize_t>(r.t_s.size()), r.t_s.data());
  p.gyr = rows_of(r.gyr_rads);
  p.acc = rows_of(r.acc_ms2);
  p.mag = rows_of(r.mag_uT);
  p.ref_q = rows_of(r.ref_q);
  p.moving = py::array_t<std::int8_t>(static_cast<py::ssize_t>(r.moving.size()), r.moving.data());
  p.mag_state = py::array_t<std::uint8_t>(static_cast<py::ssize_t>(r.mag_state.size()), r.mag_state.data());
  for (const auto& w : r.warnings) p.warnings.append(w);
  return p;
}

py::dict broad_rmse(const py::object& quat, const py::object& ref_q, const py::object& moving) {
  const F32 q = py::cast<F32>(quat), r = py::cast<F32>(ref_q);
  const auto mv = py::cast<py::array_t<std::int8_t, py::array::c_style | py::array::forcecast>>(moving);
  if (q.ndim() != 2 || q.shape(1) != 4 || r.ndim() != 2 || r.shape(1) != 4 || r.shape(0) != q.shape(0) ||
      mv.ndim() != 1 || mv.shape(0) != q.shape(0))
    throw py::value_error("broad_rmse: expected quat (N, 4), ref_q (N, 4) and moving (N,)");
  const ahrs::lib::BroadRmse b =
      ahrs::lib::broad_rmse(static_cast<std::size_t>(q.shape(0)), q.data(), r.data(), mv.data());
  py::dict d;
  d["total_deg"] = b.total_deg;
  d["heading_deg"] = b.heading_deg;
  d["inclination_deg"] = b.inclination_deg;
  d["n"] = b.n;
  return d;
}

void bind_health(py::module_& m) {
  py::class_<ahrs::lib::Health>(m, "Health",
                                "The health of the last step, decoded from its flags (ahrsfw.FLAG_*).")
      .def_readonly("flags", &ahrs::lib::Health::flags, "the raw flag bits (ahrsfw.FLAG_*)")
      .def_readonly("attitude_valid", &ahrs::lib::Health::attitude_valid,
                    "the quaternion may be used (not initialising, frozen, stalled, gyro invalid)")
      .def_readonly("heading_valid", &ahrs::lib::Health::heading_valid,
                    "the attitude and its heading may be used")
      .def_readonly("initialising", &ahrs::lib::Health::initialising, "still in the start-up window")
      .def_readonly("rest", &ahrs::lib::Health::rest, "robust: the rest detector says the sensor is still")
      .def_readonly("acc_rejected", &ahrs::lib::Health::acc_rejected, "the accelerometer sample was not used")
      .def_readonly("mag_rejected", &ahrs::lib::Health::mag_rejected, "the magnetometer sample was unusable")
      .def_readonly("mag_disturbed", &ahrs::lib::Health::mag_disturbed,
                    "robust: the field is outside the learned norm/dip and was not used")
      .def_readonly("mag_stale", &ahrs::lib::Health::mag_stale, "no fresh magnetometer sample (or 6-axis)")
      .def_readonly("gyro_invalid", &ahrs::lib::Health::gyro_invalid, "the gyro sample was not usable")
      .def_readonly("mag_age_s", &ahrs::lib::Health::mag_age_s,
                    "robust: time since the last accepted magnetometer update [s]")
      .def("__repr__", [](const ahrs::lib::Health& h) {
        return "Health(flags=" + std::to_string(h.flags) +
               ", attitude_valid=" + (h.attitude_valid ? "True" : "False") +
               ", heading_valid=" + (h.heading_valid ? "True" : "False") +
               ", rest=" + (h.rest ? "True" : "False") +
               ", mag_disturbed=" + (h.mag_disturbed ? "True" : "False") + ")";
      });
}

void bind_estimator(py::module_& m) {
  py::class_<PyEstimator>(m, "Estimator", R"doc(
One estimator of libahrs-core, stepped one sample at a time.

Estimator(name="robust", rate_hz=100.0, params=None, calibration=None)
  name:        "robust" (the default of `ahrs`), "ekf" or "ekf+comp"
  rate_hz:     the sample rate [Hz]: the time step of update() without t_s / dt_s
  params:      None (the built-in parameters `ahrs` ships) or the path of a params TOML
               (as written by `ahrs tune`), read on top of them
  calibration: None or the path of a calibration file (written by `ahrs calibrate`), applied to
               every sample in the sensor frame before the estimator

Frames and units: sensor (= body) frame; gyro [rad/s], specific force [m/s^2], field [uT].
The quaternion turns body vectors into ENU (x east, y north, z up), (w, x, y, z), w >= 0.
6-axis (no magnetometer): "robust" runs without a heading (FLAG_NO_HEADING); "ekf" and "ekf+comp"
initialise by TRIAD, which needs the field: without one they stay initialising.
)doc")
      .def(py::init<const std::string&, double, const std::optional<std::string>&,
                    const std::optional<std::string>&>(),
           py::arg("name") = "robust", py::arg("rate_hz") = 100.0, py::arg("params") = py::none(),
           py::arg("calibration") = py::none())
      .def("update", &PyEstimator::update, py::arg("gyr"), py::arg("acc"), py::arg("mag") = py::none(),
           py::kw_only(), py::arg("t_s") = py::none(), py::arg("dt_s") = py::none(), R"doc(
update(gyr, acc, mag=None, *, t_s=None, dt_s=None) -> (w, x, y, z)

One sample: gyr [rad/s], acc [m/s^2], mag [uT] (None: 6-axis, no heading), each three numbers
(tuple, list or array), sensor frame. The time: t_s (timestamp [s]: dt from the timestamps in whole
nanoseconds, as `ahrs replay` and ahrsfw.run do), else dt_s [s] after the previous sample, else
1 / rate_hz. Returns the body -> ENU quaternion (w, x, y, z). Raises ValueError for a t_s equal to
(within 1 ns) or before the previous one (the sample is not used).
)doc")
      .def(
          "reset", [](PyEstimator& e) { e.get().reset(); }, "Back to the state after construction.")
      .def_property_readonly("name", &PyEstimator::name, "the estimator's name")
      .def_property_readonly(
          "quat", [](PyEstimator& e) { return quat_tuple(e.get().quaternion()); },
          "the last quaternion, body -> ENU, (w, x, y, z)")
      .def_property_readonly(
          "euler_deg", [](PyEstimator& e) { return e.get().euler_deg(); },
          "the last ZYX (roll, pitch, yaw) [deg] in the estimator's navigation frame (ENU: yaw "
          "counter-clockwise from east)")
      .def_property_readonly(
          "euler_comp_deg", [](PyEstimator& e) { return e.get().output().euler_comp_deg; },
          "ekf+comp: the compensated (roll, pitch, yaw) [deg]; others: = euler_deg")
      .def_property_readonly(
          "gyro_bias", [](PyEstimator& e) { return e.get().gyro_bias_rads(); },
          "the gyro bias subtracted from the last sample (x, y, z) [rad/s], sensor frame")
      .def_property_readonly(
          "flags", [](PyEstimator& e) { return e.get().flags(); },
          "the last step's flag bits (ahrsfw.FLAG_*)")
      .def_property_readonly(
          "health", [](PyEstimator& e) { return e.get().health(); },
          "ahrsfw.Health of the last step (rest, magnetometer, accelerometer, validity)");
}

void bind_batch(py::module_& m) {
  py::class_<RunResult>(m, "RunResult", "The result of ahrsfw.run.")
      .def_readonly("quat", &RunResult::quat, "(N, 4) float32: body -> ENU quaternions (w, x, y, z)")
      .def_readonly("flags", &RunResult::flags, "(N,) uint32: flag bits per sample (ahrsfw.FLAG_*)")
      .def_readonly("euler_deg", &RunResult::euler_deg,
                    "(N, 3) float32: ZYX roll, pitch, yaw [deg], navigation frame");
  m.def("run", &run, py::arg("name"), py::arg("t_s"), py::arg("gyr"), py::arg("acc"),
        py::arg("mag") = py::none(), py::arg("params") = py::none(), py::kw_only(),
        py::arg("mag_state") = py::none(), py::arg("mag_hold") = false, py::arg("calibration") = py::none(),
        R"doc(
run(name, t_s, gyr, acc, mag=None, params=None, *, mag_state=None, mag_hold=False, calibration=None) -> RunResult

The estimator `name` ("robust", "ekf", "ekf+comp") over a whole recording, the loop in C++ with the
GIL released: t_s (N,) timestamps [s]; gyr [rad/s], acc [m/s^2], mag [uT] (N, 3) arrays, sensor
frame (mag None: 6-axis); params None (built-in) or a params TOML path; mag_state (N,) 0 fresh /
1 held / 2 invalid (None: finite = fresh); mag_hold: held values are used (the recording's
`mag_hold`); calibration: a calibration file path. The same numbers as `ahrs replay FILE --out
EST.csv` (with read_replay's mag_state and mag_hold). Returns .quat (N, 4), .flags (N,), .euler_deg
(N, 3). Raises ValueError for bad shapes, parameters, or a duplicate / backwards timestamp.
)doc");
}

void bind_recording(py::module_& m) {
  py::class_<PyRecording>(m, "Recording", "A replay CSV read by ahrsfw.read_replay (units of the file).")
      .def_readonly("path", &PyRecording::path)
      .def_readonly("rate_hz", &PyRecording::rate_hz, "the `rate_hz` metadata, else 1 / median dt [Hz]")
      .def_readonly("mag_hold", &PyRecording::mag_hold,
                    "the recording's `mag_hold` metadata (False if absent)")
      .def_readonly("metadata", &PyRecording::metadata, "the `# key: value` lines")
      .def_readonly("t_s", &PyRecording::t_s, "(N,) float64 timestamps [s]")
      .def_readonly("gyr", &PyRecording::gyr, "(N, 3) float32 angular rate [rad/s], sensor frame")
      .def_readonly("acc", &PyRecording::acc, "(N, 3) float32 specific force [m/s^2], sensor frame")
      .def_readonly("mag", &PyRecording::mag, "(N, 3) float32 magnetic field [uT], sensor frame")
      .def_readonly("ref_q", &PyRecording::ref_q,
                    "(N, 4) float32 reference quaternion sensor -> ENU (w, x, y, z); NaN: none")
      .def_readonly("moving", &PyRecording::moving, "(N,) int8 moving flag (1 moving, 0 not, -1 no column)")
      .def_readonly("mag_state", &PyRecording::mag_state,
                    "(N,) uint8 0 fresh, 1 held, 2 invalid (for ahrsfw.run)")
      .def_readonly("warnings", &PyRecording::warnings, "the reader's warnings")
      .def("__len__", [](const PyRecording& r) { return r.t_s.size(); });
  m.def("read_replay", &read_replay, py::arg("path"), R"doc(
read_replay(path) -> Recording

Reads a replay CSV (plain or gzip, REPLAY_FORMAT.md) with the reader of `ahrs replay`: every rule of
the format enforced, errors "file:line:column: ..." as ValueError.
)doc");
  m.def("broad_rmse", &broad_rmse, py::arg("quat"), py::arg("ref_q"), py::arg("moving"), R"doc(
broad_rmse(quat, ref_q, moving) -> dict(total_deg, heading_deg, inclination_deg, n)

BROAD's RMSE [deg] of quat (N, 4) against ref_q (N, 4), both body -> ENU, over the samples with
moving == 1 and a finite reference: the figures `ahrs replay` prints.
)doc");
}

}  // namespace

PYBIND11_MODULE(ahrsfw, m) {
  m.doc() = R"doc(ahrsfw: the attitude estimators of the MPU-9250 AHRS firmware `ahrs` (libahrs-core).

  est = ahrsfw.Estimator("robust", rate_hz=200.0)        # or "ekf", "ekf+comp"; params="tuned.toml"
  q = est.update(gyr_rads, acc_ms2, mag_uT)               # (w, x, y, z), body -> ENU
  rec = ahrsfw.read_replay("trial.csv.gz")                 # .t_s, .gyr, .acc, .mag, .ref_q, .moving
  res = ahrsfw.run("robust", rec.t_s, rec.gyr, rec.acc, rec.mag)   # .quat (N, 4), .flags (N,)

Units: gyro rad/s, specific force m/s^2, field uT, time s; sensor (= body) frame in, ENU
(x east, y north, z up) out. Same numbers as `ahrs replay`, float on every step.
)doc";
  m.attr("__version__") = ahrs::lib::version();
  m.attr("estimator_names") = std::string(ahrs::lib::estimator_names());
  m.attr("default_estimator") = std::string(ahrs::lib::default_estimator());
  namespace c = ahrs::core;
  const std::pair<const char*, std::uint32_t> flags[] = {{"FLAG_INITIALISING", c::kFlagInitialising},
                                                         {"FLAG_ACC_REJECTED", c::kFlagAccRejected},
                                                         {"FLAG_MAG_REJECTED", c::kFlagMagRejected},
                                                         {"FLAG_MAG_STALE", c::kFlagMagStale},
                                                         {"FLAG_GYRO_INVALID", c::kFlagGyroInvalid},
                                                         {"FLAG_DT_CLAMPED", c::kFlagDtClamped},
                                                         {"FLAG_REST", c::kFlagRest},
                                                         {"FLAG_MAG_DISTURBED", c::kFlagMagDisturbed},
                                                         {"FLAG_MAG_OFFSET", c::kFlagMagOffset},
                                                         {"FLAG_STATE_RESET", c::kFlagStateReset},
                                                         {"FLAG_SENSOR_FROZEN", c::kFlagSensorFrozen},
                                                         {"FLAG_STALL", c::kFlagStall},
                                                         {"FLAG_NO_HEADING", c::kFlagNoHeading}};
  for (const auto& [name, bit] : flags) m.attr(name) = bit;
  bind_health(m);
  bind_estimator(m);
  bind_batch(m);
  bind_recording(m);
}
