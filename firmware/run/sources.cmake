list(APPEND AHRS_FIRMWARE_SOURCES
  ${CMAKE_CURRENT_LIST_DIR}/telemetry.cpp
  ${CMAKE_CURRENT_LIST_DIR}/config.cpp
  ${CMAKE_CURRENT_LIST_DIR}/loop.cpp
  ${CMAKE_CURRENT_LIST_DIR}/recording_source.cpp
)
# The device start-up needs the MPU-9250 driver (drivers/src/mpu9250.cpp); until it is in the
# drivers library, `ahrs run` stays the stub that says so.
if(EXISTS ${CMAKE_SOURCE_DIR}/drivers/src/mpu9250.cpp)
  list(APPEND AHRS_FIRMWARE_SOURCES
    ${CMAKE_CURRENT_LIST_DIR}/devices.cpp
    ${CMAKE_CURRENT_LIST_DIR}/run_command.cpp)
else()
  list(APPEND AHRS_FIRMWARE_SOURCES ${CMAKE_CURRENT_LIST_DIR}/run_stub.cpp)
endif()
