# libahrs-core (issue #22): core/ + the parameter, calibration and replay readers of firmware/io +
# the public API (lib/include: ahrs/ahrs_core.hpp for C++, ahrs_core.h for C) as an installable
# library, shared (libahrs-core.so.1) and static (libahrs-core.a), with an exported CMake package
# (find_package(ahrs-core): ahrs::ahrs-core, ahrs::ahrs-core-static) and a pkg-config file; the
# Python module ahrsfw (lib/python, pybind11) over the static one.
# The program `ahrs` keeps linking ahrs_core (non-PIC) as before: these are the same sources
# compiled once more, position-independent, only the API exported from the shared library.
set(AHRS_LIB_SOVERSION 1)
set(AHRS_LIB_SOURCES)
set(AHRS_CORE_SOURCES)
include(${CMAKE_SOURCE_DIR}/core/src/estimator_sources.cmake)
include(${CMAKE_SOURCE_DIR}/core/src/metrics_sources.cmake)
include(${CMAKE_SOURCE_DIR}/core/src/pipeline_sources.cmake)
list(APPEND AHRS_LIB_SOURCES ${AHRS_CORE_SOURCES}
  ${CMAKE_SOURCE_DIR}/firmware/io/params_file.cpp
  ${CMAKE_SOURCE_DIR}/firmware/io/calibration_file.cpp
  ${CMAKE_SOURCE_DIR}/firmware/io/toml_precheck.cpp
  ${CMAKE_SOURCE_DIR}/firmware/io/text_escape.cpp
  ${CMAKE_SOURCE_DIR}/firmware/io/shown.cpp
  ${CMAKE_SOURCE_DIR}/firmware/io/replay_csv.cpp
  ${CMAKE_BINARY_DIR}/firmware/generated/default_params.cpp)

# Two object sets, both position-independent with only the API visible: the sources of core/ and
# firmware/io again (left out of compile_commands.json: the lint tests analyse them once, as the
# program's; two entries for one file make cppcheck --project find no file at all), and the API.
foreach(part reused api)
  add_library(ahrs_lib_${part} OBJECT)
  set_target_properties(ahrs_lib_${part} PROPERTIES POSITION_INDEPENDENT_CODE ON
    CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
  target_include_directories(ahrs_lib_${part} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include
    ${CMAKE_SOURCE_DIR}/core/include ${CMAKE_SOURCE_DIR}/firmware/include)
  target_link_libraries(ahrs_lib_${part} PRIVATE Eigen3::Eigen ahrs_tomlpp ZLIB::ZLIB ahrs_warnings)
  target_compile_definitions(ahrs_lib_${part} PRIVATE EIGEN_NO_AUTOMATIC_RESIZING AHRS_VERSION="${PROJECT_VERSION}")
endforeach()
target_sources(ahrs_lib_reused PRIVATE ${AHRS_LIB_SOURCES})
set_target_properties(ahrs_lib_reused PROPERTIES EXPORT_COMPILE_COMMANDS OFF)
target_sources(ahrs_lib_api PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src/library.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/c_api.cpp)

# The usual multiarch layout (/usr/lib/<triplet>) for the packages.
if(CMAKE_LIBRARY_ARCHITECTURE)
  set(AHRS_LIBDIR lib/${CMAKE_LIBRARY_ARCHITECTURE})
else()
  set(AHRS_LIBDIR lib)
endif()

foreach(kind shared static)
  string(TOUPPER ${kind} KIND)
  add_library(ahrs-core-${kind} ${KIND} $<TARGET_OBJECTS:ahrs_lib_reused> $<TARGET_OBJECTS:ahrs_lib_api>)
  set_target_properties(ahrs-core-${kind} PROPERTIES OUTPUT_NAME ahrs-core EXPORT_NAME ahrs-core-${kind})
  target_include_directories(ahrs-core-${kind} INTERFACE
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/core/include>
    $<INSTALL_INTERFACE:include>)
  target_compile_features(ahrs-core-${kind} INTERFACE cxx_std_20)
  target_link_libraries(ahrs-core-${kind} PRIVATE ZLIB::ZLIB)
endforeach()
set_target_properties(ahrs-core-shared PROPERTIES EXPORT_NAME ahrs-core
  VERSION ${AHRS_LIB_SOVERSION}.0.0 SOVERSION ${AHRS_LIB_SOVERSION})
# Only the API leaves the shared library; a missing symbol is a link error, not a load error.
# (Not with clang's sanitizers: their runtime is linked into the executable, and the shared
# library's references to it resolve when the program loads it.)
if(NOT (AHRS_SANITIZE AND CMAKE_CXX_COMPILER_ID STREQUAL "Clang"))
  target_link_options(ahrs-core-shared PRIVATE -Wl,--no-undefined)
endif()

install(TARGETS ahrs-core-shared EXPORT ahrs-core-targets
  LIBRARY DESTINATION ${AHRS_LIBDIR} COMPONENT libahrs-core1 NAMELINK_COMPONENT libahrs-core-dev)
install(TARGETS ahrs-core-static EXPORT ahrs-core-targets
  ARCHIVE DESTINATION ${AHRS_LIBDIR} COMPONENT libahrs-core-dev)
install(FILES include/ahrs_core.h DESTINATION include COMPONENT libahrs-core-dev)
install(FILES include/ahrs/ahrs_core.hpp DESTINATION include/ahrs COMPONENT libahrs-core-dev)
# estimator.hpp (the parameter structs) and param_table.hpp, which it includes (Vec3f, ParamRange)
install(FILES ${CMAKE_SOURCE_DIR}/core/include/ahrs/core/estimator.hpp ${CMAKE_SOURCE_DIR}/core/include/ahrs/core/param_table.hpp
  DESTINATION include/ahrs/core COMPONENT libahrs-core-dev)
install(EXPORT ahrs-core-targets NAMESPACE ahrs:: DESTINATION ${AHRS_LIBDIR}/cmake/ahrs-core
  COMPONENT libahrs-core-dev)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/ahrs-coreConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/ahrs-coreConfig.cmake
  INSTALL_DESTINATION ${AHRS_LIBDIR}/cmake/ahrs-core)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/ahrs-coreConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/ahrs-coreConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/ahrs-coreConfigVersion.cmake
  DESTINATION ${AHRS_LIBDIR}/cmake/ahrs-core COMPONENT libahrs-core-dev)
