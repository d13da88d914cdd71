# firmware/io: what both the program (`ahrs run`) and the tools read and write: the replay CSV
# reader and writers, the estimator parameter files (and the built-in defaults), the recording
# that feeds a simulated chip.
list(APPEND AHRS_FIRMWARE_IO_SOURCES
  ${CMAKE_CURRENT_LIST_DIR}/replay_csv.cpp
  ${CMAKE_CURRENT_LIST_DIR}/csv_writers.cpp
  ${CMAKE_CURRENT_LIST_DIR}/params_file.cpp
  ${CMAKE_CURRENT_LIST_DIR}/calibration_file.cpp
  ${CMAKE_CURRENT_LIST_DIR}/toml_precheck.cpp
  ${CMAKE_CURRENT_LIST_DIR}/text_escape.cpp
  ${CMAKE_CURRENT_LIST_DIR}/shown.cpp
  ${CMAKE_CURRENT_LIST_DIR}/recording_source.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/generated/default_params.cpp
)
# The built-in defaults: firmware/tools/default_params.toml (the tuned parameter set) compiled into
# the program (re-run cmake on change).
file(READ ${CMAKE_CURRENT_LIST_DIR}/../tools/default_params.toml AHRS_DEFAULT_PARAMS_TOML)
configure_file(${CMAKE_CURRENT_LIST_DIR}/default_params.cpp.in
               ${CMAKE_CURRENT_BINARY_DIR}/generated/default_params.cpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_LIST_DIR}/../tools/default_params.toml)
