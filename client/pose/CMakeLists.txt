# PoseClient (Boost.Asio, cvbar.v1 over TCP) and the cvbar-pose CLI. The wire
# protocol stays private: users of cvbar_poseclient see only plain structs.
cvbar_add_library(cvbar_poseclient SRCS pose_client.cc pose_cli.cc
  PUBLIC_LINK_LIBS cvbar_base PRIVATE_LINK_LIBS cvbar_proto)
cvbar_add_executable(cvbar-pose SRCS cvbar_pose_main.cc LINK_LIBS cvbar_poseclient)

# The network tests need both ends of the wire: the server test dials with
# PoseClient and raw framing; the client and CLI tests (and the fan-out
# benchmark) run an in-process PoseServer. tests/CMakeLists.txt links one
# library set per test folder, so the extra pieces are added here once those
# targets exist (deferred to the end of the top-level CMakeLists). The client
# side compiles pose_server.cc itself rather than linking all of cvbar_trackd:
# it needs only the network layer, not the tracking pipeline.
if(CVBAR_BUILD_TESTS)
  function(_cvbar_net_test_links)
    if(TARGET test_trackd_pose_server)
      target_link_libraries(test_trackd_pose_server PRIVATE cvbar_poseclient cvbar_proto)
    endif()
    foreach(t test_client_pose_client test_client_pose_cli framing_bench)
      if(TARGET ${t})
        target_sources(${t} PRIVATE ${CMAKE_SOURCE_DIR}/server/trackd/pose_server.cc)
        target_link_libraries(${t} PRIVATE cvbar_poseclient cvbar_proto)
      endif()
    endforeach()
    if(TARGET test_client_pose_cli)
      add_dependencies(test_client_pose_cli cvbar-pose)  # the test runs the binary
    endif()
  endfunction()
  cmake_language(DEFER DIRECTORY ${CMAKE_SOURCE_DIR} CALL _cvbar_net_test_links)
endif()
