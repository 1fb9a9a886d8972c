// Descriptor sets per swapchain image for the output stages (present_sets.h).
#include "client/render/present_sets.h"

#include <string>

namespace cvbar {

Status PresentSets::Bind(const VulkanDevice& device, VkDescriptorSetLayout layout,
                         const std::vector<VkDescriptorPoolSize>& per_set,
                         const std::vector<ViewportTarget>& targets, const WriteFn& write) {
  const uint32_t n = static_cast<uint32_t>(targets.size());
  if (!pool_.handle()) {
    VulkanDescriptorPoolBuilder builder(device);
    builder.MaxSets(n * kMaxImages);
    for (const VkDescriptorPoolSize& s : per_set)
      builder.Capacity(s.type, s.descriptorCount * n * kMaxImages);
    CVBAR_ASSIGN_OR_RETURN(pool_, builder.Build());
    sets_.assign(n, {});
  }
  for (uint32_t v = 0; v < n; ++v) {
    const std::vector<PresentImage>& images = targets[v].present;
    if (images.size() > size_t(kMaxImages))
      return ResourceExhausted("viewport " + std::to_string(v) + ": " +
                               std::to_string(images.size()) + " swapchain images, at most " +
                               std::to_string(kMaxImages));
    while (sets_[v].size() < images.size()) {
      CVBAR_ASSIGN_OR_RETURN(VkDescriptorSet set, pool_.Allocate(layout));
      sets_[v].push_back(set);
    }
    for (size_t i = 0; i < images.size(); ++i)
      write(sets_[v][i], static_cast<int>(v), images[i].view);
  }
  return OkStatus();
}

}  // namespace cvbar
