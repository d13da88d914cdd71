# metrics sources: BROAD / paper metrics and least squares.
list(APPEND AHRS_CORE_SOURCES
  ${CMAKE_CURRENT_LIST_DIR}/metrics.cpp
  ${CMAKE_CURRENT_LIST_DIR}/lsq.cpp
)
