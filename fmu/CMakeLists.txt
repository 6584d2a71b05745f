# phrod's FMUs (FMI 2.0 Co-Simulation, issue 19), each NAME.fmu in the build directory (its
# sources in fmu/DIR), a zip of
#   modelDescription.xml               written by phrod_fmu_NAME_description from the table
#                                      fmu/DIR/variables.hpp (fmu/common/model_description.cpp)
#   binaries/<platform>/NAME.so        the FMI functions (fmu/DIR/NAME_fmu.cpp, fmu/common/
#                                      fmi2_instance.cpp) over the library it links
#   sources/                           the sources it builds from (a source FMU; Eigen, the FMI 2.0
#                                      headers and, for the plant, SUNDIALS come from the importer)
#   phrod_controller  the embedded controller: phrod_embedded (Eigen only, no SUNDIALS)
#   phrod_plant       the fibre on the tube: phrod_core (SUNDIALS' shared libraries at run time);
#                     not in PHROD_EMBEDDED_ONLY
# The FMI 2.0 headers are the importer's, found through PHROD_FMI_INCLUDE_DIR (top CMakeLists).
if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
  set(_fmu_os linux)
elseif(CMAKE_SYSTEM_NAME STREQUAL "Darwin")
  set(_fmu_os darwin)
elseif(WIN32)
  set(_fmu_os win)
else()
  message(FATAL_ERROR "PHROD_BUILD_FMU: no FMI 2.0 platform name for ${CMAKE_SYSTEM_NAME}")
endif()
if(CMAKE_SIZEOF_VOID_P EQUAL 8)
  set(PHROD_FMU_PLATFORM ${_fmu_os}64)
else()
  set(PHROD_FMU_PLATFORM ${_fmu_os}32)
endif()
# FMI 3.0's platform tuple (<arch>-<os>): x86_64-linux and aarch64-linux named here.
if(CMAKE_SYSTEM_NAME STREQUAL "Linux" AND CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64)$")
  set(PHROD_FMU3_PLATFORM x86_64-linux)
elseif(CMAKE_SYSTEM_NAME STREQUAL "Linux" AND CMAKE_SYSTEM_PROCESSOR MATCHES "^(aarch64|arm64)$")
  set(PHROD_FMU3_PLATFORM aarch64-linux)
else()
  set(PHROD_FMU3_PLATFORM "")
endif()

set(_fmu_common ${CMAKE_CURRENT_SOURCE_DIR}/common)
set(_fmu_common_files fmu/common/fmi2_instance.cpp fmu/common/fmi2_instance.hpp
  fmu/common/variable_table.hpp)
set(PHROD_FMU_FILES)

# The FMU binaries' link options: no phrod or dependency symbol exported, and every symbol
# resolved inside the FMU, except in a Clang sanitizer build: Clang links its sanitizer runtimes
# into executables only, so a sanitized FMU takes them from its host.
set(PHROD_FMU_LINK_OPTIONS)
if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
  list(APPEND PHROD_FMU_LINK_OPTIONS -Wl,--exclude-libs,ALL)
  if(NOT (CMAKE_CXX_COMPILER_ID MATCHES "Clang" AND CMAKE_CXX_FLAGS MATCHES "-fsanitize"))
    list(APPEND PHROD_FMU_LINK_OPTIONS -Wl,--no-undefined)
  endif()
endif()

