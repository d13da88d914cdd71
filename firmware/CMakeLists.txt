# ahrs_firmware: everything of the program but main(); the program `ahrs`.
# Source lists are explicit and split by owner: tools/sources.cmake (replay, tune, eval, bench,
# replay CSV I/O), tools/bench.cmake (bench) and run/sources.cmake (the timed loop, config, telemetry, recording).
set(AHRS_FIRMWARE_SOURCES)
include(${CMAKE_CURRENT_LIST_DIR}/tools/sources.cmake)
include(${CMAKE_CURRENT_LIST_DIR}/tools/bench.cmake)
include(${CMAKE_CURRENT_LIST_DIR}/run/sources.cmake)

add_library(ahrs_firmware STATIC ${AHRS_FIRMWARE_SOURCES})
target_include_directories(ahrs_firmware PUBLIC include)
target_link_libraries(ahrs_firmware
  PUBLIC ahrs_core ahrs_drivers ahrs_hal ahrs_hal_linux CLI11::CLI11 ahrs_tomlpp ZLIB::ZLIB
  PRIVATE ahrs_warnings)
target_compile_definitions(ahrs_firmware PUBLIC AHRS_VERSION="${PROJECT_VERSION}")

add_executable(ahrs src/main.cpp)
target_link_libraries(ahrs PRIVATE ahrs_firmware ahrs_warnings)
install(TARGETS ahrs RUNTIME DESTINATION bin)

include(${CMAKE_CURRENT_LIST_DIR}/packaging/packaging.cmake OPTIONAL)
