# The client layers, lowest first (each folder one layer; the graph, generated
# from these declarations, is in client/README.md):
#   view    off-axis stereo geometry (frusta, viewports)        base
#   volume  volume files, transfer functions, placement, grids  base
#   gpu     Vulkan instance, device, buffers, images, pipelines base + Vulkan
#   brick   brick store, cache, scheduler (no Vulkan)           volume, view
#   display windows, displays and swapchains (X11, Wayland, direct) gpu
#   pose    pose service client and cvbar-pose                  base
#   render  stages, sources, renderer, sinks and cvbar-render   all above
add_subdirectory(view)
add_subdirectory(volume)
add_subdirectory(gpu)
add_subdirectory(brick)
add_subdirectory(display)
add_subdirectory(pose)
add_subdirectory(render)
add_subdirectory(python)
