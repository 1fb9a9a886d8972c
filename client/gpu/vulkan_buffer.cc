#include "client/gpu/vulkan_buffer.h"

#include <cstring>

#include "client/gpu/vulkan_check.h"

namespace cvbar {

Status VulkanBuffer::InvalidateForHost() const {
  if (coherent_ || mapped() == nullptr) return OkStatus();
  VkMappedMemoryRange range{};
  range.sType = VK_STRUCTURE_TYPE_MAPPED_MEMORY_RANGE;
  range.memory = memory_.get();
  range.size = VK_WHOLE_SIZE;
  return VkStatus(vkInvalidateMappedMemoryRanges(memory_.parent(), 1, &range),
                  "vkInvalidateMappedMemoryRanges");
}

Status VulkanBuffer::FlushForDevice() const {
  if (coherent_ || mapped() == nullptr) return OkStatus();
  VkMappedMemoryRange range{};
  range.sType = VK_STRUCTURE_TYPE_MAPPED_MEMORY_RANGE;
  range.memory = memory_.get();
  range.size = VK_WHOLE_SIZE;
  return VkStatus(vkFlushMappedMemoryRanges(memory_.parent(), 1, &range),
                  "vkFlushMappedMemoryRanges");
}

Status VulkanBuffer::Upload(const VulkanDevice& device, const void* data, size_t bytes) {
  if (bytes > size_) {
    return OutOfRange("buffer upload of " + std::to_string(bytes) + " bytes into " +
                      std::to_string(size_));
  }
  if (mapped()) {
    std::memcpy(mapped(), data, bytes);
    return FlushForDevice();
  }
  CVBAR_ASSIGN_OR_RETURN(const VulkanBuffer staging, StagingBufferWith(device, data, bytes));
  return device.SubmitAndWait([&](VkCommandBuffer cmd) {
    VkBufferCopy copy{0, 0, bytes};
    vkCmdCopyBuffer(cmd, staging.handle(), buffer_.get(), 1, &copy);
  });
}

VulkanBufferBuilder& VulkanBufferBuilder::Size(VkDeviceSize bytes) {
  size_ = bytes;
  return *this;
}

VulkanBufferBuilder& VulkanBufferBuilder::Usage(VkBufferUsageFlags usage) {
  usage_ = usage;
  return *this;
}

VulkanBufferBuilder& VulkanBufferBuilder::HostVisible(bool for_readback) {
  host_visible_ = true;
  readback_ = for_readback;
  return *this;
}

Result<VulkanBuffer> VulkanBufferBuilder::Build() const {
  CVBAR_CHECK(size_ > 0);
  VkDevice dev = device_.handle();
  VulkanBuffer buffer;
  buffer.size_ = size_;
  VkBufferCreateInfo info{};
  info.sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO;
  info.size = size_;
  info.usage = usage_ | (host_visible_ ? 0 : VK_BUFFER_USAGE_TRANSFER_DST_BIT);
  info.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
  CVBAR_VK_RETURN_IF_ERROR(vkCreateBuffer(dev, &info, nullptr, buffer.buffer_.Receive(dev)));

  VkMemoryRequirements req;
  vkGetBufferMemoryRequirements(dev, buffer.buffer_.get(), &req);
  VkMemoryPropertyFlags required =
      host_visible_ ? VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT : VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT;
  VkMemoryPropertyFlags preferred =
      host_visible_
          ? (readback_ ? VK_MEMORY_PROPERTY_HOST_CACHED_BIT : VK_MEMORY_PROPERTY_HOST_COHERENT_BIT)
          : 0;
  CVBAR_ASSIGN_OR_RETURN(uint32_t type,
                         device_.FindMemoryType(req.memoryTypeBits, required, preferred));
  VkMemoryAllocateInfo alloc{};
  alloc.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO;
  alloc.allocationSize = req.size;
  alloc.memoryTypeIndex = type;
  CVBAR_VK_RETURN_IF_ERROR(vkAllocateMemory(dev, &alloc, nullptr, buffer.memory_.Receive(dev)));
  CVBAR_VK_RETURN_IF_ERROR(vkBindBufferMemory(dev, buffer.buffer_.get(), buffer.memory_.get(), 0));
  if (host_visible_) {
    VkPhysicalDeviceMemoryProperties mem;
    vkGetPhysicalDeviceMemoryProperties(device_.physical(), &mem);
    buffer.coherent_ =
        (mem.memoryTypes[type].propertyFlags & VK_MEMORY_PROPERTY_HOST_COHERENT_BIT) != 0;
    CVBAR_VK_RETURN_IF_ERROR(
        vkMapMemory(dev, buffer.memory_.get(), 0, VK_WHOLE_SIZE, 0, &buffer.mapped_));
  }
  return buffer;
}

Result<VulkanBuffer> StagingBufferWith(const VulkanDevice& device, const void* data, size_t bytes) {
  CVBAR_ASSIGN_OR_RETURN(VulkanBuffer staging, VulkanBufferBuilder(device)
                                                   .Size(bytes)
                                                   .Usage(VK_BUFFER_USAGE_TRANSFER_SRC_BIT)
                                                   .HostVisible()
                                                   .Build());
  std::memcpy(staging.mapped(), data, bytes);
  CVBAR_RETURN_IF_ERROR(staging.FlushForDevice());
  return staging;
}

}  // namespace cvbar
