# Proof that include surfaces enforce the layer graph (see
# scripts/cmake/CvbarHelpers.cmake). Each case is one tiny source compiled, on demand,
# with exactly the include folders of a real target's own sources
# ($<TARGET_PROPERTY:AS,INCLUDE_DIRECTORIES>: its surface and those of
# everything it links). ctest "layers/<case>" runs `cmake --build` on it: a
# DENIED case passes only if the build fails because DENIED is not found; a
# control case (no DENIED) must build, which also proves the denied headers
# exist under those spellings.

# cvbar_layer_case(NAME AS target [DENIED header])
function(cvbar_layer_case NAME)
  cmake_parse_arguments(ARG "" "AS;DENIED" "" ${ARGN})
  set(target layers_${NAME})
  add_library(${target} OBJECT EXCLUDE_FROM_ALL ${NAME}.cc)
  target_include_directories(${target} PRIVATE
                             $<TARGET_PROPERTY:${ARG_AS},INCLUDE_DIRECTORIES>)
  target_compile_options(${target} PRIVATE -w)  # only the include errors matter
  add_dependencies(${target} ${ARG_AS})  # generated headers (cvbar.pb.h) first
  add_test(NAME layers/${NAME}
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DTARGET=${target}
                   -DDENIED=${ARG_DENIED} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layer.cmake)
  # One build tool at a time in the build tree.
  set_tests_properties(layers/${NAME} PROPERTIES RESOURCE_LOCK cvbar_build_tree TIMEOUT 300
                       LABELS layers)
endfunction()

# Lower layers must not see upper ones.
cvbar_layer_case(base_sees_vision AS cvbar_base DENIED server/vision/tracker.h)
cvbar_layer_case(vision_sees_trackd AS cvbar_vision DENIED server/trackd/daemon.h)
cvbar_layer_case(sim_sees_sources AS cvbar_sim DENIED server/sources/frame_source.h)
# The client layers: view, volume and gpu side by side, brick above the first
# two, render above all (client/CMakeLists.txt).
cvbar_layer_case(volume_sees_gpu AS cvbar_volume DENIED client/gpu/vulkan_device.h)
cvbar_layer_case(gpu_sees_volume AS cvbar_gpu DENIED client/volume/volume.h)
cvbar_layer_case(brick_sees_gpu AS cvbar_brick DENIED client/gpu/vulkan_device.h)
cvbar_layer_case(brick_sees_render AS cvbar_brick DENIED client/render/volume_source.h)
cvbar_layer_case(calib_sees_trackd AS cvbar_calib DENIED server/trackd/daemon.h)
# The wire protocol stays inside the network layers, even through their users.
cvbar_layer_case(render_sees_protobuf AS cvbar_render DENIED proto/cvbar.pb.h)
# The renderer links the canvas file library, not the calibration.
cvbar_layer_case(render_sees_calib AS cvbar_render DENIED calib/canvas_calibration.h)
cvbar_layer_case(trackd_sees_framing AS cvbar_trackd DENIED proto/framing.h)
# A client never sees the server; a library never sees the test helpers.
cvbar_layer_case(poseclient_sees_net AS cvbar_poseclient DENIED server/net/pose_server.h)
# A library's internal header stays off its include surface.
cvbar_layer_case(pose_app_sees_client_impl AS cvbar_pose_app DENIED client/pose/pose_client_impl.h)
cvbar_layer_case(sources_sees_tests AS cvbar_sources DENIED tests/vision/tracker_scenes.h)
# A library holds no command line: each binary's options and exit codes are
# its app target (cvbar_<name>_app), which links the libraries, never the
# reverse; linking the renderer does not drag in the pose client's CLI.
cvbar_layer_case(brick_sees_app AS cvbar_brick DENIED client/brick/brick_app.h)
cvbar_layer_case(poseclient_sees_cli AS cvbar_poseclient DENIED client/pose/pose_cli.h)
cvbar_layer_case(render_sees_pose_cli AS cvbar_render DENIED client/pose/pose_cli.h)
cvbar_layer_case(calib_sees_cli AS cvbar_calib DENIED calib/calib_cli.h)
cvbar_layer_case(trackd_sees_cli AS cvbar_trackd DENIED server/trackd/trackd_cli.h)
cvbar_layer_case(render_sees_app AS cvbar_render DENIED client/render/render_app.h)
# Controls: the same headers where the links allow them.
cvbar_layer_case(trackd_allowed AS cvbar_trackd)
cvbar_layer_case(net_allowed AS cvbar_net)
cvbar_layer_case(tests_allowed AS test_vision_tracker)
cvbar_layer_case(brick_app_allowed AS cvbar_brick_app)
cvbar_layer_case(pose_app_allowed AS cvbar_pose_app)
cvbar_layer_case(calib_app_allowed AS cvbar_calib_app)
cvbar_layer_case(trackd_app_allowed AS cvbar_trackd_app)
cvbar_layer_case(render_app_allowed AS cvbar_render_app)
cvbar_layer_case(render_allowed AS cvbar_render)
