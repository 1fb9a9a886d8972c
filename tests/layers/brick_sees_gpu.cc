// The brick store, cache and scheduler never see the Vulkan layer: the GPU
// side of the pool is the renderer's (client/render/paged_volume_source.h).
#include "client/brick/brick_scheduler.h"
#include "client/gpu/vulkan_device.h"
