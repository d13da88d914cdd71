# libahrs-core (lib/): the C API against the C++ API, and the Python module against `ahrs replay`.
ahrs_add_test(lib_api_test SOURCES lib_api_test.cpp LIBS ahrs-core-shared LABELS lib)
target_compile_definitions(lib_api_test PRIVATE AHRS_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

if(AHRS_HAVE_PYTHON)
  # The Python module: batch = `ahrs replay --out` (1e-6 on every row), update() loop = batch.
  # Host: /usr/bin/python3. Cross builds: the target's python3.X from AHRS_PYTHON_SYSROOT under
  # qemu-user, the program `ahrs` of this build under the toolchain's emulator.
  add_test(NAME lib.python_module
    COMMAND ${AHRS_PYTHON_TEST_COMMAND} ${CMAKE_CURRENT_SOURCE_DIR}/test_ahrsfw.py
            ${CMAKE_CROSSCOMPILING_EMULATOR} $<TARGET_FILE:ahrs>)
  set_tests_properties(lib.python_module PROPERTIES LABELS lib
    ENVIRONMENT "${AHRS_PYTHON_TEST_ENV};${AHRS_TEST_ENV}" TIMEOUT 600)
endif()

if(AHRS_HAVE_PYTHON AND NOT CMAKE_CROSSCOMPILING)
  # docs/library.md's Python example, run as written; its stated figures are what it prints
  # (host only: the page is the same for every architecture, and the numbers on arm64/armhf are
  # lib.python_module's).
  add_test(NAME lib.docs_python_example
    COMMAND ${AHRS_PYTHON_TEST_COMMAND} ${CMAKE_CURRENT_SOURCE_DIR}/docs_example_test.py ${CMAKE_SOURCE_DIR}/docs/library.md)
  set_tests_properties(lib.docs_python_example PROPERTIES LABELS lib
    ENVIRONMENT "${AHRS_PYTHON_TEST_ENV};${AHRS_TEST_ENV}" TIMEOUT 120)
endif()
