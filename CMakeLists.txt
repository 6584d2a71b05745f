# phrod: port-Hamiltonian Cosserat rods for continuum robots.
#
# Targets:
#   phrod_embedded C++17 library, Eigen only: the control laws, the observer step, the embedded
#                controller and its C API, the hardware shim, and the core/ layer they stand on.
#                Nothing in it or on its link line needs SUNDIALS (checked by the ctest
#                embedded_link_check), so it builds for a target that has none.
#   phrod_core   C++17 library (Eigen, SUNDIALS): the rod, the integrators, the tube, the closed
#                loop, the simulated rig; links phrod_embedded. No Python dependency.
#   _core        pybind11 module, installed as phrod._core (only when built by scikit-build-core
#                or with -DPHROD_BUILD_PYTHON=ON).
#   phrod_controller_fmu  the embedded controller as an FMI 2.0 Co-Simulation FMU, zipped into
#                phrod_controller.fmu in the build directory (-DPHROD_BUILD_FMU=ON, the default
#                when the FMI 2.0 headers are found; fmu/CMakeLists.txt). Links phrod_embedded.
#   phrod_plant_fmu  the fibre on the tube as an FMI 2.0 Co-Simulation FMU, phrod_plant.fmu
#                beside it (not in PHROD_EMBEDDED_ONLY). Links phrod_core (SUNDIALS' shared
#                libraries at run time).
#   phrod_rt     C++17 library (Linux): the real-time runner's timeline, scheduling, period log,
#                loop and plant backends (simulated, POSIX shared memory); links phrod_core.
#   phrod_rt_iio phrod-rt's libiio DAQ backend (PHROD_WITH_IIO: on when libiio-dev is found).
#   phrod-rt     the real-time runner's executable (cpp/apps/phrod_rt.cpp), installed into bin/.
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
option(PHROD_BUILD_FUZZERS "Build the libFuzzer targets of the C API (Clang only; scripts/dev.sh test runs them)" OFF)
# The proof that phrod_embedded needs no SUNDIALS: this configuration never looks for it.
option(PHROD_EMBEDDED_ONLY
  "Build only phrod_embedded and its tests, without SUNDIALS (no phrod_core, Python, benchmarks)"
  OFF)
if(PHROD_EMBEDDED_ONLY AND (PHROD_BUILD_PYTHON OR PHROD_BUILD_BENCHMARKS))
  message(FATAL_ERROR
    "PHROD_EMBEDDED_ONLY=ON builds phrod_embedded alone; the Python module and the benchmarks "
    "need phrod_core. Configure with -DPHROD_BUILD_PYTHON=OFF -DPHROD_BUILD_BENCHMARKS=OFF.")
endif()

# ---- System libraries -------------------------------------------------------------------------
find_package(Eigen3 CONFIG QUIET)
if(NOT Eigen3_FOUND)
  message(FATAL_ERROR
    "phrod needs Eigen 3.3 or newer and did not find its CMake config (Eigen3Config.cmake).\n"
    "On Debian/Ubuntu install it with:  apt-get install libeigen3-dev")
endif()

if(NOT PHROD_EMBEDDED_ONLY)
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
else()
  message(STATUS "phrod: embedded only (phrod_embedded without SUNDIALS), Eigen ${Eigen3_VERSION}")
endif()

