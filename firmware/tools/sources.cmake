# firmware/tools: the offline commands replay, tune, eval and bench over core/ and firmware/io.
list(APPEND AHRS_FIRMWARE_TOOLS_SOURCES
  ${CMAKE_CURRENT_LIST_DIR}/evaluation.cpp
  ${CMAKE_CURRENT_LIST_DIR}/progress.cpp
  ${CMAKE_CURRENT_LIST_DIR}/report.cpp
  ${CMAKE_CURRENT_LIST_DIR}/replay_cmd.cpp
  ${CMAKE_CURRENT_LIST_DIR}/tune_cmd.cpp
  ${CMAKE_CURRENT_LIST_DIR}/eval_cmd.cpp
  ${CMAKE_CURRENT_LIST_DIR}/bench_main.cpp
  ${CMAKE_CURRENT_LIST_DIR}/calibrate_cmd.cpp
  ${CMAKE_CURRENT_LIST_DIR}/params_cmd.cpp
)
# The figures (ahrs replay --plot, ahrs eval --plots): plot.cpp finds scripts/plot_attitude.py in
# the source tree when it is not installed beside the binary (../share/ahrs) or in /usr/share/ahrs.
list(APPEND AHRS_FIRMWARE_TOOLS_SOURCES ${CMAKE_CURRENT_LIST_DIR}/plot.cpp)
set_source_files_properties(${CMAKE_CURRENT_LIST_DIR}/plot.cpp PROPERTIES
  COMPILE_DEFINITIONS "AHRS_SOURCE_SCRIPTS_DIR=\"${CMAKE_SOURCE_DIR}/scripts\"")
