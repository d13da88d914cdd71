# tests of core/ (owner: core)
ahrs_add_test(core_math_test SOURCES core_math_test.cpp LIBS ahrs_core LABELS core)
ahrs_add_test(core_estimator_test SOURCES core_estimator_test.cpp LIBS ahrs_core LABELS core)
# Eigen must not allocate in the estimator loop: with EIGEN_RUNTIME_NO_MALLOC,
# Eigen::internal::set_is_malloc_allowed(false) turns any Eigen heap allocation into an assertion.
target_compile_definitions(core_estimator_test PRIVATE EIGEN_RUNTIME_NO_MALLOC)

# Google Benchmark suite for the step functions (host only, not a ctest):
#   cmake --build BUILD --target core_step_benchmark && BUILD/host_tests/core/core_step_benchmark
if(NOT CMAKE_CROSSCOMPILING)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_executable(core_step_benchmark EXCLUDE_FROM_ALL core_step_benchmark.cpp)
    target_link_libraries(core_step_benchmark PRIVATE ahrs_core benchmark::benchmark ahrs_warnings)
  else()
    message(STATUS "ahrs: Google Benchmark not found (libbenchmark-dev): core_step_benchmark not built")
  endif()
endif()

# the start-up gyro bias stage (core/src/gyro_bias.cpp)
ahrs_add_test(core_gyro_bias_test SOURCES core_gyro_bias_test.cpp LIBS ahrs_core LABELS core)

# RobustEstimator on the simulated chip's synthetic stress cases with known truth (the motion
# generator lives in drivers/, hence ahrs_drivers; core/ itself still links nothing)
ahrs_add_test(core_robust_test SOURCES core_robust_test.cpp LIBS ahrs_core ahrs_drivers LABELS core)

# the estimator registry, AnyEstimator, the Estimator interface's bias contract, robust step heap
ahrs_add_test(core_registry_test SOURCES core_registry_test.cpp LIBS ahrs_core LABELS core)

# the quaternion / rotation module (rotation.hpp): quaternion, matrix, Euler, ENU/NED, mount, heading
ahrs_add_test(core_frames_test SOURCES core_frames_test.cpp LIBS ahrs_core LABELS core)

# the sample conditioner (calibration, mount, dt, magnetometer hold) and the attitude report
ahrs_add_test(core_pipeline_test SOURCES core_pipeline_test.cpp LIBS ahrs_core LABELS core)

# calibration fits (gyro bias at rest, magnetometer ellipsoid, accelerometer poses)
ahrs_add_test(core_calibration_test SOURCES core_calibration_test.cpp LIBS ahrs_core ahrs_drivers LABELS core)

# estimator properties under adversarial and random inputs (ekf, ekf+comp, robust)
ahrs_add_test(core_property_test SOURCES core_property_test.cpp LIBS ahrs_core LABELS core)

# samples the estimators cannot trust: a stall (gap > dt_max_s), invalid gyro / accel, a dead magnetometer
ahrs_add_test(core_input_validity_test SOURCES core_input_validity_test.cpp LIBS ahrs_core ahrs_drivers LABELS core)

# gyro bias over die temperature: the fit (linear / cubic, refusals), the model, the conditioner applying it
ahrs_add_test(core_gyro_temperature_test SOURCES core_gyro_temperature_test.cpp LIBS ahrs_core LABELS core)
# the online magnetometer fit (core/src/mag_learner.cpp): learned, refused, model choice, no heap
ahrs_add_test(core_mag_learner_test SOURCES core_mag_learner_test.cpp LIBS ahrs_core LABELS core)
