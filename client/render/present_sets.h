// PresentSets: the descriptor sets an output stage (warp, overlay) uses to
// write straight into a display's swapchain images, one per viewport and
// swapchain image, beside the stage's own set per viewport.
//
// Bind() allocates (once, up to kMaxImages per viewport) and fills a set per
// present image through the stage's `write` function, which names the
// stage's other bindings and the present image's view; a swapchain rebuilt
// with new images is bound again (the device idle, so no recorded frame
// uses the old sets). For() picks the set of the image a target acquired
// for this frame, or the stage's own set when the target is not presented.
//
//   CVBAR_RETURN_IF_ERROR(sets_.Bind(device_, layout, targets,
//       [&](VkDescriptorSet s, int v, VkImageView dst) { DescriptorWriter(s)...; }));
//   vkCmdBindDescriptorSets(..., sets_.For(targets, v, own_set[v]), ...);
#pragma once

#include <vulkan/vulkan.h>

#include <functional>
#include <vector>

#include "client/gpu/vulkan_descriptor_pool.h"
#include "client/gpu/vulkan_device.h"
#include "client/render/render_stage.h"
#include "server/base/status.h"

namespace cvbar {

class PresentSets {
 public:
  static constexpr int kMaxImages = 8;  // swapchain images per viewport
  using WriteFn = std::function<void(VkDescriptorSet set, int viewport, VkImageView dst)>;
  // `per_set` lists the descriptors of one set (type and count).
  Status Bind(const VulkanDevice& device, VkDescriptorSetLayout layout,
              const std::vector<VkDescriptorPoolSize>& per_set,
              const std::vector<ViewportTarget>& targets, const WriteFn& write);
  // The set for viewport v of this frame: its present image's, else `own`.
  VkDescriptorSet For(const ViewportTarget& target, int viewport, VkDescriptorSet own) const {
    if (target.present_index < 0 || size_t(viewport) >= sets_.size()) return own;
    return sets_[viewport][target.present_index];
  }

 private:
  VulkanDescriptorPool pool_;
  std::vector<std::vector<VkDescriptorSet>> sets_;  // [viewport][image]
};

}  // namespace cvbar
