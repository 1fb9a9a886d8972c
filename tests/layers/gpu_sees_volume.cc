// The Vulkan layer knows nothing of volumes.
#include "client/gpu/vulkan_device.h"
#include "client/volume/volume.h"
