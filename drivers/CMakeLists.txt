# ahrs_drivers: MPU-9250 / AK8963 register maps, driver, simulated chip. hal interfaces only:
# it does not link ahrs_hal_linux, so no Linux backend header is reachable from here.
add_library(ahrs_drivers STATIC
  src/synthetic_motion.cpp
  src/sim_mpu9250.cpp
  src/mpu9250.cpp
  src/mag_adapter.cpp
  src/ak8963.cpp
  src/bus_accounting.cpp
)
target_include_directories(ahrs_drivers PUBLIC include)
target_link_libraries(ahrs_drivers PUBLIC ahrs_hal PRIVATE ahrs_warnings)
