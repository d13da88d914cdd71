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
