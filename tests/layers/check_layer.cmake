# cmake -DBUILD_DIR=dir -DTARGET=t [-DDENIED=header] -P check_layer.cmake
# Builds TARGET in BUILD_DIR. Without DENIED it must build. With DENIED it must
# fail, and for that reason only: the compiler says DENIED was not found.
execute_process(COMMAND ${CMAKE_COMMAND} --build ${BUILD_DIR} --target ${TARGET}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
if(NOT DENIED)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${out}\nlayers: ${TARGET} should build (its includes are allowed), "
                        "but the build failed (${rc})")
  endif()
  message(STATUS "layers: ${TARGET} builds")
  return()
endif()
if(rc EQUAL 0)
  message(FATAL_ERROR "layers: ${TARGET} built, but it includes ${DENIED}, "
                      "which its links must not make visible")
endif()
# GCC: "fatal error: x.h: No such file or directory"; Clang: "'x.h' file not found".
string(FIND "${out}" "${DENIED}: No such file or directory" gcc_pos)
string(FIND "${out}" "'${DENIED}' file not found" clang_pos)
if(gcc_pos EQUAL -1 AND clang_pos EQUAL -1)
  message(FATAL_ERROR "${out}\nlayers: ${TARGET} failed to build, but not because "
                      "${DENIED} is missing (see the output above)")
endif()
message(STATUS "layers: ${TARGET} fails as it should: ${DENIED} is not visible")
