# Tests of hal/: the OS-free PeriodicTimer with fake clocks, and every Linux backend where a
# host (or qemu-user) can test it: termios on openpty pairs, error paths on missing or wrong
# devices, the exact I2C/SPI transfer layout through a fake ioctl, file and stdout sinks.
ahrs_add_test(hal_timer_test
  SOURCES periodic_timer_test.cpp status_test.cpp
  LIBS ahrs_hal
  LABELS hal)
ahrs_add_test(hal_linux_test
  SOURCES serial_pty_test.cpp device_errors_test.cpp bus_transfer_test.cpp
          gpio_fake_test.cpp file_sinks_test.cpp linux_clock_test.cpp net_sinks_test.cpp
  LIBS ahrs_hal_linux
  LABELS hal)
