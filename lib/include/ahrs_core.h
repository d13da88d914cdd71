/* libahrs-core's C API: the estimators of `ahrs` (robust, ekf, ekf+comp) for C programs and FFI.
 *
 *   #include <ahrs_core.h>
 *   static _Alignas(AHRS_CORE_STATE_ALIGN) unsigned char buf[AHRS_CORE_STATE_BYTES];
 *   char err[256];
 *   ahrs_core* e = ahrs_core_create(buf, sizeof buf, "robust", NULL, err, sizeof err);
 *   if (!e) { fprintf(stderr, "%s\n", err); ... }
 *   ahrs_core_update(e, 0.005f, gyr_rads, acc_ms2, mag_uT);   (mag_uT NULL: 6-axis)
 *   float q[4]; ahrs_core_quaternion(e, q);                   (body -> ENU, w x y z)
 *   ahrs_core_destroy(e);
 *
 * The state lives in the caller's buffer (AHRS_CORE_STATE_BYTES bytes, aligned to
 * AHRS_CORE_STATE_ALIGN): the library never calls malloc for it. ahrs_core_create parses the
 * parameters (the built-in TOML or params_path) with a C++ TOML reader, which allocates while it
 * parses; ahrs_core_update and the getters never allocate. No function throws or exits.
 * Units: gyro [rad/s], specific force [m/s^2], field [uT], time [s]; sensor (= body) frame.
 * The quaternion turns body vectors into ENU (x east, y north, z up), scalar first, w >= 0.
 * Same numbers as the C++ API (ahrs/ahrs_core.hpp) and `ahrs replay`. */
#ifndef AHRS_CORE_H
#define AHRS_CORE_H

#include <stddef.h> /* NOLINT(modernize-deprecated-headers): a C header */
#include <stdint.h> /* NOLINT(modernize-deprecated-headers): a C header */

