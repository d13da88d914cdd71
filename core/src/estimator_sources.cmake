# estimator sources: list(APPEND AHRS_CORE_SOURCES ${CMAKE_CURRENT_LIST_DIR}/file.cpp)