# phrod_add_fmu(NAME DIR LIBRARY LAYERS...): the FMU NAME.fmu from fmu/DIR/NAME_fmu.cpp (its
# table fmu/DIR/variables.hpp, its writer fmu/DIR/model_description.cpp) linked with LIBRARY,
# its source FMU holding the .cpp and .hpp/.h files of the cpp/ and include/phrod/ LAYERS.
# Targets NAME_fmu (the binary) and phrod_fmu_NAME_description (the XML writer).
function(phrod_add_fmu name dir library)
  set(_src ${CMAKE_CURRENT_SOURCE_DIR}/${dir})
  set(_stage ${CMAKE_CURRENT_BINARY_DIR}/${name})
  # The shared library: exactly the fmi2* functions exported (the library's symbols stay
  # inside, so a host that also loads phrod._core never binds one to the other's copy).
  add_library(${name}_fmu SHARED ${_src}/${name}_fmu.cpp ${_fmu_common}/fmi2_instance.cpp)
  target_include_directories(${name}_fmu PRIVATE ${PHROD_FMI_INCLUDE_DIR} ${_src} ${_fmu_common})
  target_link_libraries(${name}_fmu PRIVATE ${library})
  set_target_properties(${name}_fmu PROPERTIES
    OUTPUT_NAME ${name} PREFIX ""
    CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON
    LIBRARY_OUTPUT_DIRECTORY ${_stage}/binaries/${PHROD_FMU_PLATFORM}
    RUNTIME_OUTPUT_DIRECTORY ${_stage}/binaries/${PHROD_FMU_PLATFORM})
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${name}_fmu PRIVATE -Wall -Wextra -Wpedantic)
  endif()
  target_link_options(${name}_fmu PRIVATE ${PHROD_FMU_LINK_OPTIONS})

  # The source FMU's files, under sources/ as in the repository; the .cpp ones are listed in
  # the model description's <SourceFiles>.
  set(_cpp_globs)
  set(_header_globs)
  foreach(_layer ${ARGN})
    list(APPEND _cpp_globs ${PROJECT_SOURCE_DIR}/cpp/${_layer}/*.cpp)
    list(APPEND _header_globs ${PROJECT_SOURCE_DIR}/cpp/${_layer}/*.hpp
      ${PROJECT_SOURCE_DIR}/include/phrod/${_layer}/*.h
      ${PROJECT_SOURCE_DIR}/include/phrod/${_layer}/*.hpp)
  endforeach()
  file(GLOB _cpp RELATIVE ${PROJECT_SOURCE_DIR} CONFIGURE_DEPENDS ${_cpp_globs})
  file(GLOB _headers RELATIVE ${PROJECT_SOURCE_DIR} CONFIGURE_DEPENDS ${_header_globs})
  set(_compiled fmu/${dir}/${name}_fmu.cpp fmu/common/fmi2_instance.cpp ${_cpp})
  set(_sources ${_compiled} fmu/${dir}/variables.hpp fmu/${dir}/SOURCES.md
    fmu/common/fmi2_instance.hpp fmu/common/variable_table.hpp ${_headers})
  set(_staged_sources)
  foreach(_file ${_sources})
    set(_staged ${_stage}/sources/${_file})
    add_custom_command(OUTPUT ${_staged}
      COMMAND ${CMAKE_COMMAND} -E copy ${PROJECT_SOURCE_DIR}/${_file} ${_staged}
      DEPENDS ${PROJECT_SOURCE_DIR}/${_file} VERBATIM)
    list(APPEND _staged_sources ${_staged})
  endforeach()

  set(_writer phrod_fmu_${name}_description)
  add_executable(${_writer} ${_src}/model_description.cpp ${_fmu_common}/model_description.cpp)
  target_include_directories(${_writer} PRIVATE ${_src} ${_fmu_common})
  target_compile_definitions(${_writer} PRIVATE PHROD_VERSION="${PROJECT_VERSION}")
  add_custom_command(OUTPUT ${_stage}/modelDescription.xml
    COMMAND ${_writer} ${_stage}/modelDescription.xml ${_compiled}
    DEPENDS ${_writer} VERBATIM)

  set(_fmu ${CMAKE_BINARY_DIR}/${name}.fmu)
  add_custom_command(OUTPUT ${_fmu}
    COMMAND ${CMAKE_COMMAND} -E tar cf ${_fmu} --format=zip modelDescription.xml binaries sources
    WORKING_DIRECTORY ${_stage}
    DEPENDS ${name}_fmu ${_stage}/modelDescription.xml ${_staged_sources}
    COMMENT "Zipping ${name}.fmu" VERBATIM)
  set(PHROD_FMU_FILES ${PHROD_FMU_FILES} ${_fmu} PARENT_SCOPE)
endfunction()

# The FMI 3.0 variant of the controller (phrod_controller_fmi3.fmu, binary only): the same
# model hooks and table behind fmu/common/fmi3_instance.cpp; its modelDescription.xml from the
# same writer (--fmi3). Built when the importer's FMI 3.0 headers are beside the FMI 2.0 ones.
function(phrod_add_fmu3 name dir library)
  set(_src ${CMAKE_CURRENT_SOURCE_DIR}/${dir})
  set(_stage ${CMAKE_CURRENT_BINARY_DIR}/${name}_fmi3)
  add_library(${name}_fmu3 SHARED ${_src}/${name}_fmu.cpp ${_fmu_common}/fmi2_instance.cpp
    ${_fmu_common}/fmi3_instance.cpp)
  target_include_directories(${name}_fmu3 PRIVATE ${PHROD_FMI_INCLUDE_DIR} ${_src} ${_fmu_common})
  target_compile_definitions(${name}_fmu3 PRIVATE PHROD_FMU_FMI3=1)
  target_link_libraries(${name}_fmu3 PRIVATE ${library})
  set_target_properties(${name}_fmu3 PROPERTIES
    OUTPUT_NAME ${name} PREFIX ""
    CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON
    LIBRARY_OUTPUT_DIRECTORY ${_stage}/binaries/${PHROD_FMU3_PLATFORM}
    RUNTIME_OUTPUT_DIRECTORY ${_stage}/binaries/${PHROD_FMU3_PLATFORM})
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${name}_fmu3 PRIVATE -Wall -Wextra -Wpedantic)
  endif()
  target_link_options(${name}_fmu3 PRIVATE ${PHROD_FMU_LINK_OPTIONS})
  add_custom_command(OUTPUT ${_stage}/modelDescription.xml
    COMMAND phrod_fmu_${name}_description --fmi3 ${_stage}/modelDescription.xml
    DEPENDS phrod_fmu_${name}_description VERBATIM)
  set(_fmu ${CMAKE_BINARY_DIR}/${name}_fmi3.fmu)
  add_custom_command(OUTPUT ${_fmu}
    COMMAND ${CMAKE_COMMAND} -E tar cf ${_fmu} --format=zip modelDescription.xml binaries
    WORKING_DIRECTORY ${_stage}
    DEPENDS ${name}_fmu3 ${_stage}/modelDescription.xml
    COMMENT "Zipping ${name}_fmi3.fmu" VERBATIM)
  set(PHROD_FMU_FILES ${PHROD_FMU_FILES} ${_fmu} PARENT_SCOPE)
endfunction()

phrod_add_fmu(phrod_controller controller phrod_embedded control core)
if(EXISTS ${PHROD_FMI_INCLUDE_DIR}/fmi3Functions.h AND PHROD_FMU3_PLATFORM)
  phrod_add_fmu3(phrod_controller controller phrod_embedded)
  message(STATUS "phrod: the controller FMU's FMI 3.0 variant (phrod_controller_fmi3.fmu)")
else()
  message(STATUS "phrod: no FMI 3.0 controller FMU (no fmi3Functions.h in the FMI headers' "
                 "folder, or no FMI 3.0 platform name for this system)")
endif()
if(TARGET phrod_core)
  phrod_add_fmu(phrod_plant plant phrod_core core control rod integrators actuator loop rig)
endif()
add_custom_target(phrod_fmus ALL DEPENDS ${PHROD_FMU_FILES})
# The Python package carries them (phrod.fmu.find_fmu, `phrod fmu build`).
if(SKBUILD)
  install(FILES ${PHROD_FMU_FILES} DESTINATION phrod/fmus)
endif()

# A C host with no Python: loads the binary with dlopen and drives it (tests/cpp/fmu_host.c).
if(PHROD_BUILD_TESTS AND CMAKE_SYSTEM_NAME STREQUAL "Linux")
  add_executable(phrod_fmu_host ${PROJECT_SOURCE_DIR}/tests/cpp/fmu_host.c)
  target_include_directories(phrod_fmu_host PRIVATE ${PHROD_FMI_INCLUDE_DIR})
  target_link_libraries(phrod_fmu_host PRIVATE phrod_embedded ${CMAKE_DL_LIBS} m)
  set_target_properties(phrod_fmu_host PROPERTIES LINKER_LANGUAGE CXX)
  add_dependencies(phrod_fmu_host phrod_fmus)
  add_test(NAME fmu_controller_host
    COMMAND phrod_fmu_host $<TARGET_FILE:phrod_controller_fmu>
      ${CMAKE_CURRENT_BINARY_DIR}/phrod_controller/modelDescription.xml)
endif()
