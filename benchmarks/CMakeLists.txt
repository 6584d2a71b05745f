# Benchmark executables: benchmarks/bench_<concept>.cpp. Each prints its figures; none asserts
# a time. `ctest -L benchmark-smoke` runs each once with --smoke to check that it still runs.
file(GLOB PHROD_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(_source ${PHROD_BENCH_SOURCES})
  get_filename_component(_name ${_source} NAME_WE)
  add_executable(${_name} ${_source})
  target_link_libraries(${_name} PRIVATE phrod_core)
  if(PHROD_BUILD_TESTS)
    add_test(NAME ${_name}_smoke COMMAND ${_name} --smoke)
    set_tests_properties(${_name}_smoke PROPERTIES LABELS benchmark-smoke)
  endif()
endforeach()
