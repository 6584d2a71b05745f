# One GoogleTest executable per concept: tests/cpp/test_<concept>.cpp.
find_package(GTest CONFIG QUIET)
if(NOT GTest_FOUND)
  message(FATAL_ERROR
    "The C++ tests need GoogleTest. On Debian/Ubuntu install it with:  apt-get install libgtest-dev")
endif()
include(GoogleTest)
file(GLOB PHROD_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(_source ${PHROD_TEST_SOURCES})
  get_filename_component(_name ${_source} NAME_WE)
  add_executable(phrod_${_name} ${_source})
  target_link_libraries(phrod_${_name} PRIVATE phrod_core GTest::gtest GTest::gtest_main)
  gtest_discover_tests(phrod_${_name} DISCOVERY_TIMEOUT 60)
endforeach()

# The C API must link from a plain C program (tests/cpp/c_*.c), when such programs exist.
file(GLOB PHROD_C_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/c_*.c)
foreach(_source ${PHROD_C_TEST_SOURCES})
  get_filename_component(_name ${_source} NAME_WE)
  add_executable(phrod_${_name} ${_source})
  set_target_properties(phrod_${_name} PROPERTIES LINKER_LANGUAGE CXX)
  target_link_libraries(phrod_${_name} PRIVATE phrod_core)
  add_test(NAME ${_name} COMMAND phrod_${_name})
endforeach()
