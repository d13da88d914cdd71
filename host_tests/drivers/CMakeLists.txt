# tests of drivers/ (ahrs_add_test(...))
ahrs_add_test(drivers_test
  SOURCES registers_sim_test.cpp driver_test.cpp faults_test.cpp bus_time_test.cpp
  LIBS ahrs_drivers
  LABELS drivers)
