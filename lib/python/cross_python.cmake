# The module ahrsfw in a cross build (included by lib/CMakeLists.txt when CMAKE_CROSSCOMPILING):
# built with the cross compiler against the target's Python headers in AHRS_PYTHON_SYSROOT (the
# Debian packages of scripts/lib/python-sysroot.list unpacked there; Python.h and the target's own
# pyconfig.h from libpython3.X-dev) and pybind11's headers (python3-pybind11: architecture-
# independent, in /usr/include, which Debian's cross compilers search). No libpython is linked: an
# extension module takes the interpreter's symbols at import. Sets AHRS_HAVE_PYTHON, _py_why,
# Python_VERSION_MAJOR/MINOR and, for the tests, the interpreter under the target's qemu-user.
if(NOT AHRS_PYTHON_SYSROOT)
  set(_py_why "this is a cross build without AHRS_PYTHON_SYSROOT (scripts/test and scripts/package set it up)")
  return()
endif()
set(_r ${AHRS_PYTHON_SYSROOT})
set(_t ${CMAKE_LIBRARY_ARCHITECTURE})
file(GLOB _py_h LIST_DIRECTORIES false "${_r}/usr/include/python3.*/patchlevel.h")
list(LENGTH _py_h _n)
if(NOT _n EQUAL 1)
  set(_py_why "AHRS_PYTHON_SYSROOT=${_r}: expected one usr/include/python3.X/patchlevel.h, found ${_n}")
  return()
endif()
file(STRINGS ${_py_h} _maj REGEX "^#define PY_MAJOR_VERSION[ \t]+[0-9]+")
file(STRINGS ${_py_h} _min REGEX "^#define PY_MINOR_VERSION[ \t]+[0-9]+")
string(REGEX REPLACE ".*[ \t]([0-9]+)$" "\\1" Python_VERSION_MAJOR "${_maj}")
string(REGEX REPLACE ".*[ \t]([0-9]+)$" "\\1" Python_VERSION_MINOR "${_min}")
set(_v ${Python_VERSION_MAJOR}.${Python_VERSION_MINOR})
set(_sysconfig ${_r}/usr/lib/python${_v}/_sysconfigdata__${_t}.py)
find_path(AHRS_PYBIND11_INCLUDE_DIR pybind11/pybind11.h)
foreach(_need usr/include/python${_v}/Python.h usr/include/${_t}/python${_v}/pyconfig.h
              usr/lib/python${_v}/_sysconfigdata__${_t}.py usr/bin/python${_v}
              usr/lib/python3/dist-packages/numpy/__init__.py)
  if(NOT EXISTS ${_r}/${_need})
    set(_py_why "AHRS_PYTHON_SYSROOT=${_r} has no ${_need} (for ${_t})")
    return()
  endif()
endforeach()
if(NOT AHRS_PYBIND11_INCLUDE_DIR)
  set(_py_why "pybind11/pybind11.h not found (Debian package python3-pybind11)")
  return()
endif()
# The file name's ABI tag, as the target's interpreter will look for it: '.cpython-311-aarch64-linux-gnu.so'.
file(STRINGS ${_sysconfig} _ext REGEX "'EXT_SUFFIX': '[^']+'" LIMIT_COUNT 1)
string(REGEX REPLACE ".*'EXT_SUFFIX': '([^']+)'.*" "\\1" _ext "${_ext}")
if(NOT _ext MATCHES "^\\.cpython-[0-9]+-${_t}\\.so$")
  set(_py_why "EXT_SUFFIX of ${_sysconfig}: '${_ext}', expected .cpython-XY-${_t}.so")
  return()
endif()

add_library(ahrsfw MODULE ${CMAKE_CURRENT_SOURCE_DIR}/python/ahrsfw.cpp)
# What pybind11_add_module does on Linux: no lib prefix, the ABI suffix, hidden symbols (only
# PyInit_ahrsfw is exported, by pybind11's PYBIND11_MODULE).
set_target_properties(ahrsfw PROPERTIES PREFIX "" SUFFIX "${_ext}"
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
# The sysroot's python3.X first (its pyconfig.h wrapper includes <${_t}/python3.X/pyconfig.h>,
# found in the sysroot's usr/include before the host's /usr/include).
target_include_directories(ahrsfw SYSTEM PRIVATE ${_r}/usr/include/python${_v} ${_r}/usr/include
  ${AHRS_PYBIND11_INCLUDE_DIR})
set(AHRS_HAVE_PYTHON ON)
set(Python_EXECUTABLE ${_r}/usr/bin/python${_v})
# The tests: the target's python3.X under qemu-user (the toolchain's emulator, with the sysroot as
# the loader's root), its standard library and NumPy from the sysroot, the module of this build.
list(GET CMAKE_CROSSCOMPILING_EMULATOR 0 _qemu)
set(AHRS_PYTHON_TEST_COMMAND ${_qemu} -L ${_r} ${_r}/usr/bin/python${_v} PARENT_SCOPE)
set(AHRS_PYTHON_TEST_ENV "PYTHONHOME=${_r}/usr;PYTHONNOUSERSITE=1;PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR}/python"
  PARENT_SCOPE)
message(STATUS "ahrs: cross Python ${_v} from ${_r}, module suffix ${_ext}")
