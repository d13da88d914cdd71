# firmware/tools: the offline commands replay, tune, eval and bench over core/ and firmware/io.
list(APPEND AHRS_FIRMWARE_TOOLS_SOURCES
  ${CMAKE_CURRENT_LIST_DIR}/evaluation.cpp
  ${CMAKE_CURRENT_LIST_DIR}/report.cpp
  ${CMAKE_CURRENT_LIST_DIR}/replay_cmd.cpp
  ${CMAKE_CURRENT_LIST_DIR}/tune_cmd.cpp
  ${CMAKE_CURRENT_LIST_DIR}/eval_cmd.cpp
  ${CMAKE_CURRENT_LIST_DIR}/bench_main.cpp
  ${CMAKE_CURRENT_LIST_DIR}/calibrate_cmd.cpp
)
