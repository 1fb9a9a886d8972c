#include "client/gpu/graphics_pipeline.h"

#include <array>

#include "client/gpu/compute_pipeline.h"
#include "client/gpu/vulkan_check.h"

namespace cvbar {
namespace {

Result<ShaderModule> LoadModule(VkDevice dev, const std::string& path) {
  CVBAR_ASSIGN_OR_RETURN(const std::vector<uint32_t> code, ReadSpirvFile(path));
  return CreateShaderModule(dev, code);
}

}  // namespace

GraphicsPipelineBuilder& GraphicsPipelineBuilder::VertexShaderFile(std::string path) {
  vertex_path_ = std::move(path);
  return *this;
}

GraphicsPipelineBuilder& GraphicsPipelineBuilder::FragmentShaderFile(std::string path) {
  fragment_path_ = std::move(path);
  return *this;
}

GraphicsPipelineBuilder& GraphicsPipelineBuilder::Binding(uint32_t binding, VkDescriptorType type,
                                                          VkShaderStageFlags stages) {
  spec_.AddBinding(binding, type, stages);
  return *this;
}

GraphicsPipelineBuilder& GraphicsPipelineBuilder::VertexVec3(uint32_t stride_bytes) {
  vertex_stride_ = stride_bytes;
  return *this;
}

GraphicsPipelineBuilder& GraphicsPipelineBuilder::Specialization(uint32_t constant_id,
                                                                 uint32_t value) {
  spec_.AddSpecialization(constant_id, value);
  return *this;
}

GraphicsPipelineBuilder& GraphicsPipelineBuilder::ColorFormat(VkFormat format) {
  format_ = format;
  return *this;
}

Result<GraphicsPipeline> GraphicsPipelineBuilder::Build() const {
  VkDevice dev = device_.handle();
  GraphicsPipeline p;

  // Render pass: one colour attachment, cleared (so its old contents and
  // layout do not matter) and left in GENERAL, where compute stages read and
  // write storage images and transfers may read it.
  VkAttachmentDescription color{};
  color.format = format_;
  color.samples = VK_SAMPLE_COUNT_1_BIT;
  color.loadOp = VK_ATTACHMENT_LOAD_OP_CLEAR;
  color.storeOp = VK_ATTACHMENT_STORE_OP_STORE;
  color.stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE;
  color.stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE;
  color.initialLayout = VK_IMAGE_LAYOUT_UNDEFINED;
  color.finalLayout = VK_IMAGE_LAYOUT_GENERAL;
  VkAttachmentReference ref{0, VK_IMAGE_LAYOUT_GENERAL};
  VkSubpassDescription subpass{};
  subpass.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS;
  subpass.colorAttachmentCount = 1;
  subpass.pColorAttachments = &ref;
  std::array<VkSubpassDependency, 2> deps{};
  deps[0].srcSubpass = VK_SUBPASS_EXTERNAL;
  deps[0].dstSubpass = 0;
  deps[0].srcStageMask = VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT |
                         VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT;
  deps[0].srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT;
  deps[0].dstStageMask = VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT;
  deps[0].dstAccessMask =
      VK_ACCESS_COLOR_ATTACHMENT_READ_BIT | VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT;
  deps[1].srcSubpass = 0;
  deps[1].dstSubpass = VK_SUBPASS_EXTERNAL;
  deps[1].srcStageMask = VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT;
  deps[1].srcAccessMask = VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT;
  deps[1].dstStageMask = VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT;
  deps[1].dstAccessMask =
      VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_READ_BIT;
  VkRenderPassCreateInfo rp{};
  rp.sType = VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO;
  rp.attachmentCount = 1;
  rp.pAttachments = &color;
  rp.subpassCount = 1;
  rp.pSubpasses = &subpass;
  rp.dependencyCount = static_cast<uint32_t>(deps.size());
  rp.pDependencies = deps.data();
  CVBAR_VK_RETURN_IF_ERROR(vkCreateRenderPass(dev, &rp, nullptr, p.render_pass_.Receive(dev)));

  CVBAR_RETURN_IF_ERROR(CreateLayouts(dev, spec_, 0, 0, &p.set_layout_, &p.layout_));

  // Not needed past pipeline creation.
  CVBAR_ASSIGN_OR_RETURN(const ShaderModule vs, LoadModule(dev, vertex_path_));
  CVBAR_ASSIGN_OR_RETURN(const ShaderModule fs, LoadModule(dev, fragment_path_));
  const VkSpecializationInfo constants = spec_.SpecializationInfo();
  std::array<VkPipelineShaderStageCreateInfo, 2> stages{};
  for (auto& s : stages) {
    s.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO;
    s.pName = "main";
    s.pSpecializationInfo = spec_.has_specialization() ? &constants : nullptr;
  }
  stages[0].stage = VK_SHADER_STAGE_VERTEX_BIT;
  stages[0].module = vs.get();
  stages[1].stage = VK_SHADER_STAGE_FRAGMENT_BIT;
  stages[1].module = fs.get();

  VkVertexInputBindingDescription vb{0, vertex_stride_, VK_VERTEX_INPUT_RATE_VERTEX};
  VkVertexInputAttributeDescription va{0, 0, VK_FORMAT_R32G32B32_SFLOAT, 0};
  VkPipelineVertexInputStateCreateInfo vertex{};
  vertex.sType = VK_STRUCTURE_TYPE_PIPELINE_VERTEX_INPUT_STATE_CREATE_INFO;
  if (vertex_stride_ > 0) {
    vertex.vertexBindingDescriptionCount = 1;
    vertex.pVertexBindingDescriptions = &vb;
    vertex.vertexAttributeDescriptionCount = 1;
    vertex.pVertexAttributeDescriptions = &va;
  }
  VkPipelineInputAssemblyStateCreateInfo assembly{};
  assembly.sType = VK_STRUCTURE_TYPE_PIPELINE_INPUT_ASSEMBLY_STATE_CREATE_INFO;
  assembly.topology = VK_PRIMITIVE_TOPOLOGY_TRIANGLE_LIST;
  VkPipelineViewportStateCreateInfo viewport{};
  viewport.sType = VK_STRUCTURE_TYPE_PIPELINE_VIEWPORT_STATE_CREATE_INFO;
  viewport.viewportCount = 1;
  viewport.scissorCount = 1;
  VkPipelineRasterizationStateCreateInfo raster{};
  raster.sType = VK_STRUCTURE_TYPE_PIPELINE_RASTERIZATION_STATE_CREATE_INFO;
  raster.polygonMode = VK_POLYGON_MODE_FILL;
  raster.cullMode = VK_CULL_MODE_NONE;
  raster.frontFace = VK_FRONT_FACE_COUNTER_CLOCKWISE;
  raster.lineWidth = 1.0f;
  VkPipelineMultisampleStateCreateInfo multisample{};
  multisample.sType = VK_STRUCTURE_TYPE_PIPELINE_MULTISAMPLE_STATE_CREATE_INFO;
  multisample.rasterizationSamples = VK_SAMPLE_COUNT_1_BIT;
  // Premultiplied "over": dst = src + (1 - src.a) dst, colour and alpha alike.
  VkPipelineColorBlendAttachmentState blend{};
  blend.blendEnable = VK_TRUE;
  blend.srcColorBlendFactor = VK_BLEND_FACTOR_ONE;
  blend.dstColorBlendFactor = VK_BLEND_FACTOR_ONE_MINUS_SRC_ALPHA;
  blend.colorBlendOp = VK_BLEND_OP_ADD;
  blend.srcAlphaBlendFactor = VK_BLEND_FACTOR_ONE;
  blend.dstAlphaBlendFactor = VK_BLEND_FACTOR_ONE_MINUS_SRC_ALPHA;
  blend.alphaBlendOp = VK_BLEND_OP_ADD;
  blend.colorWriteMask = VK_COLOR_COMPONENT_R_BIT | VK_COLOR_COMPONENT_G_BIT |
                         VK_COLOR_COMPONENT_B_BIT | VK_COLOR_COMPONENT_A_BIT;
  VkPipelineColorBlendStateCreateInfo blend_state{};
  blend_state.sType = VK_STRUCTURE_TYPE_PIPELINE_COLOR_BLEND_STATE_CREATE_INFO;
  blend_state.attachmentCount = 1;
  blend_state.pAttachments = &blend;
  const std::array<VkDynamicState, 2> dynamic = {VK_DYNAMIC_STATE_VIEWPORT,
                                                 VK_DYNAMIC_STATE_SCISSOR};
  VkPipelineDynamicStateCreateInfo dynamic_state{};
  dynamic_state.sType = VK_STRUCTURE_TYPE_PIPELINE_DYNAMIC_STATE_CREATE_INFO;
  dynamic_state.dynamicStateCount = static_cast<uint32_t>(dynamic.size());
  dynamic_state.pDynamicStates = dynamic.data();

  VkGraphicsPipelineCreateInfo info{};
  info.sType = VK_STRUCTURE_TYPE_GRAPHICS_PIPELINE_CREATE_INFO;
  info.stageCount = static_cast<uint32_t>(stages.size());
  info.pStages = stages.data();
  info.pVertexInputState = &vertex;
  info.pInputAssemblyState = &assembly;
  info.pViewportState = &viewport;
  info.pRasterizationState = &raster;
  info.pMultisampleState = &multisample;
  info.pColorBlendState = &blend_state;
  info.pDynamicState = &dynamic_state;
  info.layout = p.layout_.get();
  info.renderPass = p.render_pass_.get();
  info.subpass = 0;
  CVBAR_VK_RETURN_IF_ERROR(
      vkCreateGraphicsPipelines(dev, VK_NULL_HANDLE, 1, &info, nullptr, p.pipeline_.Receive(dev)));
  return p;
}

Result<VkFramebuffer> MakeFramebuffer(const VulkanDevice& device, const GraphicsPipeline& pipeline,
                                      VkImageView view, uint32_t width, uint32_t height) {
  VkFramebufferCreateInfo info{};
  info.sType = VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO;
  info.renderPass = pipeline.render_pass();
  info.attachmentCount = 1;
  info.pAttachments = &view;
  info.width = width;
  info.height = height;
  info.layers = 1;
  VkFramebuffer fb = VK_NULL_HANDLE;
  CVBAR_VK_RETURN_IF_ERROR(vkCreateFramebuffer(device.handle(), &info, nullptr, &fb));
  return fb;
}

}  // namespace cvbar
