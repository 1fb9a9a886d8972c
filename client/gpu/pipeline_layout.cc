#include "client/gpu/pipeline_layout.h"

#include "client/gpu/vulkan_check.h"

namespace cvbar {

void PipelineLayoutSpec::AddBinding(uint32_t binding, VkDescriptorType type,
                                    VkShaderStageFlags stages) {
  VkDescriptorSetLayoutBinding b{};
  b.binding = binding;
  b.descriptorType = type;
  b.descriptorCount = 1;
  b.stageFlags = stages;
  bindings.push_back(b);
}

void PipelineLayoutSpec::AddSpecialization(uint32_t constant_id, uint32_t value) {
  VkSpecializationMapEntry e{};
  e.constantID = constant_id;
  e.offset = static_cast<uint32_t>(spec_values.size() * sizeof(uint32_t));
  e.size = sizeof(uint32_t);
  spec_entries.push_back(e);
  spec_values.push_back(value);
}

VkSpecializationInfo PipelineLayoutSpec::SpecializationInfo() const {
  VkSpecializationInfo info{};
  info.mapEntryCount = static_cast<uint32_t>(spec_entries.size());
  info.pMapEntries = spec_entries.data();
  info.dataSize = spec_values.size() * sizeof(uint32_t);
  info.pData = spec_values.data();
  return info;
}

Status CreateLayouts(VkDevice device, const PipelineLayoutSpec& spec,
                     VkShaderStageFlags push_stages, uint32_t push_bytes,
                     DescriptorSetLayout* set_layout, PipelineLayout* layout) {
  VkDescriptorSetLayoutCreateInfo set_info{};
  set_info.sType = VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO;
  set_info.bindingCount = static_cast<uint32_t>(spec.bindings.size());
  set_info.pBindings = spec.bindings.data();
  CVBAR_VK_RETURN_IF_ERROR(
      vkCreateDescriptorSetLayout(device, &set_info, nullptr, set_layout->Receive(device)));

  const VkPushConstantRange push{push_stages, 0, push_bytes};
  VkPipelineLayoutCreateInfo layout_info{};
  layout_info.sType = VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO;
  layout_info.setLayoutCount = 1;
  layout_info.pSetLayouts = set_layout->address();
  layout_info.pushConstantRangeCount = push_bytes > 0 ? 1 : 0;
  layout_info.pPushConstantRanges = push_bytes > 0 ? &push : nullptr;
  CVBAR_VK_RETURN_IF_ERROR(
      vkCreatePipelineLayout(device, &layout_info, nullptr, layout->Receive(device)));
  return OkStatus();
}

Result<ShaderModule> CreateShaderModule(VkDevice device, const std::vector<uint32_t>& code) {
  VkShaderModuleCreateInfo info{};
  info.sType = VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO;
  info.codeSize = code.size() * sizeof(uint32_t);
  info.pCode = code.data();
  ShaderModule module;
  CVBAR_VK_RETURN_IF_ERROR(vkCreateShaderModule(device, &info, nullptr, module.Receive(device)));
  return module;
}

}  // namespace cvbar
