// Volumes and transfer functions never see the Vulkan layer.
#include "client/gpu/vulkan_device.h"
#include "client/volume/volume.h"
