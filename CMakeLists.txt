cmake_minimum_required(VERSION 3.25)
project(ahrs VERSION 0.1.0 DESCRIPTION "MPU-9250 attitude and heading reference system" LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# -O2 everywhere (the cost figures in the README are for gcc -O2), no -DNDEBUG games.
set(CMAKE_CXX_FLAGS_RELEASE "-O2")
set(CMAKE_C_FLAGS_RELEASE "-O2")

option(AHRS_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(AHRS_COVERAGE "Build with gcov coverage instrumentation" OFF)
option(AHRS_BUILD_TESTS "Build the host_tests suites" ON)
option(AHRS_FP_CONTRACT_OFF "Compile with -ffp-contract=off (bit-identical floats across archs)" ON)
set(AHRS_GPIOD "AUTO" CACHE STRING "libgpiod v1 GPIO data-ready backend: AUTO, ON or OFF")
set_property(CACHE AHRS_GPIOD PROPERTY STRINGS AUTO ON OFF)

# Data for tests: ../shared/data/broad unless AHRS_BROAD_DIR says otherwise (also at test time).
set(AHRS_BROAD_DIR "${CMAKE_SOURCE_DIR}/../shared/data/broad" CACHE PATH "BROAD replay files")

# ---- flags -------------------------------------------------------------------------------
add_library(ahrs_warnings INTERFACE)
target_compile_options(ahrs_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wconversion -Wshadow -Wdouble-promotion
  -Wnon-virtual-dtor -Wcast-align -Wimplicit-fallthrough
  -Werror)

if(AHRS_FP_CONTRACT_OFF)
  add_compile_options(-ffp-contract=off)
endif()
if(AHRS_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(AHRS_COVERAGE)
  add_compile_options(--coverage -O0)
  add_link_options(--coverage)
endif()

# ---- dependencies (all from Debian packages) ----------------------------------------------
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(ZLIB REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(PkgConfig)
find_path(TOMLPP_INCLUDE_DIR toml++/toml.h REQUIRED)
add_library(ahrs_tomlpp INTERFACE)
target_include_directories(ahrs_tomlpp SYSTEM INTERFACE ${TOMLPP_INCLUDE_DIR})
target_compile_definitions(ahrs_tomlpp INTERFACE TOML_HEADER_ONLY=1)

# libgpiod: detect the *target* library by linking (the host header is visible to cross compilers).
set(AHRS_HAVE_GPIOD OFF)
if(NOT AHRS_GPIOD STREQUAL "OFF")
  find_library(GPIOD_LIBRARY NAMES gpiod)
  if(GPIOD_LIBRARY)
    include(CheckCXXSourceCompiles)
    set(CMAKE_REQUIRED_LIBRARIES ${GPIOD_LIBRARY})
    check_cxx_source_compiles("#include <gpiod.h>
      int main() { gpiod_chip* c = gpiod_chip_open_by_name(\"x\"); gpiod_chip_close(c); return 0; }"
      AHRS_GPIOD_LINKS)
    unset(CMAKE_REQUIRED_LIBRARIES)
    if(AHRS_GPIOD_LINKS)
      set(AHRS_HAVE_GPIOD ON)
    endif()
  endif()
  if(AHRS_GPIOD STREQUAL "ON" AND NOT AHRS_HAVE_GPIOD)
    message(FATAL_ERROR "AHRS_GPIOD=ON but libgpiod v1 for ${CMAKE_SYSTEM_PROCESSOR} does not link "
                        "(install libgpiod-dev for the target architecture)")
  endif()
endif()
if(AHRS_HAVE_GPIOD)
  message(STATUS "ahrs: GPIO data-ready backend (libgpiod v1): ON (${GPIOD_LIBRARY})")
else()
  message(STATUS "ahrs: GPIO data-ready backend (libgpiod v1): OFF (library for "
                 "${CMAKE_SYSTEM_PROCESSOR} not found or AHRS_GPIOD=OFF); the periodic timer remains")
endif()

# cpp-httplib (the live view, `ahrs run --web`): Debian's is a compiled library (libcpp-httplib.so)
# whose header declares classes by the library's build flags: the -D flags of the target's
# cpp-httplib.pc (OpenSSL, zlib, brotli) are applied, and the target library is detected by linking.
set(AHRS_WEB "AUTO" CACHE STRING "cpp-httplib live view server (ahrs run --web): AUTO, ON or OFF")
set_property(CACHE AHRS_WEB PROPERTY STRINGS AUTO ON OFF)
set(AHRS_HAVE_WEB OFF)
if(NOT AHRS_WEB STREQUAL "OFF")
  find_library(HTTPLIB_LIBRARY NAMES cpp-httplib)
  find_path(HTTPLIB_INCLUDE_DIR httplib.h)
  if(HTTPLIB_LIBRARY AND HTTPLIB_INCLUDE_DIR)
    get_filename_component(_httplib_dir ${HTTPLIB_LIBRARY} DIRECTORY)
    set(HTTPLIB_DEFINITIONS "")
    if(EXISTS ${_httplib_dir}/pkgconfig/cpp-httplib.pc)
      file(STRINGS ${_httplib_dir}/pkgconfig/cpp-httplib.pc _httplib_cflags REGEX "^Cflags:")
      string(REGEX MATCHALL "-D[A-Za-z0-9_=]+" _httplib_defs "${_httplib_cflags}")
      foreach(d ${_httplib_defs})
        string(SUBSTRING ${d} 2 -1 d)
        list(APPEND HTTPLIB_DEFINITIONS ${d})
      endforeach()
    endif()
    include(CheckCXXSourceCompiles)
    set(CMAKE_REQUIRED_LIBRARIES ${HTTPLIB_LIBRARY} pthread)
    set(CMAKE_REQUIRED_INCLUDES ${HTTPLIB_INCLUDE_DIR})
    list(TRANSFORM HTTPLIB_DEFINITIONS PREPEND "-D" OUTPUT_VARIABLE CMAKE_REQUIRED_DEFINITIONS)
    check_cxx_source_compiles("#include <httplib.h>
      int main() { httplib::Server s; s.set_payload_max_length(1); return s.is_valid() ? 0 : 1; }"
      AHRS_HTTPLIB_LINKS)
    unset(CMAKE_REQUIRED_LIBRARIES)
    unset(CMAKE_REQUIRED_INCLUDES)
    unset(CMAKE_REQUIRED_DEFINITIONS)
    if(AHRS_HTTPLIB_LINKS)
      set(AHRS_HAVE_WEB ON)
      add_library(ahrs_httplib INTERFACE)
      target_include_directories(ahrs_httplib SYSTEM INTERFACE ${HTTPLIB_INCLUDE_DIR})
      target_compile_definitions(ahrs_httplib INTERFACE ${HTTPLIB_DEFINITIONS})
      target_link_libraries(ahrs_httplib INTERFACE ${HTTPLIB_LIBRARY} pthread)
    endif()
  endif()
  if(AHRS_WEB STREQUAL "ON" AND NOT AHRS_HAVE_WEB)
    message(FATAL_ERROR "AHRS_WEB=ON but cpp-httplib for ${CMAKE_SYSTEM_PROCESSOR} does not link "
                        "(install libcpp-httplib-dev for the target architecture)")
  endif()
endif()
if(AHRS_HAVE_WEB)
  message(STATUS "ahrs: live view server (cpp-httplib): ON (${HTTPLIB_LIBRARY}; ${HTTPLIB_DEFINITIONS})")
else()
  message(STATUS "ahrs: live view server (cpp-httplib): OFF (library for ${CMAKE_SYSTEM_PROCESSOR} not "
                 "found or AHRS_WEB=OFF); ahrs run --web reports that it is not built in")
endif()

# ---- project targets ----------------------------------------------------------------------
# Installed files without a COMPONENT belong to the program's package (ahrs); lib/ names its own.
set(CMAKE_INSTALL_DEFAULT_COMPONENT_NAME ahrs)
add_subdirectory(core)      # ahrs_core      : Eigen only
add_subdirectory(hal)       # ahrs_hal       : interfaces; ahrs_hal_linux: Linux backends
add_subdirectory(drivers)   # ahrs_drivers   : hal interfaces only
add_subdirectory(firmware)  # ahrs_firmware + the program `ahrs`
add_subdirectory(lib)       # libahrs-core (shared, static, C API) + the Python module ahrsfw
include(${CMAKE_SOURCE_DIR}/firmware/packaging/packaging.cmake OPTIONAL)  # ahrs, libahrs-core*, python3-ahrsfw

if(AHRS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(host_tests)
endif()