#ifdef __cplusplus
extern "C" {
#endif

#define AHRS_CORE_API_C __attribute__((visibility("default")))

/* The caller-supplied state buffer: at least this many bytes, aligned to AHRS_CORE_STATE_ALIGN.
 * ahrs_core_state_bytes() returns what this library needs (<= AHRS_CORE_STATE_BYTES). */
#define AHRS_CORE_STATE_BYTES 3072
#define AHRS_CORE_STATE_ALIGN 64

/* Return values of ahrs_core_update / ahrs_core_update_at. */
#define AHRS_CORE_OK 0
#define AHRS_CORE_DUPLICATE 1      /* same timestamp (within 1 ns) as the previous sample: not stepped */
#define AHRS_CORE_BACKWARDS 2      /* earlier than the previous sample: not stepped */
#define AHRS_CORE_NOT_CONFIGURED 3 /* a NULL handle */

/* Magnetometer state of a sample (ahrs_core_update_at). */
#define AHRS_CORE_MAG_FRESH 0
#define AHRS_CORE_MAG_HELD 1 /* used only when the conditioner holds the field (ahrs_core_set_mag_hold) */
#define AHRS_CORE_MAG_INVALID 2

/* The flag bits of ahrs_core_flags (estimator.hpp's OutputFlag). */
#define AHRS_CORE_FLAG_INITIALISING (1u << 0)
#define AHRS_CORE_FLAG_ACC_REJECTED (1u << 1)
#define AHRS_CORE_FLAG_MAG_REJECTED (1u << 2)
#define AHRS_CORE_FLAG_MAG_STALE (1u << 3)
#define AHRS_CORE_FLAG_GYRO_INVALID (1u << 4)
#define AHRS_CORE_FLAG_DT_CLAMPED (1u << 5)
#define AHRS_CORE_FLAG_REST (1u << 6)
#define AHRS_CORE_FLAG_MAG_DISTURBED (1u << 7)
#define AHRS_CORE_FLAG_MAG_OFFSET (1u << 8)
#define AHRS_CORE_FLAG_STATE_RESET (1u << 9)
#define AHRS_CORE_FLAG_SENSOR_FROZEN (1u << 10)
#define AHRS_CORE_FLAG_STALL (1u << 11)
#define AHRS_CORE_FLAG_NO_HEADING (1u << 12)

typedef struct ahrs_core ahrs_core; /* opaque; lives in the caller's buffer */

/* The last step's output. */
typedef struct ahrs_core_output {
  float q[4];              /* body -> ENU, w x y z */
  float euler_deg[3];      /* ZYX roll, pitch, yaw [deg] (nav frame of the parameters, ENU by default) */
  float euler_comp_deg[3]; /* after the compensator (ekf+comp), else = euler_deg */
  float gyro_bias_rads[3]; /* the gyro bias subtracted from this sample [rad/s] */
  uint32_t flags;          /* AHRS_CORE_FLAG_* */
  float mag_age_s;         /* robust: time since the last accepted magnetometer update [s] */
  int attitude_valid;      /* 1: q may be used */
  int heading_valid;       /* 1: and its heading too */
} ahrs_core_output;

AHRS_CORE_API_C const char* ahrs_core_version(void);         /* "0.1.0" */
AHRS_CORE_API_C size_t ahrs_core_state_bytes(void);          /* the bytes the state needs */
AHRS_CORE_API_C const char* ahrs_core_estimator_names(void); /* "ekf|ekf+comp|robust" */

/* Creates the estimator `name` ("robust", "ekf", "ekf+comp"; NULL or "" = the params file's, else
 * "robust") in buf with the built-in parameters, or with params_path (a params TOML as written by
 * `ahrs tune`, read on top of them) when not NULL. Returns the handle (== buf), or NULL with the
 * reason in err (err may be NULL; the message is cut to err_bytes - 1). */
AHRS_CORE_API_C ahrs_core* ahrs_core_create(void* buf, size_t buf_bytes, const char* name,
                                            const char* params_path, char* err, size_t err_bytes);
/* Reads a calibration file (written by `ahrs calibrate`) and applies it in front of the
 * estimator (resets the state). 0 on success, else -1 with err set. */
AHRS_CORE_API_C int ahrs_core_load_calibration(ahrs_core* e, const char* path, char* err, size_t err_bytes);
/* Sets the mount rotation (row-major 3x3, v_body = mount * v_sensor; resets the state). 0 or -1. */
AHRS_CORE_API_C int ahrs_core_set_mount(ahrs_core* e, const float mount[9], char* err, size_t err_bytes);
/* Held magnetometer values are fed again (1) or skipped (0, the default). Resets the state. */
AHRS_CORE_API_C void ahrs_core_set_mag_hold(ahrs_core* e, int hold);
/* Destroys the estimator (the buffer may then be reused). */
AHRS_CORE_API_C void ahrs_core_destroy(ahrs_core* e);
/* Back to the state after creation (the next sample is a first sample). */
AHRS_CORE_API_C void ahrs_core_reset(ahrs_core* e);

/* One sample dt_s after the previous one (ignored on the first); mag_uT NULL: 6-axis. */
AHRS_CORE_API_C int ahrs_core_update(ahrs_core* e, float dt_s, const float gyr_rads[3],
                                     const float acc_ms2[3], const float* mag_uT);
/* One sample at t_s (dt from the timestamps in whole nanoseconds); mag_state AHRS_CORE_MAG_*. */
AHRS_CORE_API_C int ahrs_core_update_at(ahrs_core* e, double t_s, const float gyr_rads[3],
                                        const float acc_ms2[3], const float* mag_uT, int mag_state);

AHRS_CORE_API_C void ahrs_core_quaternion(const ahrs_core* e, float q[4]);
AHRS_CORE_API_C void ahrs_core_euler_deg(const ahrs_core* e, float rpy_deg[3]);
AHRS_CORE_API_C void ahrs_core_gyro_bias(const ahrs_core* e, float bias_rads[3]);
AHRS_CORE_API_C uint32_t ahrs_core_flags(const ahrs_core* e);
AHRS_CORE_API_C void ahrs_core_get_output(const ahrs_core* e, ahrs_core_output* out);

#ifdef __cplusplus
}
#endif

#endif /* AHRS_CORE_H */
