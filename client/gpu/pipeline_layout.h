// What the compute and graphics pipeline builders share: the descriptor
// bindings of set 0 and the uint32 specialization constants they collect
// (PipelineLayoutSpec), the set and pipeline layouts made from them, and
// shader modules from SPIR-V words.
//
//   PipelineLayoutSpec spec;
//   spec.AddBinding(0, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE, VK_SHADER_STAGE_COMPUTE_BIT);
//   spec.AddSpecialization(0, 8);
//   CVBAR_RETURN_IF_ERROR(CreateLayouts(dev, spec, VK_SHADER_STAGE_COMPUTE_BIT, 16, &set,
//   &layout)); const VkSpecializationInfo constants = spec.SpecializationInfo();
//   stage.pSpecializationInfo = spec.has_specialization() ? &constants : nullptr;
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <vector>

#include "client/gpu/vulkan_handle.h"
#include "server/base/status.h"

namespace cvbar {

using DescriptorSetLayout = VkOwned<VkDescriptorSetLayout, vkDestroyDescriptorSetLayout>;
using PipelineLayout = VkOwned<VkPipelineLayout, vkDestroyPipelineLayout>;
using ShaderModule = VkOwned<VkShaderModule, vkDestroyShaderModule>;

struct PipelineLayoutSpec {
  std::vector<VkDescriptorSetLayoutBinding> bindings;  // set 0, one descriptor each
  std::vector<VkSpecializationMapEntry> spec_entries;
  std::vector<uint32_t> spec_values;

  void AddBinding(uint32_t binding, VkDescriptorType type, VkShaderStageFlags stages);
  // A uint32 constant by constant_id, packed after the ones before it.
  void AddSpecialization(uint32_t constant_id, uint32_t value);
  bool has_specialization() const { return !spec_entries.empty(); }
  // Points into this spec: valid while it is alive and unchanged.
  VkSpecializationInfo SpecializationInfo() const;
};

// The set layout of spec.bindings and a pipeline layout over it, with one
// push-constant range of push_bytes for push_stages when push_bytes > 0.
Status CreateLayouts(VkDevice device, const PipelineLayoutSpec& spec,
                     VkShaderStageFlags push_stages, uint32_t push_bytes,
                     DescriptorSetLayout* set_layout, PipelineLayout* layout);
Result<ShaderModule> CreateShaderModule(VkDevice device, const std::vector<uint32_t>& code);

}  // namespace cvbar
