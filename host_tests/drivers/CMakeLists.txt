# tests of drivers/ (ahrs_add_test(...))
ahrs_add_test(drivers_test
  SOURCES registers_sim_test.cpp driver_test.cpp faults_test.cpp bus_time_test.cpp synthetic_stress_test.cpp board_test.cpp
  LIBS ahrs_drivers
  LABELS drivers)

# A BROAD recording through the simulated chip: needs the replay CSV reader (firmware/io, ahrs_firmware_io).
ahrs_add_test(drivers_broad_test
  SOURCES broad_register_path_test.cpp
  LIBS ahrs_firmware_io ahrs_drivers
  LABELS drivers)
