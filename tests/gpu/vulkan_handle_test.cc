// VkOwned (client/gpu/vulkan_handle.h) and the client/gpu wrappers built on
// it, on the local Vulkan device (Mesa lavapipe; these tests fail, not skip,
// without it): a moved-from holder or wrapper holds no handle, Reset(),
// Receive() and assignment destroy what was held, and nothing is left alive
// when the device goes. The leak check is the Khronos validation layer's:
// ctest runs this binary under CVBAR_VK_VALIDATION=strict (run by hand, the
// fixture asks for it), where every object still alive at vkDestroyDevice or
// vkDestroyInstance is a validation error; each test destroys its device and
// instance in TearDown and expects the error count unchanged.
#include "client/gpu/vulkan_handle.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <vector>

#include "client/gpu/compute_pipeline.h"
#include "client/gpu/graphics_pipeline.h"
#include "client/gpu/vulkan_buffer.h"
#include "client/gpu/vulkan_descriptor_pool.h"
#include "client/gpu/vulkan_device.h"
#include "client/gpu/vulkan_image.h"
#include "client/gpu/vulkan_instance.h"
#include "client/gpu/vulkan_sampler.h"

namespace cvbar {
namespace {

using Fence = VkOwned<VkFence, vkDestroyFence>;

class VulkanHandleTest : public ::testing::Test {
 protected:
  void SetUp() override {
    setenv("CVBAR_VK_VALIDATION", "strict", /*overwrite=*/0);
    Result<VulkanInstance> instance = VulkanInstanceBuilder().Build();
    ASSERT_TRUE(instance.ok()) << instance.status().ToString();
    instance_ = std::move(*instance);
    Result<VulkanDevice> device = NewDevice();
    ASSERT_TRUE(device.ok()) << device.status().ToString();
    device_ = std::move(*device);
    errors_before_ = VulkanInstance::validation_errors();
  }
  // Every object of the test must be gone before this: the layer reports
  // the ones still alive when their device or instance is destroyed.
  void TearDown() override {
    device_ = VulkanDevice();
    instance_ = VulkanInstance();
    EXPECT_EQ(VulkanInstance::validation_errors(), errors_before_)
        << "see the [error vulkan] lines (an object outlived its device?)";
  }

