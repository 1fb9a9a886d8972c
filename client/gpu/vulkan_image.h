// VulkanImage: a 2D or 3D VkImage with its memory and one image view.
//
// cvbar-render uses three kinds: the RGBA8 storage image a viewport renders
// into (kept in VK_IMAGE_LAYOUT_GENERAL), the R8_UNORM 3D texture of the
// volume and the R8_UINT 3D grid of empty-space distances (both uploaded
// once and left in SHADER_READ_ONLY_OPTIMAL). Always optimal tiling, one mip
// level, one layer. layout() is the layout after the last set-up operation
// on this object; per-frame barriers are recorded by the stage that owns the
// image, which keeps the image in the layout it found it in.
//
//   Result<VulkanImage> tex = VulkanImageBuilder(device).Extent3D(181, 217, 181)
//       .Format(VK_FORMAT_R8_UNORM).Usage(VK_IMAGE_USAGE_SAMPLED_BIT).Build();
//   tex->Upload(device, voxels.data(), voxels.size());
#pragma once

#include <vulkan/vulkan.h>

#include <cstddef>

#include "client/gpu/vulkan_device.h"
#include "client/gpu/vulkan_handle.h"
#include "server/base/status.h"

namespace cvbar {

// Move-only (VkOwned).
class VulkanImage {
 public:
  VkImage handle() const { return image_.get(); }
  VkImageView view() const { return view_.get(); }
  VkFormat format() const { return format_; }
  VkExtent3D extent() const { return extent_; }
  VkImageLayout layout() const { return layout_; }

  // Copies tightly packed texels (x fastest, then y, then z) into the whole
  // image through a staging buffer and leaves it SHADER_READ_ONLY_OPTIMAL.
  // Set-up path (allocates, waits). kOutOfRange when bytes != the image size.
  Status Upload(const VulkanDevice& device, const void* data, size_t bytes);
  // Transitions the whole image to `layout` now (submits and waits).
  Status TransitionNow(const VulkanDevice& device, VkImageLayout layout);

  // Records a full-image layout barrier with explicit stages and accesses.
  void RecordBarrier(VkCommandBuffer cmd, VkImageLayout old_layout, VkImageLayout new_layout,
                     VkPipelineStageFlags src_stage, VkAccessFlags src_access,
                     VkPipelineStageFlags dst_stage, VkAccessFlags dst_access) const;

 private:
  friend class VulkanImageBuilder;
  // Destroyed in reverse: view, image, memory.
  VkOwned<VkDeviceMemory, vkFreeMemory> memory_;
  VkOwned<VkImage, vkDestroyImage> image_;
  VkOwned<VkImageView, vkDestroyImageView> view_;
  VkFormat format_ = VK_FORMAT_UNDEFINED;
  VkExtent3D extent_{0, 0, 0};
  uint32_t texel_bytes_ = 0;
  VkImageLayout layout_ = VK_IMAGE_LAYOUT_UNDEFINED;
};

class VulkanImageBuilder {
 public:
  explicit VulkanImageBuilder(const VulkanDevice& device) : device_(device) {}
  // A 2D or a 3D image (a 3D one may have depth 1). Sizes >= 1 (bug otherwise).
  VulkanImageBuilder& Extent2D(uint32_t width, uint32_t height);
  VulkanImageBuilder& Extent3D(uint32_t width, uint32_t height, uint32_t depth);
  // One of R8_UNORM, R8_UINT, R8G8B8A8_UNORM, R16_UNORM (bug otherwise).
  VulkanImageBuilder& Format(VkFormat format);
  // TRANSFER_DST is added for sampled images (uploads), TRANSFER_SRC for storage (readback).
  VulkanImageBuilder& Usage(VkImageUsageFlags usage);

  // kFailedPrecondition "format R8_UNORM 3D: not supported for sampled use
  // on <device>" when the device lacks the format features or size.
  Result<VulkanImage> Build() const;

 private:
  const VulkanDevice& device_;
  VkExtent3D extent_{1, 1, 1};
  bool is_3d_ = false;
  VkFormat format_ = VK_FORMAT_R8G8B8A8_UNORM;
  VkImageUsageFlags usage_ = 0;
};

}  // namespace cvbar
