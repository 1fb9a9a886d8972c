#include "client/gpu/vulkan_sampler.h"

#include "client/gpu/vulkan_check.h"

namespace cvbar {

VulkanSampler::~VulkanSampler() {
  if (sampler_ != VK_NULL_HANDLE) vkDestroySampler(device_, sampler_, nullptr);
}

VulkanSampler::VulkanSampler(VulkanSampler&& other) noexcept { *this = std::move(other); }

VulkanSampler& VulkanSampler::operator=(VulkanSampler&& other) noexcept {
  if (this != &other) {
    if (sampler_ != VK_NULL_HANDLE) vkDestroySampler(device_, sampler_, nullptr);
    device_ = other.device_;
    sampler_ = other.sampler_;
    other.sampler_ = VK_NULL_HANDLE;
  }
  return *this;
}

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
  sampler.device_ = device_.handle();
  CVBAR_VK_RETURN_IF_ERROR(vkCreateSampler(device_.handle(), &info, nullptr, &sampler.sampler_));
  return sampler;
}

}  // namespace cvbar
