// GraphicsPipeline: a vertex + fragment shader pair with the render pass it
// draws in, its descriptor-set layout, pipeline layout and VkPipeline.
//
// Made for compositing passes that draw into an image another stage also
// uses from compute or transfer: one colour attachment (no depth), cleared
// at the start (its old contents and layout are dropped) and left in
// VK_IMAGE_LAYOUT_GENERAL,
// premultiplied-alpha "over" blending (src * 1 + dst * (1 - src.a), for
// colour and alpha), triangle lists, no culling, viewport and scissor
// dynamic. Vulkan 1.2 has no dynamic rendering in core, so the pass is a
// classic VkRenderPass; framebuffers come from MakeFramebuffer(). The
// pass's external dependencies order it after compute or transfer work on
// the image and before later compute or transfer reads, so it slots between
// compute stages like any other stage. Pipelines are created at set-up only.
//
//   Result<GraphicsPipeline> p = GraphicsPipelineBuilder(device)
//       .VertexShaderFile(ShaderPath("slice.vert.spv"))
//       .FragmentShaderFile(ShaderPath("slice.frag.spv"))
//       .Binding(0, VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, VK_SHADER_STAGE_VERTEX_BIT)
//       .VertexVec3(/*stride_bytes=*/12).ColorFormat(VK_FORMAT_R8G8B8A8_UNORM).Build();
#pragma once

#include <vulkan/vulkan.h>

#include <string>
#include <vector>

#include "client/gpu/pipeline_layout.h"
#include "client/gpu/vulkan_device.h"
#include "client/gpu/vulkan_handle.h"
#include "server/base/status.h"

namespace cvbar {

// Move-only (VkOwned).
class GraphicsPipeline {
 public:
  VkPipeline handle() const { return pipeline_.get(); }
  VkPipelineLayout layout() const { return layout_.get(); }
  VkDescriptorSetLayout set_layout() const { return set_layout_.get(); }
  VkRenderPass render_pass() const { return render_pass_.get(); }

 private:
  friend class GraphicsPipelineBuilder;
  // Creation order; destroyed in reverse.
  VkOwned<VkRenderPass, vkDestroyRenderPass> render_pass_;
  VkOwned<VkDescriptorSetLayout, vkDestroyDescriptorSetLayout> set_layout_;
  VkOwned<VkPipelineLayout, vkDestroyPipelineLayout> layout_;
  VkOwned<VkPipeline, vkDestroyPipeline> pipeline_;
};

class GraphicsPipelineBuilder {
 public:
  explicit GraphicsPipelineBuilder(const VulkanDevice& device) : device_(device) {}
  // SPIR-V files; Build() fails with kNotFound naming a file it cannot read.
  GraphicsPipelineBuilder& VertexShaderFile(std::string path);
  GraphicsPipelineBuilder& FragmentShaderFile(std::string path);
  // Descriptor binding of set 0 and the stages that read it.
  GraphicsPipelineBuilder& Binding(uint32_t binding, VkDescriptorType type,
                                   VkShaderStageFlags stages);
  // One vertex buffer (binding 0) with a vec3 at location 0. Default: none.
  GraphicsPipelineBuilder& VertexVec3(uint32_t stride_bytes);
  // uint32 specialization constant (by constant_id) for both stages.
  GraphicsPipelineBuilder& Specialization(uint32_t constant_id, uint32_t value);
  // Colour attachment format (default R8G8B8A8_UNORM).
  GraphicsPipelineBuilder& ColorFormat(VkFormat format);

  Result<GraphicsPipeline> Build() const;

 private:
  const VulkanDevice& device_;
  std::string vertex_path_, fragment_path_;
  PipelineLayoutSpec spec_;  // bindings and specialization constants
  uint32_t vertex_stride_ = 0;
  VkFormat format_ = VK_FORMAT_R8G8B8A8_UNORM;
};

// A framebuffer of `view` (a width x height colour attachment of the
// pipeline's format) for the pipeline's render pass. The caller destroys it.
Result<VkFramebuffer> MakeFramebuffer(const VulkanDevice& device, const GraphicsPipeline& pipeline,
                                      VkImageView view, uint32_t width, uint32_t height);

}  // namespace cvbar
