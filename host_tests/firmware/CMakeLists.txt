# tests of firmware/run (the `ahrs run` program: encoders, config, loop, interop)
ahrs_add_test(firmware_run_unit_tests
  SOURCES test_telemetry.cpp test_config.cpp test_loop.cpp test_run_device.cpp
  LIBS ahrs_firmware
  LABELS firmware unit)
