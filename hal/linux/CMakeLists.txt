# ahrs_hal_linux: the Linux backends (i2c-dev, spidev, libgpiod, clock_nanosleep, termios, files).
add_library(ahrs_hal_linux STATIC
  src/util.cpp
  src/ioctl_hook.cpp
  src/linux_clock.cpp
  src/i2c_bus.cpp
  src/spi_bus.cpp
  src/gpio_data_ready.cpp
  src/serial_port.cpp
  src/file_sinks.cpp
  src/open_sink.cpp
  src/net_sinks.cpp
)
target_include_directories(ahrs_hal_linux PUBLIC include)
target_link_libraries(ahrs_hal_linux PUBLIC ahrs_hal PRIVATE ahrs_warnings)
if(AHRS_HAVE_GPIOD)
  target_compile_definitions(ahrs_hal_linux PUBLIC AHRS_HAVE_GPIOD=1)
  target_link_libraries(ahrs_hal_linux PRIVATE ${GPIOD_LIBRARY})
endif()
