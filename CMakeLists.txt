cmake_minimum_required(VERSION 3.25)
project(cvbar VERSION 0.1.0 LANGUAGES CXX)

# Layers: each folder under server/, client/ and calib/ is one layer whose
# libraries link only lower ones; README.md's layer table is generated from
# these declarations (build/layer_graph.tsv, ctest docs/layer_graph), and
# include surfaces (scripts/cmake/CvbarHelpers.cmake, tests/layers) enforce
# it per header. A binary's command line is its cvbar_<name>_app; the
# libraries hold none.

# The install tree and the packages are Debian's (scripts/cmake/CvbarInstall.cmake):
# /usr unless -DCMAKE_INSTALL_PREFIX says otherwise; install with DESTDIR or cpack.
if(CMAKE_INSTALL_PREFIX_INITIALIZED_TO_DEFAULT)
  set(CMAKE_INSTALL_PREFIX /usr CACHE PATH "install prefix" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# Release keeps assertions: invariants stay checked in the shipped binaries.
string(REPLACE "-DNDEBUG" "" CMAKE_CXX_FLAGS_RELEASE "${CMAKE_CXX_FLAGS_RELEASE}")
set(CMAKE_CXX_FLAGS_RELEASE "${CMAKE_CXX_FLAGS_RELEASE} -O2")

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(CVBAR_ASAN "Build with AddressSanitizer" OFF)
option(CVBAR_UBSAN "Build with UndefinedBehaviorSanitizer" OFF)
option(CVBAR_TSAN "Build with ThreadSanitizer" OFF)
option(CVBAR_BUILD_TESTS "Build tests" ON)
option(CVBAR_BUILD_BENCHMARKS "Build benchmarks" ON)
option(CVBAR_FUZZ "Build only the libFuzzer targets (tests/fuzz; clang; see scripts/fuzz)" OFF)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_SOURCE_DIR}/scripts/cmake)
if(CVBAR_FUZZ)
  include(CvbarFuzz)  # a separate, small build: protocol layers + fuzz targets
  return()
endif()
include(CvbarHelpers)
include(SpirV)

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d)
find_package(Boost 1.74 REQUIRED COMPONENTS program_options)
find_package(Protobuf REQUIRED)
find_package(Vulkan REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBV4L2 REQUIRED IMPORTED_TARGET libv4l2)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET liblz4)
find_package(yaml-cpp REQUIRED)
find_package(Ceres 2.1 REQUIRED)
# DICOM (client/volume/dicom_reader.cc): GDCM's imported targets, linked privately.
set(GDCM_SKIP_USE_VTK ON)
find_package(GDCM 3.0 REQUIRED)
find_program(GLSLANG_VALIDATOR glslangValidator REQUIRED)

if(CVBAR_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
endif()
if(CVBAR_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(shaders)
add_subdirectory(client)
add_subdirectory(calib)
add_subdirectory(server/console)  # over calib: the console calibrates live
include(CvbarInstall)  # install rules and the Debian packages
cvbar_write_layer_graph(${CMAKE_BINARY_DIR}/layer_graph.tsv)
if(CVBAR_BUILD_TESTS)
  add_subdirectory(tests)
endif()
