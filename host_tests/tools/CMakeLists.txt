# tests of firmware/tools (replay CSV I/O, params files, metrics, least squares, golden replay,
# accuracy on the BROAD files). BROAD files are read from AHRS_BROAD_DIR at test time.
ahrs_add_test(tools_io_test
  SOURCES replay_csv_test.cpp params_file_test.cpp
  LIBS ahrs_firmware ZLIB::ZLIB
  LABELS tools)
ahrs_add_test(tools_metrics_test
  SOURCES metrics_test.cpp lsq_test.cpp evaluation_test.cpp progress_test.cpp
  LIBS ahrs_firmware
  LABELS tools)
# Change indication: 10,000 samples of BROAD 07 against the committed golden output
# (regenerate with host_tests/tools/golden/regenerate.sh, see its header).
ahrs_add_test(tools_golden_test
  SOURCES golden_replay_test.cpp
  LIBS ahrs_firmware
  LABELS tools)
# Whole-file accuracy on the BROAD files (thresholds slightly above the measured figures).
ahrs_add_test(tools_accuracy_test
  SOURCES broad_accuracy_test.cpp
  LIBS ahrs_firmware
  LABELS tools slow)
# Paths compiled in (AHRS_SOURCE_DIR does not reach the tests' environment, see the report).
target_compile_definitions(tools_golden_test PRIVATE AHRS_TOOLS_GOLDEN_DIR="${CMAKE_CURRENT_SOURCE_DIR}/golden")
target_compile_definitions(tools_metrics_test PRIVATE
  AHRS_TOOLS_BROAD_SCORE="${CMAKE_SOURCE_DIR}/../shared/tools/broad_score.py")
# calibration files: round trip, every refusal with file:line:column and the key
ahrs_add_test(tools_calibration_file_test
  SOURCES calibration_file_test.cpp
  LIBS ahrs_firmware_io
  LABELS tools)
# calibration fits on BROAD 02 with injected magnetometer and gyro errors
ahrs_add_test(tools_calibration_broad_test
  SOURCES calibration_broad_test.cpp
  LIBS ahrs_firmware_io
  LABELS tools)
# the calibration file through run / replay / eval (calibration_cli_test.sh: each mode's checks)
if(NOT CMAKE_CROSSCOMPILING)
  foreach(mode apply bias live broad poses)
    add_test(NAME tools.calibration_cli.${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/calibration_cli_test.sh ${mode} $<TARGET_FILE:ahrs>
              ${CMAKE_CURRENT_BINARY_DIR}/work/calibration_${mode} ${AHRS_BROAD_DIR}
              ${CMAKE_SOURCE_DIR}/scripts/distort-recording)
    set_tests_properties(tools.calibration_cli.${mode} PROPERTIES LABELS tools SKIP_RETURN_CODE 77 TIMEOUT 300)
  endforeach()
endif()
# what eval / replay / calibrate call their results (labels_test.sh: each mode's checks)
if(NOT CMAKE_CROSSCOMPILING)
  foreach(mode json calibrate)
    add_test(NAME tools.labels.${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/labels_test.sh ${mode} $<TARGET_FILE:ahrs>
              ${CMAKE_CURRENT_BINARY_DIR}/work/labels_${mode} ${AHRS_BROAD_DIR})
    set_tests_properties(tools.labels.${mode} PROPERTIES LABELS tools SKIP_RETURN_CODE 77 TIMEOUT 300)
  endforeach()
endif()
# scripts/broad-tilt-breakdown (where the inclination error is) against `ahrs replay`'s metric on BROAD 02
if(NOT CMAKE_CROSSCOMPILING)
  add_test(NAME tools.tilt_breakdown
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tilt_breakdown_test.sh $<TARGET_FILE:ahrs>
            ${CMAKE_SOURCE_DIR}/scripts/broad-tilt-breakdown ${AHRS_BROAD_DIR})
  set_tests_properties(tools.tilt_breakdown PROPERTIES LABELS tools SKIP_RETURN_CODE 77 TIMEOUT 300)
endif()
# the README's examples a reader copies (the text line, the options of its commands, the telemetry
# sizes and what 115200 baud carries) against the program
if(NOT CMAKE_CROSSCOMPILING)
  add_test(NAME tools.readme_examples
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/readme_examples_test.sh $<TARGET_FILE:ahrs> ${CMAKE_SOURCE_DIR}/README.md
            ${CMAKE_CURRENT_BINARY_DIR}/work/readme_examples)
  set_tests_properties(tools.readme_examples PROPERTIES LABELS tools SKIP_RETURN_CODE 77 TIMEOUT 120)
  # README.md and docs/: every relative link and anchor resolves, every page is reachable, README short
  add_test(NAME tools.docs_links COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/docs_links_test.py ${CMAKE_SOURCE_DIR})
  set_tests_properties(tools.docs_links PROPERTIES LABELS tools)
  # docs/estimators.md's parameter table is `ahrs params --markdown` (the estimators' tables)
  add_test(NAME tools.params_docs
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/params_docs_test.sh $<TARGET_FILE:ahrs> ${CMAKE_SOURCE_DIR}/docs/estimators.md
            ${CMAKE_CURRENT_BINARY_DIR}/work/params_docs)
  set_tests_properties(tools.params_docs PROPERTIES LABELS tools TIMEOUT 60)
endif()
# The figures (ahrs replay --plot, ahrs eval --plots; scripts/plot_attitude.py with Debian's
# python3-matplotlib, which scripts/lib/common.sh installs): the program and the script together.
if(NOT CMAKE_CROSSCOMPILING)
  foreach(mode replay eval errors)
    add_test(NAME tools.plots.${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/plot_test.sh ${mode} $<TARGET_FILE:ahrs>
              ${CMAKE_CURRENT_BINARY_DIR}/work/plots_${mode} ${AHRS_BROAD_DIR})
    set_tests_properties(tools.plots.${mode} PROPERTIES LABELS "tools;plots" SKIP_RETURN_CODE 77 TIMEOUT 180)
  endforeach()
  add_test(NAME tools.plots.anchors
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/plot_test.sh anchors ${CMAKE_SOURCE_DIR}/scripts/plot_attitude.py
            ${CMAKE_SOURCE_DIR}/../shared/design/ANCHORS.md
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(tools.plots.anchors PROPERTIES LABELS "tools;plots" SKIP_RETURN_CODE 77 TIMEOUT 60)
endif()
