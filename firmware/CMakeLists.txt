# The program `ahrs`, in three libraries with one direction of dependency:
#   ahrs_firmware_io    (firmware/io)    replay CSV, params files, recordings   <- core
#   ahrs_firmware_run   (firmware/run)   `ahrs run`: config, devices, loop, encoders <- io, drivers, hal
#   ahrs_firmware_tools (firmware/tools) replay, tune, eval, bench, calibrate    <- run, io, core
#                       (run: `ahrs calibrate --device` opens the device as `ahrs run` does)
# ahrs_firmware is all of them (what main() and the tests link).
set(AHRS_FIRMWARE_IO_SOURCES)
set(AHRS_FIRMWARE_RUN_SOURCES)
set(AHRS_FIRMWARE_TOOLS_SOURCES)
include(${CMAKE_CURRENT_LIST_DIR}/io/sources.cmake)
include(${CMAKE_CURRENT_LIST_DIR}/run/sources.cmake)
include(${CMAKE_CURRENT_LIST_DIR}/tools/sources.cmake)

add_library(ahrs_firmware_io STATIC ${AHRS_FIRMWARE_IO_SOURCES})
target_include_directories(ahrs_firmware_io PUBLIC include)
target_link_libraries(ahrs_firmware_io PUBLIC ahrs_core ahrs_drivers ahrs_tomlpp ZLIB::ZLIB PRIVATE ahrs_warnings)
target_compile_definitions(ahrs_firmware_io PUBLIC AHRS_VERSION="${PROJECT_VERSION}")

add_library(ahrs_firmware_run STATIC ${AHRS_FIRMWARE_RUN_SOURCES})
target_link_libraries(ahrs_firmware_run
  PUBLIC ahrs_firmware_io ahrs_core ahrs_drivers ahrs_hal ahrs_hal_linux CLI11::CLI11 ahrs_tomlpp
  PRIVATE ahrs_warnings)

# The live view's server (cpp-httplib when found; otherwise `--web` says it is not built in) and
# where a build-tree binary finds the page (firmware/web).
set_property(SOURCE run/web_server.cpp APPEND PROPERTY COMPILE_DEFINITIONS
  AHRS_HAVE_WEB=$<BOOL:${AHRS_HAVE_WEB}> AHRS_WEB_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/web")
if(AHRS_HAVE_WEB)
  target_link_libraries(ahrs_firmware_run PRIVATE ahrs_httplib)
endif()

add_library(ahrs_firmware_tools STATIC ${AHRS_FIRMWARE_TOOLS_SOURCES})
target_link_libraries(ahrs_firmware_tools PUBLIC ahrs_firmware_run ahrs_firmware_io ahrs_core CLI11::CLI11 PRIVATE ahrs_warnings)

add_library(ahrs_firmware INTERFACE)
target_link_libraries(ahrs_firmware INTERFACE ahrs_firmware_run ahrs_firmware_tools ahrs_firmware_io)

add_executable(ahrs src/main.cpp)
target_link_libraries(ahrs PRIVATE ahrs_firmware ahrs_warnings)
install(TARGETS ahrs RUNTIME DESTINATION bin)

# The Debian packages (firmware/packaging/packaging.cmake) are set up by the top-level
# CMakeLists.txt after lib/, whose library and Python packages they include.
