# cvbar_display: windows and displays a swapchain presents to -- X11 (xcb,
# RandR for named outputs, the Present extension for completion times),
# Wayland, and VK_KHR_display without a window system -- and the swapchain
# itself. Knows nothing of volumes or stages; the renderer writes into the
# swapchain images it hands out.
cvbar_add_library(cvbar_display
  SRCS display_window.cc
  PUBLIC_LINK_LIBS cvbar_base cvbar_gpu)
