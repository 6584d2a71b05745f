# ctest embedded_link_check: fails when phrod_embedded needs SUNDIALS.
#
#   cmake -DLINK_FILE=<phrod_embedded_link.txt> -DCLOSURE_FILE=<phrod_embedded_link_closure.txt>
#         -DEXECUTABLE=<C program linked from phrod_embedded only>
#         [-DREADELF=readelf] [-DNM=nm] -P check_embedded_link.cmake
#
# Three views, because each alone can miss a case: the link line as CMake records it (a SUNDIALS
# target or a libsundials path, direct or through another target); the C program's dynamic
# section (a shared libsundials it would load); its symbol table (SUNDIALS code pulled in from a
# static archive or called through an undefined symbol).
cmake_minimum_required(VERSION 3.18)

set(problems "")
foreach(link_file IN ITEMS "${LINK_FILE}" "${CLOSURE_FILE}")
  if(NOT EXISTS "${link_file}")
    message(FATAL_ERROR "embedded_link_check: ${link_file} is missing (re-run cmake)")
  endif()
  file(STRINGS "${link_file}" lines)
  foreach(line IN LISTS lines)
    string(TOLOWER "${line}" lower)
    if(lower MATCHES "sundials")
      string(APPEND problems "  ${link_file}: ${line}\n")
    endif()
  endforeach()
endforeach()

if(NOT EXISTS "${EXECUTABLE}")
  message(FATAL_ERROR "embedded_link_check: the C program ${EXECUTABLE} is not built")
endif()
if(READELF)
  execute_process(COMMAND "${READELF}" -d "${EXECUTABLE}" OUTPUT_VARIABLE dynamic
                  RESULT_VARIABLE status)
  if(NOT status EQUAL 0)
    message(FATAL_ERROR "embedded_link_check: ${READELF} -d ${EXECUTABLE} failed (${status})")
  endif()
  string(REGEX MATCHALL "Shared library: \\[libsundials[A-Za-z0-9_.+-]*\\]" needed "${dynamic}")
  foreach(library IN LISTS needed)
    string(REPLACE "Shared library: " "" library "${library}")
    string(APPEND problems "  ${EXECUTABLE} needs ${library}\n")
  endforeach()
endif()
if(NM)
  execute_process(COMMAND "${NM}" "${EXECUTABLE}" OUTPUT_VARIABLE symbols ERROR_VARIABLE nm_error
                  RESULT_VARIABLE status)
  if(NOT status EQUAL 0)
    message(FATAL_ERROR "embedded_link_check: ${NM} ${EXECUTABLE} failed (${status}): ${nm_error}")
  endif()
  # CVODE, IDA, the SUNDIALS core and linear solvers, N_Vector: CVodeCreate, IDASolve,
  # SUNContext_Create, SUNLinSol_KLU, N_VNew_Serial, ...
  string(REGEX MATCHALL "[ \t][A-Za-z] (CVode|IDA[A-Z]|SUN[A-Z]|N_V)[A-Za-z0-9_]*" found
         "${symbols}")
  foreach(symbol IN LISTS found)
    string(STRIP "${symbol}" symbol)
    string(APPEND problems "  ${EXECUTABLE} has the symbol ${symbol}\n")
  endforeach()
endif()

if(problems)
  message(FATAL_ERROR "embedded_link_check: phrod_embedded must not need SUNDIALS, but\n"
                      "${problems}")
endif()
message(STATUS "embedded_link_check: no SUNDIALS on phrod_embedded's link line, "
               "in ${EXECUTABLE}'s dynamic section (readelf: '${READELF}') or its symbols "
               "(nm: '${NM}')")
