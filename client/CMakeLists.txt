add_subdirectory(pose)
add_subdirectory(render)
