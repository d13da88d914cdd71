# `ahrs bench` (owner: core)
list(APPEND AHRS_FIRMWARE_SOURCES
  ${CMAKE_CURRENT_LIST_DIR}/bench_main.cpp
)
