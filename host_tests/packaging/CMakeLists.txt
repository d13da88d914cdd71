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

# Function length: no function of firmware/, drivers/ or hal/ longer than 80 lines (scripts/function-sizes, clang-tidy's
# readability-function-size over this build's compile_commands.json). Skipped without clang-tidy.
if(NOT CMAKE_CROSSCOMPILING)
  find_program(AHRS_BASH bash)
  if(AHRS_BASH)
    add_test(NAME lint.function_sizes
      COMMAND ${CMAKE_COMMAND} -E env AHRS_BUILD=${CMAKE_BINARY_DIR}
              ${AHRS_BASH} ${CMAKE_SOURCE_DIR}/scripts/function-sizes 80 firmware drivers hal)
    set_tests_properties(lint.function_sizes PROPERTIES LABELS lint SKIP_RETURN_CODE 77 TIMEOUT 600)
  endif()
endif()

# Static analysis of core/ drivers/ hal/ firmware/ over this build's compile_commands.json, label
# lint: clang-tidy with the checks of /.clang-tidy (run-clang-tidy, every finding an error) and
# cppcheck --enable=warning,performance,portability (suppressions: /.ci/cppcheck-suppressions.txt,
# each with its reason). A missing tool: the test is skipped (exit 77).
if(NOT CMAKE_CROSSCOMPILING)
  find_program(AHRS_BASH bash)
  find_program(AHRS_RUN_CLANG_TIDY NAMES run-clang-tidy run-clang-tidy-14)
  find_program(AHRS_CPPCHECK cppcheck)
  set(_ahrs_lint_dirs "^${CMAKE_SOURCE_DIR}/(core|drivers|hal|firmware)/")
  if(AHRS_RUN_CLANG_TIDY)
    add_test(NAME lint.clang_tidy
      COMMAND ${AHRS_RUN_CLANG_TIDY} -p ${CMAKE_BINARY_DIR} -j 2 -quiet -extra-arg=-w
              -header-filter=${_ahrs_lint_dirs} ${_ahrs_lint_dirs})
  elseif(AHRS_BASH)
    add_test(NAME lint.clang_tidy COMMAND ${AHRS_BASH} -c "echo 'SKIP: run-clang-tidy is not installed (Debian package clang-tidy)'; exit 77")
  endif()
  if(AHRS_CPPCHECK)
    add_test(NAME lint.cppcheck
      COMMAND ${AHRS_CPPCHECK} --project=${CMAKE_BINARY_DIR}/compile_commands.json -j 2 --quiet
              --enable=warning,performance,portability --std=c++20 --error-exitcode=1
              --suppressions-list=${CMAKE_SOURCE_DIR}/.ci/cppcheck-suppressions.txt
              --file-filter=${CMAKE_SOURCE_DIR}/core/* --file-filter=${CMAKE_SOURCE_DIR}/drivers/*
              --file-filter=${CMAKE_SOURCE_DIR}/hal/* --file-filter=${CMAKE_SOURCE_DIR}/firmware/*)
  elseif(AHRS_BASH)
    add_test(NAME lint.cppcheck COMMAND ${AHRS_BASH} -c "echo 'SKIP: cppcheck is not installed (Debian package cppcheck)'; exit 77")
  endif()
  foreach(_t lint.clang_tidy lint.cppcheck)
    if(TEST ${_t})
      set_tests_properties(${_t} PROPERTIES LABELS lint SKIP_RETURN_CODE 77 TIMEOUT 900)
    endif()
  endforeach()
endif()

# Soak (scripts/soak): the whole program on the simulated chip with injected faults, 50 000 samples.
if(NOT CMAKE_CROSSCOMPILING)
  find_package(Python3 COMPONENTS Interpreter QUIET)
  if(Python3_Interpreter_FOUND)
    add_test(NAME soak.short
      COMMAND ${CMAKE_COMMAND} -E env AHRS_PROG=$<TARGET_FILE:ahrs>
              ${Python3_EXECUTABLE} ${CMAKE_SOURCE_DIR}/scripts/soak --samples 50000)
    set_tests_properties(soak.short PROPERTIES LABELS soak TIMEOUT 300 FAIL_REGULAR_EXPRESSION "soak: FAILED")
  endif()
endif()
