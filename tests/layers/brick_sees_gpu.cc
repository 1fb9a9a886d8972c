// The brick store, cache and scheduler never see the Vulkan layer: the GPU
// side of the pool is the renderer's (client/render/brick_pool.h); its bookkeeping
// (client/brick/brick_page_table.h) is Vulkan-free.
#include "client/brick/brick_scheduler.h"
#include "client/gpu/vulkan_device.h"
