# ahrs_core: math only. It links Eigen and nothing else, so a core source that includes a
# hal/, drivers/ or firmware/ header does not compile (host_tests checks that it does not).
set(AHRS_CORE_SOURCES)
include(${CMAKE_CURRENT_LIST_DIR}/src/estimator_sources.cmake)  # EKF, TRIAD, compensator, Euler
include(${CMAKE_CURRENT_LIST_DIR}/src/metrics_sources.cmake)    # BROAD metrics, least squares
include(${CMAKE_CURRENT_LIST_DIR}/src/pipeline_sources.cmake)   # sample conditioner, attitude report
add_library(ahrs_core STATIC ${AHRS_CORE_SOURCES})
target_include_directories(ahrs_core PUBLIC include)
target_link_libraries(ahrs_core PUBLIC Eigen3::Eigen PRIVATE ahrs_warnings)
# Fixed-size Eigen only: any dynamic allocation inside Eigen is a bug.
target_compile_definitions(ahrs_core PUBLIC EIGEN_NO_AUTOMATIC_RESIZING)
