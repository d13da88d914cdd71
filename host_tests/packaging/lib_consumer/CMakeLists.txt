# An out-of-tree project against the installed libahrs-core (check_packages.sh builds it with the
# packages' files): find_package(ahrs-core), the imported targets, a C++ and a C program.
cmake_minimum_required(VERSION 3.16)
project(ahrs_core_consumer LANGUAGES C CXX)
find_package(ahrs-core 0.1 REQUIRED)
add_executable(consumer_cpp consumer.cpp)
target_link_libraries(consumer_cpp PRIVATE ahrs::ahrs-core)
target_compile_features(consumer_cpp PRIVATE cxx_std_20)
add_executable(consumer_cpp_static consumer.cpp)
target_link_libraries(consumer_cpp_static PRIVATE ahrs::ahrs-core-static)
target_compile_features(consumer_cpp_static PRIVATE cxx_std_20)
add_executable(consumer_c consumer.c)
target_link_libraries(consumer_c PRIVATE ahrs::ahrs-core)
