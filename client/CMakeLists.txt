add_subdirectory(pose)
add_subdirectory(render)
add_subdirectory(brick)
add_subdirectory(python)
