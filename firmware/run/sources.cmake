# firmware/run: `ahrs run`, the program on the board: config, device start-up, the timed loop,
# telemetry encoders. Depends on core, drivers, hal and firmware/io, never on firmware/tools.
list(APPEND AHRS_FIRMWARE_RUN_SOURCES
  ${CMAKE_CURRENT_LIST_DIR}/telemetry.cpp
  ${CMAKE_CURRENT_LIST_DIR}/encoders.cpp
  ${CMAKE_CURRENT_LIST_DIR}/mavlink_component.cpp
  ${CMAKE_CURRENT_LIST_DIR}/mavlink_host.cpp
  ${CMAKE_CURRENT_LIST_DIR}/pipeline.cpp
  ${CMAKE_CURRENT_LIST_DIR}/config.cpp
  ${CMAKE_CURRENT_LIST_DIR}/loop.cpp
  ${CMAKE_CURRENT_LIST_DIR}/output_channel.cpp
  ${CMAKE_CURRENT_LIST_DIR}/outputs.cpp
  ${CMAKE_CURRENT_LIST_DIR}/devices.cpp
  ${CMAKE_CURRENT_LIST_DIR}/sim_device.cpp
  ${CMAKE_CURRENT_LIST_DIR}/run_command.cpp
  ${CMAKE_CURRENT_LIST_DIR}/web_server.cpp
)
