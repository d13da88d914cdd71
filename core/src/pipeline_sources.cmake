# sample pipeline sources: the sample conditioner (calibration, mount, dt, magnetometer hold) and
# the attitude report (every output frame, built once); the calibration fits whose result the
# conditioner applies, and the online magnetometer fit (mag_learner) that replaces them in place.
list(APPEND AHRS_CORE_SOURCES
  ${CMAKE_CURRENT_LIST_DIR}/sample_conditioner.cpp
  ${CMAKE_CURRENT_LIST_DIR}/gyro_check.cpp
  ${CMAKE_CURRENT_LIST_DIR}/attitude_report.cpp
  ${CMAKE_CURRENT_LIST_DIR}/frozen_sensor.cpp
  ${CMAKE_CURRENT_LIST_DIR}/calibration_fit.cpp
  ${CMAKE_CURRENT_LIST_DIR}/gyro_temperature.cpp
  ${CMAKE_CURRENT_LIST_DIR}/mag_learner.cpp
)
