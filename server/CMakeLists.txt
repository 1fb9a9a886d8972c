add_subdirectory(base)
add_subdirectory(vision)
add_subdirectory(sources)
add_subdirectory(trackd)
