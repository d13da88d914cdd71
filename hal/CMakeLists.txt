# ahrs_hal: the interfaces (register bus, data-ready, clock, byte sink) and OS-free helpers.
add_library(ahrs_hal STATIC
  src/status.cpp
  src/periodic_timer.cpp
)
target_include_directories(ahrs_hal PUBLIC include)
target_link_libraries(ahrs_hal PRIVATE ahrs_warnings)

# ahrs_hal_linux: the Linux backends (i2c-dev, spidev, libgpiod, clock_nanosleep, termios, files).
add_subdirectory(linux)
