#include "client/gpu/vulkan_sampler.h"

#include "client/gpu/vulkan_check.h"

namespace cvbar {

VulkanSamplerBuilder& VulkanSamplerBuilder::Linear(bool linear) {
  linear_ = linear;
  return *this;
}

Result<VulkanSampler> VulkanSamplerBuilder::Build() const {
  VkSamplerCreateInfo info{};
  info.sType = VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO;
  info.magFilter = linear_ ? VK_FILTER_LINEAR : VK_FILTER_NEAREST;
  info.minFilter = info.magFilter;
  info.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST;
  info.addressModeU = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
  info.addressModeV = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
  info.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
  info.maxLod = 0.0f;
  VulkanSampler sampler;
  CVBAR_VK_RETURN_IF_ERROR(vkCreateSampler(device_.handle(), &info, nullptr,
                                           sampler.sampler_.Receive(device_.handle())));
  return sampler;
}

}  // namespace cvbar