configure_file(ahrs-core.pc.in ${CMAKE_CURRENT_BINARY_DIR}/ahrs-core.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/ahrs-core.pc DESTINATION ${AHRS_LIBDIR}/pkgconfig COMPONENT libahrs-core-dev)

# ---- the Python module ahrsfw -----------------------------------------------------------------
# AHRS_PYTHON=AUTO builds it when Debian's python3-dev and python3-pybind11 (pybind11-dev) are there
# for the target: in the host build /usr/bin/python3 (not a python3 earlier in PATH); in a cross
# build the target's Python unpacked into AHRS_PYTHON_SYSROOT (scripts/lib/python-sysroot.sh:
# headers, the target's pyconfig.h, an interpreter with NumPy for the tests under qemu-user).
set(AHRS_PYTHON "AUTO" CACHE STRING "Python module ahrsfw (pybind11): AUTO, ON or OFF")
set_property(CACHE AHRS_PYTHON PROPERTY STRINGS AUTO ON OFF)
set(AHRS_PYTHON_SYSROOT "" CACHE PATH "cross builds: the target's Python 3 and NumPy, unpacked (scripts/lib/python-sysroot.sh)")
set(AHRS_HAVE_PYTHON OFF)
set(_py_why "python3-dev, python3-numpy or python3-pybind11 is missing")
# Not in the sanitizer build: python3 would need libasan preloaded to import an ASan module.
if(AHRS_PYTHON STREQUAL "OFF" OR AHRS_SANITIZE)
  set(_py_why "AHRS_PYTHON=OFF or the sanitizer build")
elseif(CMAKE_CROSSCOMPILING)
  include(${CMAKE_CURRENT_SOURCE_DIR}/python/cross_python.cmake)
else()
  if(NOT Python_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python 3 COMPONENTS Interpreter Development.Module NumPy)
  if(Python_FOUND AND Python_NumPy_FOUND)
    set(PYBIND11_FINDPYTHON ON)
    find_package(pybind11 CONFIG QUIET)
    if(pybind11_FOUND)
      set(AHRS_HAVE_PYTHON ON)
    endif()
  endif()
endif()
if(AHRS_PYTHON STREQUAL "ON" AND NOT AHRS_HAVE_PYTHON)
  message(FATAL_ERROR "AHRS_PYTHON=ON but ${_py_why}")
endif()
if(AHRS_HAVE_PYTHON)
  message(STATUS "ahrs: Python module ahrsfw: ON")
else()
  message(STATUS "ahrs: Python module ahrsfw: OFF (${_py_why})")
endif()
if(AHRS_HAVE_PYTHON AND NOT CMAKE_CROSSCOMPILING)
  pybind11_add_module(ahrsfw MODULE python/ahrsfw.cpp)
  # how the tests run Python with the module of this build importable
  set(AHRS_PYTHON_TEST_COMMAND ${Python_EXECUTABLE} PARENT_SCOPE)
  set(AHRS_PYTHON_TEST_ENV "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR}/python" PARENT_SCOPE)
endif()
if(AHRS_HAVE_PYTHON)
  target_link_libraries(ahrsfw PRIVATE ahrs-core-static ahrs_warnings)
  set_target_properties(ahrsfw PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/python)
  # Debian's python3 looks in /usr/lib/python3/dist-packages; the extension suffix names the ABI.
  install(TARGETS ahrsfw LIBRARY DESTINATION lib/python3/dist-packages COMPONENT python3-ahrsfw)
  set(AHRS_PYTHON_MODULE_DIR ${CMAKE_CURRENT_BINARY_DIR}/python PARENT_SCOPE)
  set(AHRS_PYTHON_EXECUTABLE ${Python_EXECUTABLE} PARENT_SCOPE)
  set(Python_VERSION_MAJOR ${Python_VERSION_MAJOR} PARENT_SCOPE)
  set(Python_VERSION_MINOR ${Python_VERSION_MINOR} PARENT_SCOPE)
  math(EXPR _next "${Python_VERSION_MINOR} + 1")
  set(AHRS_PYTHON_NEXT_MINOR ${_next} PARENT_SCOPE)
endif()
set(AHRS_HAVE_PYTHON ${AHRS_HAVE_PYTHON} PARENT_SCOPE)
set(AHRS_LIBDIR ${AHRS_LIBDIR} PARENT_SCOPE)
