/* The same as consumer.cpp through the C API (state in a static buffer, no malloc). */
#include <ahrs_core.h>
#include <stdio.h>

static _Alignas(AHRS_CORE_STATE_ALIGN) unsigned char state[AHRS_CORE_STATE_BYTES];

int main(void) {
  char err[256];
  ahrs_core* e = ahrs_core_create(state, sizeof state, "robust", NULL, err, sizeof err);
  if (e == NULL) {
    fprintf(stderr, "ahrs_core_create: %s\n", err);
    return 1;
  }
  const float gyr[3] = {0.0f, 0.0f, 0.0f}, acc[3] = {0.0f, 0.0f, 9.81f}, mag[3] = {0.0f, 20.0f, -40.0f};
  for (int i = 0; i < 2000; ++i)
    if (ahrs_core_update(e, 0.005f, gyr, acc, mag) != AHRS_CORE_OK) return 1;
  ahrs_core_output o;
  ahrs_core_get_output(e, &o);
  printf("robust q=%.6f,%.6f,%.6f,%.6f flags=%u valid=%d\n", (double)o.q[0], (double)o.q[1], (double)o.q[2],
         (double)o.q[3], (unsigned)o.flags, o.heading_valid);
  ahrs_core_destroy(e);
  return 0;
}
