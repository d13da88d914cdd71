# estimator sources (owner: core): EKF, TRIAD, compensator, Euler
list(APPEND AHRS_CORE_SOURCES ${CMAKE_CURRENT_LIST_DIR}/attitude_estimator.cpp)
list(APPEND AHRS_CORE_SOURCES ${CMAKE_CURRENT_LIST_DIR}/gyro_bias.cpp)
list(APPEND AHRS_CORE_SOURCES ${CMAKE_CURRENT_LIST_DIR}/robust_estimator.cpp)
list(APPEND AHRS_CORE_SOURCES ${CMAKE_CURRENT_LIST_DIR}/estimator_registry.cpp)
list(APPEND AHRS_CORE_SOURCES ${CMAKE_CURRENT_LIST_DIR}/estimator_params.cpp)
