# Helpers so that every cvbar target is declared the same way.

add_library(cvbar_warnings INTERFACE)
target_compile_options(cvbar_warnings INTERFACE -Wall -Wextra -Wno-unused-parameter)

set(_cvbar_sanitizers "")
if(CVBAR_ASAN)
  list(APPEND _cvbar_sanitizers address)
endif()
if(CVBAR_UBSAN)
  list(APPEND _cvbar_sanitizers undefined)
endif()
if(CVBAR_TSAN)
  list(APPEND _cvbar_sanitizers thread)
endif()
if(_cvbar_sanitizers)
  list(JOIN _cvbar_sanitizers "," _cvbar_san)
  add_compile_options(-fsanitize=${_cvbar_san} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${_cvbar_san})
endif()

# Include surfaces: what a target may #include.
#
# Headers are always spelled from the source root ("server/vision/tracker.h"),
# but no target gets the source root as an include folder. Each library owns
# one folder, ${CVBAR_INCLUDE_ROOT}/<target>, holding a symlink named after its
# module path (include/cvbar_vision/server/vision -> <source>/server/vision);
# that folder is its only PUBLIC include directory. A compile line therefore
# lists the surfaces of the target and of what it links PUBLICLY, transitively:
# a PRIVATE link (cvbar_net -> cvbar_proto) reaches the linker, not consumers.
# Including a module the target does not link fails to build with
# "server/trackd/daemon.h: No such file or directory"; tests/layers proves it.
# The links are made at configure time. A surface of the whole folder shows a
# module's new headers at once; one with FILES (a library whose app target
# lives in the same folder, so that the library cannot see the app's header:
# cvbar_render vs render_app.h) shows only the headers it lists.
set(CVBAR_INCLUDE_ROOT ${CMAKE_BINARY_DIR}/include)

# Makes LINK a symlink to ORIGIN, replacing whatever a previous configure left.
function(_cvbar_symlink ORIGIN LINK)
  if(IS_DIRECTORY ${LINK} AND NOT IS_SYMLINK ${LINK})
    file(REMOVE_RECURSE ${LINK})
  endif()
  file(CREATE_LINK ${ORIGIN} ${LINK} RESULT result SYMBOLIC)
  if(NOT result EQUAL 0)
    message(FATAL_ERROR "include surface: cannot link ${LINK} -> ${ORIGIN}: ${result}")
  endif()
endfunction()

# cvbar_include_surface(TARGET MODULE [SCOPE PUBLIC|INTERFACE] [FILES a.h b.h])
# Gives TARGET the surface ${CVBAR_INCLUDE_ROOT}/TARGET showing the module
# folder MODULE (relative to the source root). With FILES, only those headers
# are linked one by one into a real folder, so that generated headers can sit
# beside them (cvbar_proto: cvbar.pb.h next to framing.h).
function(cvbar_include_surface TARGET MODULE)
  cmake_parse_arguments(ARG "" "SCOPE" "FILES" ${ARGN})
  if(NOT ARG_SCOPE)
    set(ARG_SCOPE PUBLIC)
  endif()
  set(surface ${CVBAR_INCLUDE_ROOT}/${TARGET})
  set(origin ${CMAKE_SOURCE_DIR}/${MODULE})
  if(NOT IS_DIRECTORY ${origin})
    message(FATAL_ERROR "include surface of ${TARGET}: no module folder ${origin}")
  endif()
  if(ARG_FILES)
    if(IS_SYMLINK ${surface}/${MODULE})
      file(REMOVE ${surface}/${MODULE})
    endif()
    file(MAKE_DIRECTORY ${surface}/${MODULE})
    foreach(header ${ARG_FILES})
      if(NOT EXISTS ${origin}/${header})
        message(FATAL_ERROR "include surface of ${TARGET}: no header ${origin}/${header}")
      endif()
      _cvbar_symlink(${origin}/${header} ${surface}/${MODULE}/${header})
    endforeach()
  else()
    get_filename_component(parent ${surface}/${MODULE} DIRECTORY)
    file(MAKE_DIRECTORY ${parent})
    _cvbar_symlink(${origin} ${surface}/${MODULE})
  endif()
  target_include_directories(${TARGET} ${ARG_SCOPE} ${surface})
endfunction()

