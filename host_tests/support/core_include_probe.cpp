// Compiled with exactly the include paths of ahrs_core. It must NOT compile: core/ cannot see
// hal/ headers. The ctest layering.core_cannot_include_hal expects this build to fail.
#include "ahrs/hal/status.hpp"
int probe() { return 0; }
