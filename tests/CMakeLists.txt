# tests/ mirrors the source tree. Every <dir>/<name>_test.cc is one gtest
# binary registered with ctest as "<dir>/<name>"; benchmarks (*_bench.cc)
# are Google Benchmark binaries run by scripts/bench, never by ctest.
#
# Test helpers are included as "tests/vision/tracker_scenes.h": the surface of
# cvbar_test_headers shows the tests folder, and a test sees it plus the
# surfaces of the libraries it links, never the whole source root.
add_library(cvbar_test_headers INTERFACE)
cvbar_include_surface(cvbar_test_headers tests SCOPE INTERFACE)
add_library(cvbar_test_main STATIC gtest_main.cc)
target_link_libraries(cvbar_test_main PUBLIC GTest::gtest GTest::gmock cvbar_base
                      cvbar_test_headers)

# cvbar_add_tests_in(DIR LINK_LIBS libs...)
function(cvbar_add_tests_in DIR)
  cmake_parse_arguments(ARG "" "" "LINK_LIBS" ${ARGN})
  file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${DIR}/*_test.cc)
  foreach(src ${tests})
    get_filename_component(name ${src} NAME_WE)
    string(REGEX REPLACE "_test$" "" name ${name})
    cvbar_add_test(${DIR}/${name} SRCS ${src} LINK_LIBS ${ARG_LINK_LIBS})
  endforeach()
  if(CVBAR_BUILD_BENCHMARKS)
    file(GLOB benches CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${DIR}/*_bench.cc)
    foreach(src ${benches})
      get_filename_component(name ${src} NAME_WE)
      add_executable(${name} ${src})
      target_link_libraries(${name} PRIVATE cvbar_warnings cvbar_test_headers benchmark::benchmark
                            ${ARG_LINK_LIBS})
      set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
    endforeach()
  endif()
endfunction()

# Each folder links what its tests include, third-party libraries they call
# directly included (recording_test writes zstd frames with zlib CRCs).
cvbar_add_tests_in(base LINK_LIBS cvbar_base)
cvbar_add_tests_in(vision LINK_LIBS cvbar_vision cvbar_sim opencv_imgproc)
cvbar_add_tests_in(sim LINK_LIBS cvbar_sim opencv_imgproc opencv_calib3d)
cvbar_add_tests_in(sources LINK_LIBS cvbar_sources opencv_imgcodecs opencv_imgproc
                   PkgConfig::ZSTD ZLIB::ZLIB)
cvbar_add_tests_in(proto LINK_LIBS cvbar_proto)
cvbar_add_tests_in(net LINK_LIBS cvbar_net cvbar_poseclient cvbar_proto)
# trackd_cli_test calls TrackdMain: the app target, over cvbar_trackd;
# publish_sink_test subscribes with a PoseClient (tests/net/stream_fixture.h).
cvbar_add_tests_in(trackd LINK_LIBS cvbar_trackd_app cvbar_trackd cvbar_poseclient)
cvbar_add_tests_in(view LINK_LIBS cvbar_view)
# dicom_reader_test writes its series with GDCM's writer.
cvbar_add_tests_in(volume LINK_LIBS cvbar_volume ZLIB::ZLIB gdcmMSFF)
cvbar_add_tests_in(pose LINK_LIBS cvbar_poseclient cvbar_net)
# The Vulkan layer's own tests (owning handles, wrappers) build pipelines from
# the build's shaders.
cvbar_add_tests_in(gpu LINK_LIBS cvbar_gpu)
add_dependencies(test_gpu_vulkan_handle cvbar_shaders)
# The display tests run a real compositor (weston headless, tests/display/
# weston_fixture.h) and present through lavapipe; the screenshots are PNGs.
# The X11 side runs a real Xvfb (tests/display/xvfb_fixture.h) and reads what
# it shows with xcb_get_image (x11_capture.h): a library shared by the display
# and render tests and cvbar-x11-shot, a test tool in build/bin that
# scripts/demo uses and nothing installs.
pkg_check_modules(TEST_XCB REQUIRED IMPORTED_TARGET xcb)
add_library(cvbar_x11_capture STATIC display/x11_capture.cc)
target_link_libraries(cvbar_x11_capture PUBLIC cvbar_base cvbar_test_headers opencv_core
                      PkgConfig::TEST_XCB PRIVATE cvbar_warnings)
target_include_directories(cvbar_x11_capture SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
add_executable(cvbar-x11-shot display/x11_shot_main.cc)
target_link_libraries(cvbar-x11-shot PRIVATE cvbar_warnings cvbar_x11_capture opencv_imgcodecs)
cvbar_add_tests_in(display LINK_LIBS cvbar_display cvbar_gpu cvbar_x11_capture opencv_imgcodecs
                   opencv_core)
add_dependencies(test_display_x11_capture cvbar-x11-shot)
# The renderer tests' image comparator (render/golden.h: frames and golden
# PNGs, OpenCV for the PNGs), built once for all of them.
add_library(cvbar_render_golden STATIC render/golden.cc)
target_link_libraries(cvbar_render_golden PUBLIC GTest::gtest cvbar_render cvbar_test_headers
                      PRIVATE cvbar_warnings opencv_core opencv_imgcodecs)
target_include_directories(cvbar_render_golden SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# Seven renderer tests call ParseRenderAppArgs/RunRenderApp: the app target;
# render/dicom_app writes its DICOM series with GDCM (tests/volume/dicom_files.h).
cvbar_add_tests_in(render LINK_LIBS cvbar_render_app cvbar_poseclient cvbar_net cvbar_render
                   cvbar_render_golden ZLIB::ZLIB gdcmMSFF)
# The renderer, gpu and display tests run under the Khronos validation layer, which
# scripts/setup installs (vulkan-validationlayers): CVBAR_VK_VALIDATION=strict
# fails a binary that saw any validation error (an object left alive when its
# device is destroyed is one), and fails its Vulkan tests when the layer is
# missing (client/gpu/vulkan_instance.h).
option(CVBAR_TEST_VK_VALIDATION "run the renderer and gpu tests under CVBAR_VK_VALIDATION=strict"
       ON)
if(CVBAR_TEST_VK_VALIDATION)
  foreach(dir render gpu display)
    file(GLOB vk_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*_test.cc)
    foreach(src ${vk_tests})
      get_filename_component(name ${src} NAME_WE)
      string(REGEX REPLACE "_test$" "" name ${name})
      set_property(TEST ${dir}/${name} APPEND PROPERTY ENVIRONMENT CVBAR_VK_VALIDATION=strict)
    endforeach()
  endforeach()
endif()
# brick_store_test patches headers (zlib CRCs); brick_bench reads Colin27.
cvbar_add_tests_in(brick LINK_LIBS cvbar_brick cvbar_volume ZLIB::ZLIB)
# dicom_source_test writes its series with GDCM (tests/volume/dicom_files.h).
target_link_libraries(test_brick_dicom_source PRIVATE gdcmMSFF)
# calib_cli_test calls CalibMain: the app target, over cvbar_calib.
cvbar_add_tests_in(calib LINK_LIBS cvbar_calib_app cvbar_calib opencv_calib3d opencv_imgcodecs)
cvbar_add_tests_in(integration LINK_LIBS cvbar_sources cvbar_trackd opencv_imgcodecs
                   opencv_imgproc)
# The console's server, desks and API (tests/console); its browser tests
# are tests/console/browser.
if(TARGET cvbar_console)
  cvbar_add_tests_in(console LINK_LIBS cvbar_console cvbar_sim opencv_imgcodecs opencv_imgproc)
  # cvbar-console-load: WebSocket clients watching every camera, for
  # scripts/bench's console figures (a test tool in build/bin, like cvbar-x11-shot).
  add_executable(cvbar-console-load console/console_load_main.cc)
  target_link_libraries(cvbar-console-load PRIVATE cvbar_warnings cvbar_test_headers Boost::headers
                        Threads::Threads)
  add_subdirectory(console/browser)
endif()
add_subdirectory(layers)
add_subdirectory(install)

# Beyond their folder's libraries: the fan-out benchmark runs a PoseServer and
# PoseClients; the CLI test runs the cvbar-pose binary.
if(TARGET framing_bench)
  target_link_libraries(framing_bench PRIVATE cvbar_net cvbar_poseclient)
endif()
# The late-correction benchmark predicts poses with the renderer's
# ViewerFromFrame and places the default volume with VolumePlacement.
if(TARGET late_correction_bench)
  target_link_libraries(late_correction_bench PRIVATE cvbar_render cvbar_volume)
endif()
# The process fan-out benchmark starts cvbar-trackd (source.kind poses).
if(TARGET fanout_bench)
  add_dependencies(fanout_bench cvbar-trackd)
endif()
add_dependencies(test_pose_pose_cli cvbar-pose)
# The console's daemon tests serve the pages (build/console).
if(TARGET cvbar_console_static)
  add_dependencies(test_trackd_console cvbar_console_static)
  add_dependencies(test_trackd_console_desks cvbar_console_static)
  add_dependencies(test_trackd_console_cameras cvbar_console_static)
endif()
# The brick app test runs cvbar-brick and cvbar-render on crafted stores.
add_dependencies(test_brick_brick_app cvbar-brick cvbar-render)
# The shm sink test stops a running cvbar-render with SIGTERM and SIGINT.
add_dependencies(test_render_shm_sink cvbar-render)
add_dependencies(test_render_frame_lock_app cvbar-trackd cvbar-pose)
add_dependencies(test_calib_camera_calibration cvbar-calib)
add_dependencies(test_calib_stereo_calibration cvbar-calib)
add_dependencies(test_calib_canvas_calibration cvbar-calib)
add_dependencies(test_calib_board_views cvbar-calib)
add_dependencies(test_calib_extrinsics cvbar-calib)
# The calibrated-rig test renders boards (sim) and runs cvbar-calib and cvbar-trackd.
add_dependencies(test_integration_calibrated_rig cvbar-calib cvbar-trackd)
# The end-to-end test runs cvbar-trackd, cvbar-pose and cvbar-render; the
# offline test runs cvbar-trackd and cvbar-calib.
add_dependencies(test_integration_end_to_end cvbar-trackd cvbar-pose cvbar-render)
add_dependencies(test_integration_offline cvbar-calib cvbar-trackd)
# The warp test loads the canvas file of `cvbar-calib canvas --simulate`.
add_dependencies(test_render_warp cvbar-calib)
# The display sink and app tests run cvbar-render under Xvfb and read its
# windows (x11_capture.h; the sink test compares them with the PNG sink's frames).
foreach(t test_render_display_sink test_render_display_app test_render_frame_lock_app)
  target_link_libraries(${t} PRIVATE cvbar_x11_capture opencv_imgcodecs opencv_imgproc)
  add_dependencies(${t} cvbar-render)
endforeach()

# The Python module (client/python) against a real cvbar-trackd, run by
# Debian's /usr/bin/python3 on the protoc-generated build/python/cvbar_proto.
add_test(NAME python/client
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python/client_test.py
                 --trackd $<TARGET_FILE:cvbar-trackd>)
set_tests_properties(python/client PROPERTIES
                     ENVIRONMENT "CVBAR_PROTO_PYTHONPATH=${CMAKE_BINARY_DIR}/python")

# README.md's layer table matches the CMake declarations (build/layer_graph.tsv);
# no folder cycle, no forbidden edge.
add_test(NAME docs/layer_graph
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/docs/layer_graph_test.py
                 --graph ${CMAKE_BINARY_DIR}/layer_graph.tsv --readme ${PROJECT_SOURCE_DIR}/README.md)

# Every relative link of the markdown docs (README.md, the module READMEs,
# scripts/PERFORMANCE.md) points at an existing file and heading.
add_test(NAME docs/links
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/docs/links_test.py
                 --root ${PROJECT_SOURCE_DIR})
