# Fuzz targets (libFuzzer) of every parser and decoder, and their replay as a normal test.
#
# Each target is one function `int fuzz_NAME(const std::uint8_t*, std::size_t)` (targets.hpp) that
# aborts through AHRS_FUZZ_CHECK when a property fails. Two builds use them:
#  - every build: fuzz_corpus_test (GoogleTest) runs each target over its seed corpus
#    (corpus/NAME/) and holds the regression tests of what fuzzing found;
#  - -DAHRS_FUZZ=ON (clang; scripts/fuzz configures it): one libFuzzer executable fuzz_NAME per
#    target, with ASan + UBSan (AHRS_SANITIZE) and coverage (-fsanitize=fuzzer-no-link) everywhere.
option(AHRS_FUZZ "Build the libFuzzer targets (clang, with AHRS_SANITIZE=ON)" OFF)

set(AHRS_FUZZ_TARGETS replay_csv replay_csv_gzip run_config params calibration cli_specs telemetry http toml_strings
    mavlink_in mag_fit)
set(AHRS_FUZZ_COMMON decoders.cpp fuzz_check.cpp replay_checks.cpp)
set(_fuzz_sources)
foreach(t ${AHRS_FUZZ_TARGETS})
  list(APPEND _fuzz_sources fuzz_${t}.cpp)
endforeach()

ahrs_add_test(fuzz_corpus_test
  SOURCES fuzz_corpus_test.cpp ${_fuzz_sources} ${AHRS_FUZZ_COMMON}
  LIBS ahrs_firmware ZLIB::ZLIB
  LABELS fuzz)
target_compile_definitions(fuzz_corpus_test PRIVATE AHRS_FUZZ_CORPUS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/corpus")

if(AHRS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "AHRS_FUZZ=ON needs clang (libFuzzer): configure with CXX=clang++ (scripts/fuzz does)")
  endif()
  if(NOT AHRS_SANITIZE OR NOT CMAKE_CXX_FLAGS MATCHES "fuzzer-no-link")
    message(FATAL_ERROR "AHRS_FUZZ=ON needs -DAHRS_SANITIZE=ON and -fsanitize=fuzzer-no-link in "
                        "CMAKE_CXX_FLAGS (coverage of the libraries); scripts/fuzz configures both")
  endif()
  # The gcc builds are the warning gate: clang's extra diagnostics (its -Wconversion includes
  # -Wsign-conversion, gcc's does not for C++) stay warnings here.
  target_compile_options(ahrs_warnings INTERFACE -Wno-sign-conversion -Wno-error)
  add_library(ahrs_fuzz_common STATIC ${AHRS_FUZZ_COMMON})
  target_link_libraries(ahrs_fuzz_common PUBLIC ahrs_firmware_run ahrs_firmware_io ZLIB::ZLIB PRIVATE ahrs_warnings)
  foreach(t ${AHRS_FUZZ_TARGETS})
    add_executable(fuzz_${t} fuzz_${t}.cpp fuzz_entry.cpp)
    target_compile_definitions(fuzz_${t} PRIVATE AHRS_FUZZ_ENTRY=fuzz_${t})
    target_link_libraries(fuzz_${t} PRIVATE ahrs_fuzz_common ahrs_warnings)
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  endforeach()
  list(TRANSFORM AHRS_FUZZ_TARGETS PREPEND fuzz_ OUTPUT_VARIABLE _fuzz_exes)
  add_custom_target(fuzz_all DEPENDS ${_fuzz_exes})
endif()
