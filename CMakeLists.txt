# phrod: port-Hamiltonian Cosserat rods for continuum robots.
#
# Targets:
#   phrod_core   C++17 library (Eigen, SUNDIALS), no Python dependency.
#   _core        pybind11 module, installed as phrod._core (only when built by scikit-build-core
#                or with -DPHROD_BUILD_PYTHON=ON).
#   phrod_test_* GoogleTest executables run by ctest (-DPHROD_BUILD_TESTS=ON).
#   bench_*      benchmark executables (-DPHROD_BUILD_BENCHMARKS=ON).
cmake_minimum_required(VERSION 3.18)
project(phrod VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

if(SKBUILD)
  set(_phrod_python_default ON)
else()
  set(_phrod_python_default OFF)
endif()
option(PHROD_BUILD_PYTHON "Build the pybind11 module phrod._core" ${_phrod_python_default})
option(PHROD_BUILD_TESTS "Build the C++ tests (GoogleTest, run by ctest)" OFF)
option(PHROD_BUILD_BENCHMARKS "Build the benchmark executables" OFF)

# ---- System libraries -------------------------------------------------------------------------
find_package(Eigen3 CONFIG QUIET)
if(NOT Eigen3_FOUND)
  message(FATAL_ERROR
    "phrod needs Eigen 3.3 or newer and did not find its CMake config (Eigen3Config.cmake).\n"
    "On Debian/Ubuntu install it with:  apt-get install libeigen3-dev")
endif()

find_package(SUNDIALS CONFIG QUIET)
if(NOT SUNDIALS_FOUND)
  message(FATAL_ERROR
    "phrod needs SUNDIALS (CVODE, IDA, KLU, band) and did not find its CMake config "
    "(SUNDIALSConfig.cmake).\nOn Debian/Ubuntu install it with:  apt-get install libsundials-dev")
endif()
if(SUNDIALS_VERSION VERSION_LESS 6.0)
  message(FATAL_ERROR
    "phrod needs SUNDIALS 6.0 or newer, found ${SUNDIALS_VERSION}. "
    "On Debian/Ubuntu install it with:  apt-get install libsundials-dev")
endif()
foreach(_component cvode ida sunlinsolklu sunlinsolband sunmatrixsparse sunmatrixband
                   nvecserial)
  if(NOT TARGET SUNDIALS::${_component}_shared AND NOT TARGET SUNDIALS::${_component})
    message(FATAL_ERROR
      "The SUNDIALS found (${SUNDIALS_VERSION}) lacks the component '${_component}'. "
      "On Debian/Ubuntu install the full package:  apt-get install libsundials-dev")
  endif()
endforeach()
message(STATUS "phrod: SUNDIALS ${SUNDIALS_VERSION}, Eigen ${Eigen3_VERSION}")

# SUNDIALS 7 renamed its core target (generic -> core); pick whichever exists.
set(PHROD_SUNDIALS_LIBS)
foreach(_component cvode ida sunlinsolklu sunlinsolband sunmatrixsparse sunmatrixband
                   sunmatrixdense sunlinsoldense nvecserial)
  if(TARGET SUNDIALS::${_component}_shared)
    list(APPEND PHROD_SUNDIALS_LIBS SUNDIALS::${_component}_shared)
  elseif(TARGET SUNDIALS::${_component})
    list(APPEND PHROD_SUNDIALS_LIBS SUNDIALS::${_component})
  endif()
endforeach()
if(TARGET SUNDIALS::core_shared)
  list(APPEND PHROD_SUNDIALS_LIBS SUNDIALS::core_shared)
elseif(TARGET SUNDIALS::core)
  list(APPEND PHROD_SUNDIALS_LIBS SUNDIALS::core)
endif()

# ---- The C++ core ------------------------------------------------------------------------------
# One source per physical concept in cpp/<layer>/; new concepts are picked up without editing
# this file.
file(GLOB_RECURSE PHROD_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/*.cpp)
add_library(phrod_core STATIC ${PHROD_CORE_SOURCES})
add_library(phrod::core ALIAS phrod_core)
target_include_directories(phrod_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
# Internal headers (cpp/integrators/newton_lu.hpp, ...) are included as "integrators/..." from
# any layer, the same spelling wherever the includer sits.
target_include_directories(phrod_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp)
target_link_libraries(phrod_core PUBLIC Eigen3::Eigen ${PHROD_SUNDIALS_LIBS})
target_compile_definitions(phrod_core PUBLIC
  PHROD_VERSION="${PROJECT_VERSION}" PHROD_SUNDIALS_VERSION="${SUNDIALS_VERSION}")
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(phrod_core PRIVATE -Wall -Wextra -Wpedantic)
endif()

# ---- Python module -----------------------------------------------------------------------------
if(PHROD_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB PHROD_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bindings/*.cpp)
  pybind11_add_module(_core ${PHROD_BINDING_SOURCES})
  target_link_libraries(_core PRIVATE phrod_core)
  install(TARGETS _core DESTINATION phrod)
endif()

# ---- Tests and benchmarks ----------------------------------------------------------------------
if(PHROD_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
if(PHROD_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