  Result<VulkanDevice> NewDevice() const { return VulkanDeviceBuilder(instance_).Build(); }
  VkDevice dev() const { return device_.handle(); }
  Fence NewFence() const {
    VkFenceCreateInfo info{};
    info.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO;
    Fence fence;
    EXPECT_EQ(vkCreateFence(dev(), &info, nullptr, fence.Receive(dev())), VK_SUCCESS);
    return fence;
  }
  VulkanBuffer NewBuffer(bool host_visible) const {
    VulkanBufferBuilder b(device_);
    b.Size(256).Usage(VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
    if (host_visible) b.HostVisible();
    Result<VulkanBuffer> buffer = b.Build();
    EXPECT_TRUE(buffer.ok()) << buffer.status().ToString();
    return buffer.ok() ? std::move(*buffer) : VulkanBuffer();
  }
  VulkanImage NewImage() const {
    Result<VulkanImage> image = VulkanImageBuilder(device_)
                                    .Extent2D(16, 8)
                                    .Format(VK_FORMAT_R8G8B8A8_UNORM)
                                    .Usage(VK_IMAGE_USAGE_STORAGE_BIT)
                                    .Build();
    EXPECT_TRUE(image.ok()) << image.status().ToString();
    return image.ok() ? std::move(*image) : VulkanImage();
  }
  // warp.comp's interface (client/render/warp_stage.cc).
  Result<ComputePipeline> NewComputePipeline() const {
    return ComputePipelineBuilder(device_)
        .ShaderFile(ShaderPath("warp.comp.spv"))
        .Binding(0, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE)
        .Binding(1, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE)
        .Binding(2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER)
        .PushConstantBytes(64)
        .Build();
  }
  // slice.vert + slice.frag's interface (client/render/slice_stage.cc).
  Result<GraphicsPipeline> NewGraphicsPipeline() const {
    constexpr VkShaderStageFlags kBoth = VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_FRAGMENT_BIT;
    return GraphicsPipelineBuilder(device_)
        .VertexShaderFile(ShaderPath("slice.vert.spv"))
        .FragmentShaderFile(ShaderPath("slice.frag.spv"))
        .Binding(0, VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, kBoth)
        .Binding(1, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_SHADER_STAGE_FRAGMENT_BIT)
        .Binding(2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, VK_SHADER_STAGE_FRAGMENT_BIT)
        .VertexVec3(12)
        .Build();
  }

  VulkanInstance instance_;
  VulkanDevice device_;
  uint64_t errors_before_ = 0;
};

TEST_F(VulkanHandleTest, MoveLeavesTheSourceEmpty) {
  Fence a = NewFence();
  const VkFence raw = a.get();
  ASSERT_NE(raw, VK_NULL_HANDLE);
  EXPECT_TRUE(a);
  EXPECT_EQ(a.parent(), dev());

  Fence b(std::move(a));
  EXPECT_EQ(a.get(), VK_NULL_HANDLE);
  EXPECT_FALSE(a);
  EXPECT_EQ(b.get(), raw);
  EXPECT_EQ(b.parent(), dev());

  Fence c;
  c = std::move(b);
  EXPECT_EQ(b.get(), VK_NULL_HANDLE);
  EXPECT_EQ(c.get(), raw);
}

TEST_F(VulkanHandleTest, ResetReceiveAndAssignmentDestroyWhatWasHeld) {
  Fence a = NewFence();
  Fence b = NewFence();
  a = std::move(b);  // destroys a's first fence
  EXPECT_NE(a.get(), VK_NULL_HANDLE);
  a.Reset();
  EXPECT_EQ(a.get(), VK_NULL_HANDLE);
  a.Reset();  // empty: nothing to do

  VkFenceCreateInfo info{};
  info.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO;
  ASSERT_EQ(vkCreateFence(dev(), &info, nullptr, a.Receive(dev())), VK_SUCCESS);
  ASSERT_EQ(vkCreateFence(dev(), &info, nullptr, a.Receive(dev())), VK_SUCCESS);  // destroys #1
  EXPECT_NE(a.get(), VK_NULL_HANDLE);

  // Adopting a raw handle.
  VkFence raw = VK_NULL_HANDLE;
  ASSERT_EQ(vkCreateFence(dev(), &info, nullptr, &raw), VK_SUCCESS);
  Fence adopted(dev(), raw);
  EXPECT_EQ(adopted.get(), raw);
}

TEST_F(VulkanHandleTest, CommandBufferGoesBackToItsPool) {
  VkCommandBufferAllocateInfo alloc{};
  alloc.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO;
  alloc.commandPool = device_.command_pool();
  alloc.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  alloc.commandBufferCount = 1;
  VkOwned<VkCommandBuffer, FreeCommandBuffer> cmd;
  ASSERT_EQ(vkAllocateCommandBuffers(dev(), &alloc, cmd.Receive({dev(), device_.command_pool()})),
            VK_SUCCESS);
  EXPECT_EQ(cmd.parent().pool, device_.command_pool());
  VkOwned<VkCommandBuffer, FreeCommandBuffer> moved(std::move(cmd));
  EXPECT_EQ(cmd.get(), VK_NULL_HANDLE);
  EXPECT_NE(moved.get(), VK_NULL_HANDLE);
  moved.Reset();
  EXPECT_EQ(moved.get(), VK_NULL_HANDLE);
}

TEST_F(VulkanHandleTest, BufferAndImageAreEmptyAfterMove) {
  VulkanBuffer host = NewBuffer(/*host_visible=*/true);
  ASSERT_NE(host.handle(), VK_NULL_HANDLE);
  ASSERT_NE(host.mapped(), nullptr);
  const VkBuffer raw = host.handle();
  VulkanBuffer moved(std::move(host));
  EXPECT_EQ(host.handle(), VK_NULL_HANDLE);
  EXPECT_EQ(host.mapped(), nullptr);
  EXPECT_EQ(moved.handle(), raw);
  EXPECT_NE(moved.mapped(), nullptr);
  std::memset(moved.mapped(), 7, moved.size());
  EXPECT_TRUE(moved.FlushForDevice().ok());

  // A device-local one, filled through SubmitAndWait's owned command buffer and fence.
  VulkanBuffer local = NewBuffer(/*host_visible=*/false);
  EXPECT_EQ(local.mapped(), nullptr);
  const std::vector<uint8_t> bytes(256, 3);
  EXPECT_TRUE(local.Upload(device_, bytes.data(), bytes.size()).ok());

  VulkanImage image = NewImage();
  ASSERT_NE(image.handle(), VK_NULL_HANDLE);
  ASSERT_NE(image.view(), VK_NULL_HANDLE);
  EXPECT_TRUE(image.TransitionNow(device_, VK_IMAGE_LAYOUT_GENERAL).ok());
  VulkanImage moved_image;
  moved_image = std::move(image);
  EXPECT_EQ(image.handle(), VK_NULL_HANDLE);
  EXPECT_EQ(image.view(), VK_NULL_HANDLE);
  EXPECT_NE(moved_image.view(), VK_NULL_HANDLE);
  EXPECT_EQ(moved_image.layout(), VK_IMAGE_LAYOUT_GENERAL);
}

TEST_F(VulkanHandleTest, AssigningOverALiveWrapperDestroysIt) {
  // Member-wise: the old memory goes before the old buffer or image bound
  // to it, which the layer must accept.
  VulkanBuffer buffer = NewBuffer(/*host_visible=*/true);
  buffer = NewBuffer(/*host_visible=*/true);
  EXPECT_NE(buffer.mapped(), nullptr);
  VulkanImage image = NewImage();
  image = NewImage();
  EXPECT_NE(image.view(), VK_NULL_HANDLE);

  Result<VulkanSampler> sampler = VulkanSamplerBuilder(device_).Build();
  ASSERT_TRUE(sampler.ok());
  *sampler = VulkanSamplerBuilder(device_).Linear(false).Build().value();
  EXPECT_NE(sampler->handle(), VK_NULL_HANDLE);

  Result<ComputePipeline> compute = NewComputePipeline();
  ASSERT_TRUE(compute.ok()) << compute.status().ToString();
  *compute = NewComputePipeline().value();
  EXPECT_NE(compute->handle(), VK_NULL_HANDLE);

  Result<GraphicsPipeline> graphics = NewGraphicsPipeline();
  ASSERT_TRUE(graphics.ok()) << graphics.status().ToString();
  *graphics = NewGraphicsPipeline().value();
  EXPECT_NE(graphics->render_pass(), VK_NULL_HANDLE);
}

TEST_F(VulkanHandleTest, PoolSamplerAndPipelinesAreEmptyAfterMove) {
  Result<VulkanDescriptorPool> pool = VulkanDescriptorPoolBuilder(device_)
                                          .MaxSets(1)
                                          .Capacity(VK_DESCRIPTOR_TYPE_STORAGE_IMAGE, 2)
                                          .Capacity(VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1)
                                          .Build();
  ASSERT_TRUE(pool.ok()) << pool.status().ToString();
  VulkanDescriptorPool moved_pool(std::move(*pool));
  EXPECT_EQ(pool->handle(), VK_NULL_HANDLE);
  ASSERT_NE(moved_pool.handle(), VK_NULL_HANDLE);

  Result<VulkanSampler> sampler = VulkanSamplerBuilder(device_).Build();
  ASSERT_TRUE(sampler.ok()) << sampler.status().ToString();
  VulkanSampler moved_sampler(std::move(*sampler));
  EXPECT_EQ(sampler->handle(), VK_NULL_HANDLE);
  EXPECT_NE(moved_sampler.handle(), VK_NULL_HANDLE);

  Result<ComputePipeline> compute = NewComputePipeline();
  ASSERT_TRUE(compute.ok()) << compute.status().ToString();
  ComputePipeline moved_compute(std::move(*compute));
  EXPECT_EQ(compute->handle(), VK_NULL_HANDLE);
  EXPECT_EQ(compute->layout(), VK_NULL_HANDLE);
  EXPECT_EQ(compute->set_layout(), VK_NULL_HANDLE);
  EXPECT_NE(moved_compute.handle(), VK_NULL_HANDLE);
  // The moved pipeline's set layout still allocates.
  Result<VkDescriptorSet> set = moved_pool.Allocate(moved_compute.set_layout());
  EXPECT_TRUE(set.ok()) << set.status().ToString();

  Result<GraphicsPipeline> graphics = NewGraphicsPipeline();
  ASSERT_TRUE(graphics.ok()) << graphics.status().ToString();
  GraphicsPipeline moved_graphics;
  moved_graphics = std::move(*graphics);
  EXPECT_EQ(graphics->handle(), VK_NULL_HANDLE);
  EXPECT_EQ(graphics->render_pass(), VK_NULL_HANDLE);
  EXPECT_EQ(graphics->layout(), VK_NULL_HANDLE);
  EXPECT_EQ(graphics->set_layout(), VK_NULL_HANDLE);
  EXPECT_NE(moved_graphics.render_pass(), VK_NULL_HANDLE);
}

TEST_F(VulkanHandleTest, DeviceAndInstanceMoveAndAssignChildrenFirst) {
  Result<VulkanDevice> other = NewDevice();
  ASSERT_TRUE(other.ok()) << other.status().ToString();
  VulkanDevice moved(std::move(*other));
  EXPECT_EQ(other->handle(), VK_NULL_HANDLE);
  EXPECT_EQ(other->command_pool(), VK_NULL_HANDLE);
  ASSERT_NE(moved.handle(), VK_NULL_HANDLE);
  ASSERT_NE(moved.command_pool(), VK_NULL_HANDLE);
  other->WaitIdle();  // empty: nothing to do

  // A live device over a live device: the old pool, then the old device.
  Result<VulkanDevice> third = NewDevice();
  ASSERT_TRUE(third.ok()) << third.status().ToString();
  const VkDevice third_handle = third->handle();
  moved = std::move(*third);
  EXPECT_EQ(third->handle(), VK_NULL_HANDLE);
  EXPECT_EQ(moved.handle(), third_handle);
  EXPECT_TRUE(moved.SubmitAndWait([](VkCommandBuffer) {}).ok());
  moved = VulkanDevice();
  EXPECT_EQ(moved.handle(), VK_NULL_HANDLE);

  // The same for instances: the messenger, then the instance.
  Result<VulkanInstance> second = VulkanInstanceBuilder().Build();
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  const bool validating = second->validation_enabled();
  VulkanInstance moved_instance(std::move(*second));
  EXPECT_EQ(second->handle(), VK_NULL_HANDLE);
  EXPECT_FALSE(second->validation_enabled());
  EXPECT_EQ(moved_instance.validation_enabled(), validating);
  Result<VulkanInstance> replacement = VulkanInstanceBuilder().Build();
  ASSERT_TRUE(replacement.ok()) << replacement.status().ToString();
  moved_instance = std::move(*replacement);
  EXPECT_EQ(replacement->handle(), VK_NULL_HANDLE);
  EXPECT_NE(moved_instance.handle(), VK_NULL_HANDLE);
}

}  // namespace
}  // namespace cvbar
