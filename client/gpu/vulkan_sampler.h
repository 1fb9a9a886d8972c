// VulkanSampler: an immutable VkSampler.
//
// The volume is sampled with linear filtering (hardware trilinear on a 3D
// image) and clamp-to-edge addressing in normalised coordinates; the ray
// marcher never samples outside [0,1]^3 except within half a voxel, where
// clamping repeats the border voxel.
//
//   Result<VulkanSampler> s = VulkanSamplerBuilder(device).Linear(true).Build();
#pragma once

#include <vulkan/vulkan.h>

#include "client/gpu/vulkan_device.h"
#include "client/gpu/vulkan_handle.h"
#include "server/base/status.h"

namespace cvbar {

// Move-only (VkOwned).
class VulkanSampler {
 public:
  VkSampler handle() const { return sampler_.get(); }

 private:
  friend class VulkanSamplerBuilder;
  VkOwned<VkSampler, vkDestroySampler> sampler_;
};

class VulkanSamplerBuilder {
 public:
  explicit VulkanSamplerBuilder(const VulkanDevice& device) : device_(device) {}
  // Default true (linear); false gives nearest.
  VulkanSamplerBuilder& Linear(bool linear);
  Result<VulkanSampler> Build() const;

 private:
  const VulkanDevice& device_;
  bool linear_ = true;
};

}  // namespace cvbar