# cvbar_add_library(NAME SRCS a.cc b.cc [HEADERS_DIR dir] [HEADERS a.h ...]
#                   PUBLIC_LINK_LIBS x PRIVATE_LINK_LIBS y)
# HEADERS_DIR is the module folder relative to the source root (default: the
# calling CMakeLists.txt's folder); HEADERS as in cvbar_include_surface FILES.
function(cvbar_add_library NAME)
  cmake_parse_arguments(ARG "" "HEADERS_DIR" "SRCS;HEADERS;PUBLIC_LINK_LIBS;PRIVATE_LINK_LIBS"
                        ${ARGN})
  if(NOT ARG_HEADERS_DIR)
    file(RELATIVE_PATH ARG_HEADERS_DIR ${CMAKE_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
  endif()
  add_library(${NAME} STATIC ${ARG_SRCS})
  set_property(GLOBAL APPEND PROPERTY CVBAR_LAYER_TARGETS ${NAME})
  cvbar_include_surface(${NAME} ${ARG_HEADERS_DIR} FILES ${ARG_HEADERS})
  target_link_libraries(${NAME} PUBLIC ${ARG_PUBLIC_LINK_LIBS}
                        PRIVATE cvbar_warnings ${ARG_PRIVATE_LINK_LIBS})
endfunction()

# cvbar_add_executable(NAME SRCS main.cc LINK_LIBS lib)
# An executable has no surface of its own: it sees only what it links.
function(cvbar_add_executable NAME)
  cmake_parse_arguments(ARG "" "" "SRCS;LINK_LIBS" ${ARGN})
  add_executable(${NAME} ${ARG_SRCS})
  set_property(GLOBAL APPEND PROPERTY CVBAR_LAYER_TARGETS ${NAME})
  target_link_libraries(${NAME} PRIVATE cvbar_warnings ${ARG_LINK_LIBS})
endfunction()

# cvbar_write_layer_graph(FILE): after every target is declared, writes one
# line per library and program made by the two functions above:
#   target <TAB> library|program <TAB> folder <TAB> public links <TAB> private links
# (links comma-separated, cvbar_warnings and a module's own private include
# surfaces left out: non-imported INTERFACE targets such as
# cvbar_poseclient_impl, headers of the same folder, not layers).
# tests/docs/layer_graph_test.py
# renders README.md's layer table from it and checks the forbidden edges and
# that no folder links a folder that links it back.
function(cvbar_write_layer_graph FILE)
  get_property(targets GLOBAL PROPERTY CVBAR_LAYER_TARGETS)
  set(text "")
  foreach(t ${targets})
    get_target_property(type ${t} TYPE)
    get_target_property(dir ${t} SOURCE_DIR)
    file(RELATIVE_PATH folder ${CMAKE_SOURCE_DIR} ${dir})
    get_target_property(all ${t} LINK_LIBRARIES)
    set(public "")
    if(NOT type STREQUAL "EXECUTABLE")
      get_target_property(iface ${t} INTERFACE_LINK_LIBRARIES)
      foreach(l ${iface})
        if(NOT l MATCHES "^\\$<")
          list(APPEND public ${l})
        endif()
      endforeach()
    endif()
    set(private "")
    foreach(l ${all})
      if(l STREQUAL "cvbar_warnings" OR l IN_LIST public)
        continue()
      endif()
      if(TARGET ${l})
        get_target_property(l_type ${l} TYPE)
        get_target_property(l_imported ${l} IMPORTED)
        if(l_type STREQUAL "INTERFACE_LIBRARY" AND NOT l_imported)
          continue()
        endif()
      endif()
      list(APPEND private ${l})
    endforeach()
    if(type STREQUAL "EXECUTABLE")
      set(kind program)
    else()
      set(kind library)
    endif()
    list(JOIN public "," public)
    list(JOIN private "," private)
    string(APPEND text "${t}\t${kind}\t${folder}\t${public}\t${private}\n")
  endforeach()
  file(WRITE ${FILE} "${text}")
endfunction()

# cvbar_add_test(module/name SRCS x_test.cc LINK_LIBS lib [LABELS l])
# Registers a gtest binary with ctest under the name "module/name".
function(cvbar_add_test NAME)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SRCS;LINK_LIBS;LABELS" ${ARGN})
  string(REPLACE "/" "_" target "test_${NAME}")
  add_executable(${target} ${ARG_SRCS})
  target_link_libraries(${target} PRIVATE cvbar_warnings cvbar_test_main ${ARG_LINK_LIBS})
  set_target_properties(${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  add_test(NAME ${NAME} COMMAND ${target})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  set_tests_properties(${NAME} PROPERTIES TIMEOUT ${ARG_TIMEOUT}
                       ENVIRONMENT "CVBAR_BIN_DIR=${CMAKE_BINARY_DIR}/bin;CVBAR_SOURCE_DIR=${CMAKE_SOURCE_DIR}")
  if(ARG_LABELS)
    set_tests_properties(${NAME} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
endfunction()
