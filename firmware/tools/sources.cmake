# firmware/tools (TOOLS engineer): replay CSV I/O, params files, replay / tune / eval commands.
list(APPEND AHRS_FIRMWARE_SOURCES
  ${CMAKE_CURRENT_LIST_DIR}/replay_csv.cpp
  ${CMAKE_CURRENT_LIST_DIR}/params_file.cpp
  ${CMAKE_CURRENT_LIST_DIR}/evaluation.cpp
  ${CMAKE_CURRENT_LIST_DIR}/report.cpp
  ${CMAKE_CURRENT_LIST_DIR}/replay_cmd.cpp
  ${CMAKE_CURRENT_LIST_DIR}/tune_cmd.cpp
  ${CMAKE_CURRENT_LIST_DIR}/eval_cmd.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/generated/default_params.cpp
)
# The built-in defaults: default_params.toml compiled into the program (re-run cmake on change).
file(READ ${CMAKE_CURRENT_LIST_DIR}/default_params.toml AHRS_DEFAULT_PARAMS_TOML)
configure_file(${CMAKE_CURRENT_LIST_DIR}/default_params.cpp.in
               ${CMAKE_CURRENT_BINARY_DIR}/generated/default_params.cpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_LIST_DIR}/default_params.toml)