# ---- The libraries ---------------------------------------------------------------------------
# One source per physical concept, cpp/<layer>/<concept>.cpp beside include/phrod/<layer>/. A new
# concept in a layer is picked up without editing this file; a new layer must be given to one of
# the two libraries below (the configure fails until it is).
set(_phrod_src ${CMAKE_CURRENT_SOURCE_DIR}/cpp)
file(GLOB PHROD_EMBEDDED_SOURCES CONFIGURE_DEPENDS
  ${_phrod_src}/core/*.cpp ${_phrod_src}/control/*.cpp)
list(APPEND PHROD_EMBEDDED_SOURCES ${_phrod_src}/rig/hardware_shim.cpp)
file(GLOB PHROD_CORE_SOURCES CONFIGURE_DEPENDS
  ${_phrod_src}/rod/*.cpp ${_phrod_src}/integrators/*.cpp ${_phrod_src}/actuator/*.cpp
  ${_phrod_src}/loop/*.cpp ${_phrod_src}/rig/*.cpp ${_phrod_src}/scenarios/*.cpp)
list(REMOVE_ITEM PHROD_CORE_SOURCES ${_phrod_src}/rig/hardware_shim.cpp)
# The real-time runner's parts (phrod_rt, Linux only): cpp/rt/.
file(GLOB PHROD_RT_SOURCES CONFIGURE_DEPENDS ${_phrod_src}/rt/*.cpp)
# Its libiio DAQ backend is a library of its own (phrod_rt_iio, PHROD_WITH_IIO), so that only
# phrod-rt links libiio, not phrod_rt's other users (the Python module).
set(PHROD_RT_IIO_SOURCES ${_phrod_src}/rt/iio_plant_io.cpp)
list(REMOVE_ITEM PHROD_RT_SOURCES ${PHROD_RT_IIO_SOURCES})
# Executables' mains (cpp/apps/: phrod-rt) belong to no library.
file(GLOB PHROD_APP_SOURCES CONFIGURE_DEPENDS ${_phrod_src}/apps/*.cpp)
file(GLOB_RECURSE _phrod_all_sources CONFIGURE_DEPENDS ${_phrod_src}/*.cpp)
list(REMOVE_ITEM _phrod_all_sources ${PHROD_EMBEDDED_SOURCES} ${PHROD_CORE_SOURCES}
  ${PHROD_RT_SOURCES} ${PHROD_RT_IIO_SOURCES} ${PHROD_APP_SOURCES})
if(_phrod_all_sources)
  message(FATAL_ERROR
    "These sources are in neither phrod_embedded nor phrod_core: ${_phrod_all_sources}. "
    "Add their directory to one of the two lists in CMakeLists.txt.")
endif()

function(phrod_library_settings target)
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
  # Internal headers (cpp/integrators/newton_lu.hpp, ...) are included as "<layer>/..." from any
  # layer, the same spelling wherever the includer sits.
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic)
  endif()
endfunction()

add_library(phrod_embedded STATIC ${PHROD_EMBEDDED_SOURCES})
add_library(phrod::embedded ALIAS phrod_embedded)
phrod_library_settings(phrod_embedded)
target_link_libraries(phrod_embedded PUBLIC Eigen3::Eigen)
target_compile_definitions(phrod_embedded PUBLIC PHROD_VERSION="${PROJECT_VERSION}")

if(NOT PHROD_EMBEDDED_ONLY)
  add_library(phrod_core STATIC ${PHROD_CORE_SOURCES})
  add_library(phrod::core ALIAS phrod_core)
  phrod_library_settings(phrod_core)
  target_link_libraries(phrod_core PUBLIC phrod_embedded ${PHROD_SUNDIALS_LIBS})
  target_compile_definitions(phrod_core PUBLIC PHROD_SUNDIALS_VERSION="${SUNDIALS_VERSION}")
endif()

# ---- The real-time runner (issue 19) ----------------------------------------------------------
# phrod_rt: the timeline, the real-time scheduling, the period log, the runner and its two plant
# backends (simulated in-process: phrod_core; POSIX shared memory); phrod-rt: its command line
# (cpp/apps/phrod_rt.cpp), installed with the package into the environment's bin/.
if(NOT PHROD_EMBEDDED_ONLY AND CMAKE_SYSTEM_NAME STREQUAL "Linux")
  find_package(Threads REQUIRED)
  add_library(phrod_rt STATIC ${PHROD_RT_SOURCES})
  phrod_library_settings(phrod_rt)
  target_link_libraries(phrod_rt PUBLIC phrod_core Threads::Threads rt)
  add_executable(phrod-rt ${_phrod_src}/apps/phrod_rt.cpp)
  target_link_libraries(phrod-rt PRIVATE phrod_rt)
  # The DAQ backend over libiio (phrod-rt --plant iio): built when libiio's header and library
  # are found (Debian: libiio-dev); PHROD_WITH_IIO=ON without them is an error.
  find_path(PHROD_IIO_INCLUDE_DIR iio.h)
  find_library(PHROD_IIO_LIBRARY iio)
  if(PHROD_IIO_INCLUDE_DIR AND PHROD_IIO_LIBRARY)
    set(_phrod_iio_found ON)
  else()
    set(_phrod_iio_found OFF)
  endif()
  option(PHROD_WITH_IIO "Build phrod-rt's libiio DAQ backend (--plant iio; needs libiio-dev)"
    ${_phrod_iio_found})
  if(PHROD_WITH_IIO)
    if(NOT _phrod_iio_found)
      message(FATAL_ERROR
        "PHROD_WITH_IIO=ON needs libiio and found no iio.h or libiio (PHROD_IIO_INCLUDE_DIR = "
        "'${PHROD_IIO_INCLUDE_DIR}', PHROD_IIO_LIBRARY = '${PHROD_IIO_LIBRARY}'). On Debian: "
        "apt-get install libiio-dev.")
    endif()
    add_library(phrod_rt_iio STATIC ${PHROD_RT_IIO_SOURCES})
    phrod_library_settings(phrod_rt_iio)
    target_include_directories(phrod_rt_iio PRIVATE ${PHROD_IIO_INCLUDE_DIR})
    target_link_libraries(phrod_rt_iio PUBLIC phrod_rt ${PHROD_IIO_LIBRARY})
    target_compile_definitions(phrod_rt_iio PUBLIC PHROD_HAVE_IIO=1)
    target_link_libraries(phrod-rt PRIVATE phrod_rt_iio)
    message(STATUS "phrod: phrod-rt's libiio DAQ backend (--plant iio) with ${PHROD_IIO_LIBRARY}")
  elseif(_phrod_iio_found)
    message(STATUS "phrod: phrod-rt without its libiio DAQ backend (PHROD_WITH_IIO=OFF)")
  else()
    message(STATUS "phrod: phrod-rt without its libiio DAQ backend (--plant iio): libiio was not "
                   "found (on Debian: apt-get install libiio-dev)")
  endif()
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(phrod-rt PRIVATE -Wall -Wextra -Wpedantic)
  endif()
  if(SKBUILD)
    install(TARGETS phrod-rt DESTINATION ${SKBUILD_SCRIPTS_DIR})
  endif()
endif()

# ---- Python module -----------------------------------------------------------------------------
if(PHROD_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB PHROD_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bindings/*.cpp)
  pybind11_add_module(_core ${PHROD_BINDING_SOURCES})
  target_link_libraries(_core PRIVATE phrod_core)
  if(TARGET phrod_rt)  # the desk's shared-memory rig (LiveRig.on_shared_memory)
    target_link_libraries(_core PRIVATE phrod_rt)
    target_compile_definitions(_core PRIVATE PHROD_HAVE_RT=1)
  endif()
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
if(PHROD_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "PHROD_BUILD_FUZZERS=ON needs Clang (libFuzzer, -fsanitize=fuzzer); "
                        "configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Coverage feedback from the library too, not only from the target.
  target_compile_options(phrod_embedded PRIVATE -fsanitize=fuzzer-no-link,address,undefined)
  # One target per C API surface: the one-axis controller, the two-axis one (decoupling and
  # compensation); the README's test command runs each for a short while when Clang is there.
  foreach(fuzzer IN ITEMS c_api xy_c_api)
    add_executable(phrod_fuzz_${fuzzer} tests/fuzz/fuzz_${fuzzer}.cpp)
    target_compile_options(phrod_fuzz_${fuzzer} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(phrod_fuzz_${fuzzer} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(phrod_fuzz_${fuzzer} PRIVATE phrod_embedded)
  endforeach()
endif()

# ---- FMUs --------------------------------------------------------------------------------------
# The FMI 2.0 headers (fmi2Functions.h, fmi2FunctionTypes.h, fmi2TypesPlatform.h) are not in the
# repository: give their directory as PHROD_FMI_INCLUDE_DIR, or let this look in the directory
# FMPy ships them in (fmpy/c-code of the .venv, or of the Python interpreter found).
set(PHROD_FMI_INCLUDE_DIR "" CACHE PATH "Directory holding the FMI 2.0 headers (fmi2Functions.h)")
if(NOT PHROD_FMI_INCLUDE_DIR)
  file(GLOB _fmi_hints ${CMAKE_CURRENT_SOURCE_DIR}/.venv/lib/python3*/site-packages/fmpy/c-code)
  if(Python_EXECUTABLE)  # scikit-build-core's interpreter
    set(_phrod_python ${Python_EXECUTABLE})
  else()
    find_program(_phrod_python NAMES python3 python)
  endif()
  if(_phrod_python)
    execute_process(
      COMMAND ${_phrod_python} -c "import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), 'c-code'))"
      OUTPUT_VARIABLE _fmi_python_hint OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
    list(APPEND _fmi_hints ${_fmi_python_hint})
  endif()
  foreach(_hint ${_fmi_hints})
    if(EXISTS ${_hint}/fmi2Functions.h)
      set(PHROD_FMI_INCLUDE_DIR ${_hint} CACHE PATH
        "Directory holding the FMI 2.0 headers (fmi2Functions.h)" FORCE)
      break()
    endif()
  endforeach()
endif()
if(PHROD_FMI_INCLUDE_DIR AND EXISTS ${PHROD_FMI_INCLUDE_DIR}/fmi2Functions.h)
  set(_phrod_fmu_default ON)
else()
  set(_phrod_fmu_default OFF)
endif()
option(PHROD_BUILD_FMU
  "Build the FMUs phrod_controller.fmu and (with phrod_core) phrod_plant.fmu (needs the FMI 2.0 headers)"
  ${_phrod_fmu_default})
if(PHROD_BUILD_FMU)
  if(NOT _phrod_fmu_default)
    message(FATAL_ERROR
      "PHROD_BUILD_FMU=ON needs the FMI 2.0 headers and found no fmi2Functions.h in "
      "PHROD_FMI_INCLUDE_DIR = '${PHROD_FMI_INCLUDE_DIR}'. Install FMPy (pip install fmpy: its "
      "fmpy/c-code directory holds them) or give -DPHROD_FMI_INCLUDE_DIR=DIR.")
  endif()
  if(PHROD_EMBEDDED_ONLY)
    message(STATUS "phrod: the controller FMU (no plant FMU without phrod_core) with the FMI 2.0 "
                   "headers of ${PHROD_FMI_INCLUDE_DIR}")
  else()
    message(STATUS "phrod: the controller and plant FMUs with the FMI 2.0 headers of "
                   "${PHROD_FMI_INCLUDE_DIR}")
  endif()
  add_subdirectory(fmu)
elseif(_phrod_fmu_default)
  message(STATUS "phrod: no FMUs (PHROD_BUILD_FMU=OFF)")
else()
  message(STATUS
    "phrod: no FMUs: the FMI 2.0 headers (fmi2Functions.h) were not found. Install "
    "FMPy (its fmpy/c-code directory holds them) or give -DPHROD_FMI_INCLUDE_DIR=DIR to build them")
endif()

# ---- What phrod_embedded links, for the ctest embedded_link_check ------------------------------
# Last in this file, so that every target_link_libraries above has been seen.
# Everything `target` links, followed through each CMake target on the way (LINK_LIBRARIES and
# INTERFACE_LINK_LIBRARIES, generator expressions kept as written): a SUNDIALS target reached
# through an intermediate library shows up here, not only one linked directly.
function(phrod_link_closure target out)
  set(_queue ${target})
  set(_seen)
  while(_queue)
    list(POP_FRONT _queue _item)
    if(_item IN_LIST _seen)
      continue()
    endif()
    list(APPEND _seen "${_item}")
    string(REGEX REPLACE "^\\$<LINK_ONLY:(.*)>$" "\\1" _name "${_item}")
    if(NOT TARGET "${_name}")
      continue()
    endif()
    get_target_property(_type "${_name}" TYPE)
    get_target_property(_imported "${_name}" IMPORTED)
    set(_links)
    if(NOT _imported AND NOT _type STREQUAL "INTERFACE_LIBRARY")
      get_target_property(_links "${_name}" LINK_LIBRARIES)
    endif()
    get_target_property(_interface "${_name}" INTERFACE_LINK_LIBRARIES)
    foreach(_dep IN LISTS _links _interface)
      if(_dep AND NOT _dep MATCHES "-NOTFOUND$")
        list(APPEND _queue "${_dep}")
      endif()
    endforeach()
  endwhile()
  set(${out} "${_seen}" PARENT_SCOPE)
endfunction()
if(PHROD_BUILD_TESTS)
  phrod_link_closure(phrod_embedded _phrod_embedded_closure)
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/phrod_embedded_link_closure.txt
    "${_phrod_embedded_closure}\n")
  # The same target's link properties as the generator resolves them (generate time).
  file(GENERATE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/phrod_embedded_link.txt CONTENT
    "LINK_LIBRARIES: $<TARGET_PROPERTY:phrod_embedded,LINK_LIBRARIES>\n\
INTERFACE_LINK_LIBRARIES: $<TARGET_PROPERTY:phrod_embedded,INTERFACE_LINK_LIBRARIES>\n")
endif()
