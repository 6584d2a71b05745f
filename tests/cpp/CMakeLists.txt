# One GoogleTest executable per concept: tests/cpp/test_<concept>.cpp.
find_package(GTest CONFIG QUIET)
if(NOT GTest_FOUND)
  message(FATAL_ERROR
    "The C++ tests need GoogleTest. On Debian/Ubuntu install it with:  apt-get install libgtest-dev")
endif()
include(GoogleTest)

# The tests of code in phrod_embedded that need nothing else link phrod_embedded alone, so they
# also build and run with -DPHROD_EMBEDDED_ONLY=ON, where SUNDIALS is never looked for. The
# others link phrod_core (which links phrod_embedded).
set(PHROD_EMBEDDED_TESTS test_params test_trajectory test_hysteresis test_creep test_axis_coupling
  test_tube_nonlinearity test_interruption test_c_api_harness test_sample_log test_learning_buffer
  test_mode_estimator test_bouc_wen)

file(GLOB PHROD_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(_source ${PHROD_TEST_SOURCES})
  get_filename_component(_name ${_source} NAME_WE)
  if(_name IN_LIST PHROD_EMBEDDED_TESTS)
    set(_library phrod_embedded)
  elseif(PHROD_EMBEDDED_ONLY)
    continue()
  elseif(_name STREQUAL "test_rt_iio_plant_io")  # phrod-rt's libiio backend (PHROD_WITH_IIO)
    if(NOT TARGET phrod_rt_iio)
      continue()
    endif()
    set(_library phrod_rt_iio)
  elseif(_name MATCHES "^test_rt_")  # the real-time runner's parts (Linux)
    if(NOT TARGET phrod_rt)
      continue()
    endif()
    set(_library phrod_rt)
  else()
    set(_library phrod_core)
  endif()
  add_executable(phrod_${_name} ${_source})
  target_link_libraries(phrod_${_name} PRIVATE ${_library} GTest::gtest GTest::gtest_main)
  if(_name MATCHES "^test_rt_")
    # Timing-sensitive (periods of 0.5-1 ms between processes): alone, not beside another test.
    gtest_discover_tests(phrod_${_name} DISCOVERY_TIMEOUT 60 PROPERTIES RUN_SERIAL TRUE)
  else()
    gtest_discover_tests(phrod_${_name} DISCOVERY_TIMEOUT 60)
  endif()
endforeach()

# The C API must link from a plain C program. tests/cpp/c_*.c link phrod_embedded only, as
# firmware would; tests/cpp/c_host_*.c also use the host side (phrod/loop/c_api_host.h) and link
# phrod_core.
file(GLOB PHROD_C_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/c_*.c)
foreach(_source ${PHROD_C_TEST_SOURCES})
  get_filename_component(_name ${_source} NAME_WE)
  if(NOT _name MATCHES "^c_host_")
    set(_library phrod_embedded)
  elseif(PHROD_EMBEDDED_ONLY)
    continue()
  else()
    set(_library phrod_core)
  endif()
  add_executable(phrod_${_name} ${_source})
  set_target_properties(phrod_${_name} PROPERTIES LINKER_LANGUAGE CXX)
  target_link_libraries(phrod_${_name} PRIVATE ${_library})
  add_test(NAME ${_name} COMMAND phrod_${_name})
endforeach()

# phrod_embedded must not need SUNDIALS: its link line (the files written at the end of the top
# CMakeLists.txt) names no SUNDIALS library, and the C program linked from it alone neither
# loads a libsundials nor holds a SUNDIALS symbol.
add_test(NAME embedded_link_check
  COMMAND ${CMAKE_COMMAND}
    -DLINK_FILE=${PROJECT_BINARY_DIR}/phrod_embedded_link.txt
    -DCLOSURE_FILE=${PROJECT_BINARY_DIR}/phrod_embedded_link_closure.txt
    -DEXECUTABLE=$<TARGET_FILE:phrod_c_embedded_controller>
    -DREADELF=${CMAKE_READELF} -DNM=${CMAKE_NM}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/check_embedded_link.cmake)
