// Steps the default estimator over a synthetic still sample stream (C++ API) and prints the last
// quaternion and flags: "robust q=w,x,y,z flags=N".
#include <ahrs/ahrs_core.hpp>

#include <cstdio>
#include <string>

int main() {
  ahrs::lib::Estimator est;
  std::string error;
  if (!est.configure("robust", error)) {
    std::fprintf(stderr, "configure: %s\n", error.c_str());
    return 1;
  }
  const ahrs::lib::Vec3f gyr{0.0f, 0.0f, 0.0f}, acc{0.0f, 0.0f, 9.81f}, mag{0.0f, 20.0f, -40.0f};
  for (int i = 0; i < 2000; ++i) {
    if (est.update(0.005f, gyr, acc, &mag) != ahrs::lib::Status::Ok) return 1;
  }
  const ahrs::lib::Quatf q = est.quaternion();
  std::printf("robust q=%.6f,%.6f,%.6f,%.6f flags=%u valid=%d\n", static_cast<double>(q[0]),
              static_cast<double>(q[1]), static_cast<double>(q[2]), static_cast<double>(q[3]), est.flags(),
              est.health().heading_valid ? 1 : 0);
  return 0;
}
