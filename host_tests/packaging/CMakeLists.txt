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
    # the lengths come from lint.clang_tidy's output (one clang-tidy pass for both lints)
    add_test(NAME lint.function_sizes
      COMMAND ${CMAKE_COMMAND} -E env AHRS_BUILD=${CMAKE_BINARY_DIR}
              ${AHRS_BASH} ${CMAKE_SOURCE_DIR}/scripts/function-sizes --from ${CMAKE_BINARY_DIR}/lint/clang-tidy.out
              80 firmware drivers hal)
    set_tests_properties(lint.function_sizes PROPERTIES LABELS lint SKIP_RETURN_CODE 77 TIMEOUT 600
                         FIXTURES_REQUIRED ahrs_lint_tidy)
  endif()
endif()

# Static analysis of core/ drivers/ hal/ firmware/ lib/ over this build's compile_commands.json, label
# lint: clang-tidy with the checks of /.clang-tidy (scripts/lint-tidy, every finding an error) and
# cppcheck --enable=warning,performance,portability (suppressions: /.ci/cppcheck-suppressions.txt,
# each with its reason). A missing tool: the test is skipped (exit 77).
if(NOT CMAKE_CROSSCOMPILING)
  find_program(AHRS_BASH bash)
  find_program(AHRS_CLANG_TIDY NAMES clang-tidy clang-tidy-14)
  find_program(AHRS_CPPCHECK cppcheck)
  if(AHRS_CLANG_TIDY AND AHRS_BASH)
    add_test(NAME lint.clang_tidy
      COMMAND ${CMAKE_COMMAND} -E env CLANG_TIDY=${AHRS_CLANG_TIDY} AHRS_JOBS=2
              ${AHRS_BASH} ${CMAKE_SOURCE_DIR}/scripts/lint-tidy ${CMAKE_BINARY_DIR} ${CMAKE_BINARY_DIR}/lint/clang-tidy.out)
    set_tests_properties(lint.clang_tidy PROPERTIES FIXTURES_SETUP ahrs_lint_tidy)
  elseif(AHRS_BASH)
    add_test(NAME lint.clang_tidy COMMAND ${AHRS_BASH} -c "echo 'SKIP: clang-tidy is not installed (Debian package clang-tidy)'; exit 77")
  endif()
  if(AHRS_CPPCHECK)
    add_test(NAME lint.cppcheck
      COMMAND ${AHRS_CPPCHECK} --project=${CMAKE_BINARY_DIR}/compile_commands.json -j 2 --quiet
              --enable=warning,performance,portability --std=c++20 --error-exitcode=1
              --suppressions-list=${CMAKE_SOURCE_DIR}/.ci/cppcheck-suppressions.txt
              --file-filter=${CMAKE_SOURCE_DIR}/core/* --file-filter=${CMAKE_SOURCE_DIR}/drivers/*
              --file-filter=${CMAKE_SOURCE_DIR}/hal/* --file-filter=${CMAKE_SOURCE_DIR}/firmware/*
              --file-filter=${CMAKE_SOURCE_DIR}/lib/*)
  elseif(AHRS_BASH)
    add_test(NAME lint.cppcheck COMMAND ${AHRS_BASH} -c "echo 'SKIP: cppcheck is not installed (Debian package cppcheck)'; exit 77")
  endif()
  # Functions nothing calls (cppcheck unusedFunction over the program, lib/ and the tests; suppressions:
  # /.ci/cppcheck-unused-suppressions.txt). One process: about 12 s of CPU.
  if(AHRS_BASH)
    add_test(NAME lint.unused_functions
      COMMAND ${CMAKE_COMMAND} -E env CPPCHECK=${AHRS_CPPCHECK}
              ${AHRS_BASH} ${CMAKE_SOURCE_DIR}/scripts/lint-unused ${CMAKE_BINARY_DIR})
  endif()
  foreach(_t lint.clang_tidy lint.cppcheck lint.unused_functions)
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
