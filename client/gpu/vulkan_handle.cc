// The destroy functions of vulkan_handle.h that are not plain vkDestroy* calls.
#include "client/gpu/vulkan_handle.h"

namespace cvbar {

void FreeCommandBuffer(CommandPoolRef pool, VkCommandBuffer cmd, const VkAllocationCallbacks*) {
  vkFreeCommandBuffers(pool.device, pool.pool, 1, &cmd);
}

void DestroyDebugMessenger(VkInstance instance, VkDebugUtilsMessengerEXT messenger,
                           const VkAllocationCallbacks* allocator) {
  auto destroy = reinterpret_cast<PFN_vkDestroyDebugUtilsMessengerEXT>(
      vkGetInstanceProcAddr(instance, "vkDestroyDebugUtilsMessengerEXT"));
  if (destroy) destroy(instance, messenger, allocator);
}

}  // namespace cvbar
