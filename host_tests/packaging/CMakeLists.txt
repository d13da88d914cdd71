# tests of packaging/ (firmware/packaging, scripts/package, scripts/deploy).
# The packages themselves are checked by check_packages.sh DIST_DIR HOST_BUILD_DIR after
# `scripts/package ARCH` (scripts/test runs it); here only what needs no package, on the host.
if(NOT CMAKE_CROSSCOMPILING)
  find_program(AHRS_SYSTEMD_ANALYZE systemd-analyze)
  find_program(AHRS_BASH bash)
  if(AHRS_SYSTEMD_ANALYZE AND AHRS_BASH)
    add_test(NAME packaging.sources
      COMMAND ${AHRS_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/check_sources.sh $<TARGET_FILE:ahrs>)
    set_tests_properties(packaging.sources PROPERTIES LABELS packaging FAIL_REGULAR_EXPRESSION "FAIL:")
  else()
    message(WARNING "packaging tests need bash and systemd-analyze (package systemd): not registered")
  endif()
endif()

# Function length: no function of firmware/ longer than 80 lines (scripts/function-sizes, clang-tidy's
# readability-function-size over this build's compile_commands.json). Skipped without clang-tidy.
if(NOT CMAKE_CROSSCOMPILING)
  find_program(AHRS_BASH bash)
  if(AHRS_BASH)
    add_test(NAME lint.function_sizes
      COMMAND ${CMAKE_COMMAND} -E env AHRS_BUILD=${CMAKE_BINARY_DIR}
              ${AHRS_BASH} ${CMAKE_SOURCE_DIR}/scripts/function-sizes 80 firmware)
    set_tests_properties(lint.function_sizes PROPERTIES LABELS lint SKIP_RETURN_CODE 77 TIMEOUT 600)
  endif()
endif()
