# tests of firmware/run (the `ahrs run` program: encoders, config, loop, interop)
ahrs_add_test(firmware_run_unit_tests
  SOURCES test_telemetry.cpp test_config.cpp test_loop.cpp test_run_device.cpp
          test_sim_device.cpp test_user_values.cpp test_net_outputs.cpp test_marine.cpp
          test_mavlink_component.cpp
  LIBS ahrs_firmware
  LABELS firmware unit)

# the live view: the seqlock slot, the loop publishing, the server (own binary: its threads allocate
# while other suites count the process's allocations); run alone: LiveView.StalledClients... times a
# real 200 Hz loop (a CI host stage failed it while clang-tidy took both cores: 20 late periods vs 3)
ahrs_add_test(firmware_web_test SERIAL
  SOURCES test_web.cpp
  LIBS ahrs_firmware
  LABELS firmware unit)

# The `ahrs run` binary end to end (scripts; host builds only: they run the program directly).
if(NOT CMAKE_CROSSCOMPILING)
  set(_fw_work ${CMAKE_CURRENT_BINARY_DIR}/work)
  foreach(mode sigterm config rate reset)
    add_test(NAME firmware.e2e.${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e_test.sh ${mode} $<TARGET_FILE:ahrs> ${_fw_work}/e2e_${mode})
    set_tests_properties(firmware.e2e.${mode} PROPERTIES LABELS firmware SKIP_RETURN_CODE 77 TIMEOUT 120)
  endforeach()
  # a recording replays to the run's estimates (both buses); a late malformed row while streaming
  foreach(bus spi i2c)
    add_test(NAME firmware.e2e.roundtrip_${bus}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/roundtrip_test.sh roundtrip $<TARGET_FILE:ahrs> ${_fw_work}/roundtrip_${bus} ${bus})
    set_tests_properties(firmware.e2e.roundtrip_${bus} PROPERTIES LABELS firmware TIMEOUT 120)
  endforeach()
  add_test(NAME firmware.e2e.stream_late_error
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/roundtrip_test.sh late-error $<TARGET_FILE:ahrs> ${_fw_work}/late_error)
  set_tests_properties(firmware.e2e.stream_late_error PROPERTIES LABELS firmware TIMEOUT 120)
  # a recording that cannot grow (ulimit -f; a tmpfs when root), and outputs on one file
  foreach(mode disk paths)
    add_test(NAME firmware.e2e.${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e_test.sh ${mode} $<TARGET_FILE:ahrs> ${_fw_work}/e2e_${mode})
    set_tests_properties(firmware.e2e.${mode} PROPERTIES LABELS firmware SKIP_RETURN_CODE 77 TIMEOUT 120)
  endforeach()
  # a stalled loop (--inject pause-at:5:3): counted missed, the attitude re-initialised, the bias kept
  add_test(NAME firmware.e2e.stall_pause
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/stall_test.sh pause $<TARGET_FILE:ahrs> ${_fw_work}/stall_pause)
  set_tests_properties(firmware.e2e.stall_pause PROPERTIES LABELS firmware TIMEOUT 120)
  # a recording with an all-zero magnetometer: replay, eval (zeroed BROAD copy) and run warn once, 6-axis
  add_test(NAME firmware.e2e.mag_zero
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/stall_test.sh magzero $<TARGET_FILE:ahrs> ${_fw_work}/mag_zero ${AHRS_BROAD_DIR})
  set_tests_properties(firmware.e2e.mag_zero PROPERTIES LABELS firmware TIMEOUT 120)
  # the board behaviours of issue #27 with its command lines (docs/driver.md)
  foreach(mode mag-dead mpu6500 ak-reset spi-refused spi-trace)
    add_test(NAME firmware.board.${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/board_test.sh ${mode} $<TARGET_FILE:ahrs> ${_fw_work}/board_${mode})
    set_tests_properties(firmware.board.${mode} PROPERTIES LABELS firmware TIMEOUT 120)
  endforeach()
  # gyro bias over die temperature (issue #24): the issue's command lines with known truth, the refusals
  foreach(mode known-truth refusals)
    add_test(NAME firmware.e2e.gyro_temperature_${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/gyro_temperature_test.sh ${mode} $<TARGET_FILE:ahrs>
              ${_fw_work}/gyro_temperature_${mode})
    set_tests_properties(firmware.e2e.gyro_temperature_${mode} PROPERTIES LABELS firmware TIMEOUT 120)
  endforeach()
  # a saturated accelerometer, a 1000 deg/s gyro offset: flagged, never a confident attitude
  add_test(NAME firmware.e2e.bad_inputs
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/stall_test.sh inputs $<TARGET_FILE:ahrs> ${_fw_work}/bad_inputs)
  set_tests_properties(firmware.e2e.bad_inputs PROPERTIES LABELS firmware TIMEOUT 120)
  # the command line as a hostile user types it (issue #20): 100 kB option values echoed cut, unsigned
  # options refused when negative, every data-ready edge lost ends the run as documented
  foreach(mode long-values seed drdy-miss)
    add_test(NAME firmware.cli.${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_values_test.sh ${mode} $<TARGET_FILE:ahrs> ${_fw_work}/cli_${mode})
    set_tests_properties(firmware.cli.${mode} PROPERTIES LABELS firmware TIMEOUT 180)
  endforeach()
  # the first five minutes (issue #26): latency on a virtual clock, eval progress, the scripts' fast path
  foreach(mode latency eval scripts)
    add_test(NAME firmware.first_minutes.${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/first_minutes_test.sh ${mode} $<TARGET_FILE:ahrs>
              ${_fw_work}/first_${mode} ${CMAKE_SOURCE_DIR} ${AHRS_BROAD_DIR})
    set_tests_properties(firmware.first_minutes.${mode} PROPERTIES LABELS firmware TIMEOUT 180 SKIP_RETURN_CODE 77)
  endforeach()
  # the magnetometer calibration learned in place (issue #24): the known-truth command lines, a
  # temporary board magnet not learned, corrupt / full-disk calibration files
  foreach(mode truth magnet files)
    add_test(NAME firmware.mag_learn.${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mag_learn_test.sh ${mode} $<TARGET_FILE:ahrs> ${_fw_work}/mag_learn_${mode})
    set_tests_properties(firmware.mag_learn.${mode} PROPERTIES LABELS firmware TIMEOUT 120)
  endforeach()
  # register path (simulated chip + driver) vs sample replay on BROAD files, within 5 %
  add_test(NAME firmware.e2e.broad_register_path
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e_test.sh broad $<TARGET_FILE:ahrs> ${_fw_work}/e2e_broad
            ${AHRS_BROAD_DIR})
  set_tests_properties(firmware.e2e.broad_register_path PROPERTIES LABELS slow SKIP_RETURN_CODE 77 TIMEOUT 600)
  # the register-path twins of BROAD files and the paired parameter search on them
  add_test(NAME firmware.e2e.tune_register_path
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e_test.sh tune_register_path $<TARGET_FILE:ahrs> ${_fw_work}/e2e_tune_rp
            ${AHRS_BROAD_DIR} ${PROJECT_SOURCE_DIR}/scripts/register-path-set)
  set_tests_properties(firmware.e2e.tune_register_path PROPERTIES LABELS slow SKIP_RETURN_CODE 77 TIMEOUT 600)
  # output defects of issue 20: tune without a compensator; a pipe or FIFO on a virtual clock loses
  # nothing, real-time drops said at once; /dev/full; a FIFO without a reader;
  # --record NAME.gz written gzip
  add_test(NAME firmware.e2e.tune_no_compensator
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/output_test.sh tune $<TARGET_FILE:ahrs> ${_fw_work}/out_tune
            ${AHRS_BROAD_DIR} ${PROJECT_SOURCE_DIR}/firmware/tools/default_params.toml)
  set_tests_properties(firmware.e2e.tune_no_compensator PROPERTIES LABELS firmware SKIP_RETURN_CODE 77 TIMEOUT 120)
  foreach(mode pipe full fifo gz)
    add_test(NAME firmware.e2e.output_${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/output_test.sh ${mode} $<TARGET_FILE:ahrs> ${_fw_work}/out_${mode})
    set_tests_properties(firmware.e2e.output_${mode} PROPERTIES LABELS firmware SKIP_RETURN_CODE 77 TIMEOUT 120)
  endforeach()
  # real clients through ptys: node-mavlink (npm), gpsd 3.22; and the pty disappearing
  foreach(mode mavlink gpsd reopen gcs signalk)
    add_test(NAME firmware.interop.${mode}
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/interop/interop_test.sh ${mode} $<TARGET_FILE:ahrs>
              ${_fw_work}/interop_${mode})
    set_tests_properties(firmware.interop.${mode} PROPERTIES LABELS interop SKIP_RETURN_CODE 77 TIMEOUT 300)
  endforeach()
  # the same two clients with --declination 12.5: true north (yaw, $HCHDT = magnetic + 12.5 deg)
  foreach(mode mavlink gpsd)
    add_test(NAME firmware.interop.${mode}_declination
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/interop/interop_test.sh ${mode} $<TARGET_FILE:ahrs>
              ${_fw_work}/interop_${mode}_declination 12.5)
    set_tests_properties(firmware.interop.${mode}_declination PROPERTIES LABELS interop SKIP_RETURN_CODE 77 TIMEOUT 300)
  endforeach()
  # gpsd over the network (issue 21 item 4): gpsd reads our NMEA from tcp://127.0.0.1:PORT, our tcpin server
  add_test(NAME firmware.interop.gpsd_tcp
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/interop/interop_test.sh gpsd_tcp $<TARGET_FILE:ahrs> ${_fw_work}/interop_gpsd_tcp)
  add_test(NAME firmware.interop.gpsd_tcp_declination
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/interop/interop_test.sh gpsd_tcp $<TARGET_FILE:ahrs>
            ${_fw_work}/interop_gpsd_tcp_declination 12.5)
  set_tests_properties(firmware.interop.gpsd_tcp firmware.interop.gpsd_tcp_declination
    PROPERTIES LABELS interop SKIP_RETURN_CODE 77 TIMEOUT 300)
  set_tests_properties(firmware.interop.mavlink firmware.interop.gpsd firmware.interop.reopen
    firmware.interop.mavlink_declination firmware.interop.gpsd_declination
    firmware.interop.gpsd_tcp firmware.interop.gpsd_tcp_declination
    PROPERTIES RESOURCE_LOCK ahrs_pty)
  # the live view (--web): Debian's chromium through puppeteer-core (npm) against the text stream,
  # screenshot in work/web_browser/live_view.png (label interop: host stage only); argument and
  # path refusals of the running program
  add_test(NAME firmware.interop.web_browser
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/web/web_test.sh browser $<TARGET_FILE:ahrs> ${_fw_work}/web_browser)
  set_tests_properties(firmware.interop.web_browser PROPERTIES LABELS "interop;web" SKIP_RETURN_CODE 77 TIMEOUT 120)
  add_test(NAME firmware.e2e.web_args
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/web/web_test.sh args $<TARGET_FILE:ahrs> ${_fw_work}/web_args)
  set_tests_properties(firmware.e2e.web_args PROPERTIES LABELS "firmware;web" SKIP_RETURN_CODE 77 TIMEOUT 120)
endif()
# the recorders on a file that cannot grow (RLIMIT_FSIZE), and two names of one output file
ahrs_add_test(firmware_output_files_test
  SOURCES test_record_errors.cpp test_same_file.cpp
  LIBS ahrs_firmware
  LABELS firmware unit)
