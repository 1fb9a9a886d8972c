# The fuzz build (-DCVBAR_FUZZ=ON, driven by scripts/fuzz): only the layers the
# wire protocol touches (cvbar_base, cvbar_proto, cvbar_net, cvbar_poseclient),
# the brick store reader (cvbar_brick_store) and the libFuzzer targets in
# tests/fuzz. Every object file is instrumented
# for coverage and checked by AddressSanitizer and UBSan
# (-fsanitize=fuzzer-no-link,address,undefined); the fuzz targets alone link
# libFuzzer's main (-fsanitize=fuzzer). UB aborts (no recovery) so that a
# report is a crash that libFuzzer saves.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "CVBAR_FUZZ needs clang (libFuzzer); got ${CMAKE_CXX_COMPILER_ID}: "
                      "configure with CXX=clang++ (scripts/fuzz does)")
endif()
set(CVBAR_FUZZ_SANITIZERS address,undefined)
add_compile_options(-fsanitize=fuzzer-no-link,${CVBAR_FUZZ_SANITIZERS} -fno-omit-frame-pointer
                    -fno-sanitize-recover=undefined -g)
add_link_options(-fsanitize=${CVBAR_FUZZ_SANITIZERS})

include(CvbarHelpers)
find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED COMPONENTS program_options)
find_package(Protobuf REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs)  # the brick reader's PNG codec
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET liblz4)

add_subdirectory(server/base)
add_subdirectory(proto)
add_subdirectory(server/net)
add_subdirectory(client/pose)
add_subdirectory(client/brick)  # cvbar_brick_store only
add_subdirectory(server/console)  # cvbar_console_http only
add_subdirectory(tests/fuzz)
