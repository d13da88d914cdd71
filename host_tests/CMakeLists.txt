# Host test suites (GoogleTest). Cross builds run them through CMAKE_CROSSCOMPILING_EMULATOR.
if(CMAKE_CROSSCOMPILING OR AHRS_GTEST_FROM_SOURCE)
  # GoogleTest for the target, from Debian's source package (no download).
  set(INSTALL_GTEST OFF CACHE BOOL "" FORCE)
  set(BUILD_GMOCK ON CACHE BOOL "" FORCE)
  add_subdirectory(/usr/src/googletest ${CMAKE_BINARY_DIR}/googletest EXCLUDE_FROM_ALL SYSTEM)
  foreach(t gtest gtest_main gmock)
    if(NOT TARGET GTest::${t})
      add_library(GTest::${t} ALIAS ${t})
    endif()
  endforeach()
else()
  find_package(GTest REQUIRED)
endif()
include(GoogleTest)

# One environment entry only: gtest_discover_tests (CMake 3.25) mangles list-valued properties,
# which would also drop the LABELS. The source dir reaches the tests as a compile definition.
set(AHRS_TEST_ENV "AHRS_BROAD_DIR=${AHRS_BROAD_DIR}")

# ahrs_add_test(NAME SOURCES src... [LIBS lib...] [LABELS label...])
#   One GoogleTest executable; each TEST() becomes one ctest test (discovered at test time,
#   which also works through qemu-user).
function(ahrs_add_test name)
  # SERIAL: ctest runs these tests alone (real-time measurements that other tests' load would skew)
  cmake_parse_arguments(T "SERIAL" "" "SOURCES;LIBS;LABELS" ${ARGN})
  # gtest_discover_tests keeps one label only; "slow" and "interop" (filtered by scripts/test)
  # win over the area label.
  set(label "")
  if(T_LABELS)
    list(GET T_LABELS 0 label)
  endif()
  foreach(special interop slow)
    if(special IN_LIST T_LABELS)
      set(label ${special})
    endif()
  endforeach()
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} ahrs_test_support GTest::gtest_main GTest::gmock ahrs_warnings)
  if(CMAKE_CROSSCOMPILING)
    # The test runs under qemu-user (CMAKE_CROSSCOMPILING_EMULATOR). qemu-user 7.2 (Debian 12) hangs
    # (aarch64) or crashes (arm) in pthread_create on this workplace's kernel: multi-threaded tests
    # skip themselves there (see docs/known-limits.md).
    target_compile_definitions(${name} PRIVATE AHRS_TEST_UNDER_EMULATOR=1)
  endif()
  gtest_discover_tests(${name}
    DISCOVERY_MODE PRE_TEST
    DISCOVERY_TIMEOUT 60
    PROPERTIES ENVIRONMENT "${AHRS_TEST_ENV}" LABELS "${label}" RUN_SERIAL ${T_SERIAL})
endfunction()

# Shared test helpers (allocation counter, data paths).
add_library(ahrs_test_support STATIC support/test_support.cpp)
target_include_directories(ahrs_test_support PUBLIC support)
target_link_libraries(ahrs_test_support PUBLIC GTest::gtest PRIVATE ahrs_warnings)
target_compile_definitions(ahrs_test_support PRIVATE AHRS_SOURCE_DIR_DEFAULT="${CMAKE_SOURCE_DIR}")

# Layering: core/ must not reach hal/drivers/firmware headers, and core/ + drivers/ must not
# include OS headers. The probe target links exactly what ahrs_core links; building it must fail.
add_library(core_include_probe STATIC EXCLUDE_FROM_ALL support/core_include_probe.cpp)
target_link_libraries(core_include_probe PRIVATE Eigen3::Eigen)
target_include_directories(core_include_probe PRIVATE $<TARGET_PROPERTY:ahrs_core,INCLUDE_DIRECTORIES>)
add_test(NAME layering.core_cannot_include_hal
  COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target core_include_probe)
set_tests_properties(layering.core_cannot_include_hal PROPERTIES WILL_FAIL TRUE)
add_test(NAME layering.no_os_headers_in_core_and_drivers
  COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/support/check_layering.sh ${CMAKE_SOURCE_DIR})

add_subdirectory(core)
add_subdirectory(hal)
add_subdirectory(drivers)
add_subdirectory(tools)
add_subdirectory(firmware)
add_subdirectory(packaging)
add_subdirectory(lib)         # libahrs-core: C vs C++ API, the Python module vs `ahrs replay`
add_subdirectory(fuzz)        # fuzz targets (-DAHRS_FUZZ=ON, clang) and their corpus replay
