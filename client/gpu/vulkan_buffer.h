// VulkanBuffer: a VkBuffer with its own memory allocation.
//
// Host-visible buffers (uniforms written every frame, readback of rendered
// images, staging) are mapped once at creation and stay mapped: mapped() is
// valid for the buffer's life and the per-frame path never maps or unmaps.
// Device-local buffers are filled through Upload(), which stages the bytes.
// One allocation per buffer is fine for the handful cvbar-render creates;
// a sub-allocator belongs in here once there are thousands (brick cache).
//
//   Result<VulkanBuffer> ubo = VulkanBufferBuilder(device).Size(256)
//       .Usage(VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT).HostVisible().Build();
//   std::memcpy(ubo->mapped(), &params, sizeof(params));
#pragma once

#include <vulkan/vulkan.h>

#include <cstddef>

#include "client/gpu/vulkan_device.h"
#include "client/gpu/vulkan_handle.h"
#include "server/base/status.h"

namespace cvbar {

// Move-only (VkOwned); a moved-from buffer has no handle and maps nothing.
class VulkanBuffer {
 public:
  VkBuffer handle() const { return buffer_.get(); }
  VkDeviceSize size() const { return size_; }
  // Persistently mapped pointer; nullptr for device-local buffers.
  void* mapped() const { return memory_ ? mapped_ : nullptr; }
  // Makes device writes visible to the host for non-coherent memory (no-op
  // when coherent). Call after the fence that ends the writes.
  Status InvalidateForHost() const;
  // Makes host writes visible to the device for non-coherent memory.
  Status FlushForDevice() const;
  // Copies bytes into a device-local buffer through a staging buffer and
  // waits. Set-up path only (allocates). kOutOfRange when bytes > size().
  Status Upload(const VulkanDevice& device, const void* data, size_t bytes);

 private:
  friend class VulkanBufferBuilder;
  // Creation order; freeing the memory also unmaps it.
  VkOwned<VkDeviceMemory, vkFreeMemory> memory_;
  VkOwned<VkBuffer, vkDestroyBuffer> buffer_;
  VkDeviceSize size_ = 0;
  void* mapped_ = nullptr;  // meaningful while memory_ holds the memory
  bool coherent_ = true;
};

class VulkanBufferBuilder {
 public:
  explicit VulkanBufferBuilder(const VulkanDevice& device) : device_(device) {}
  // Bytes; must be > 0 (a bug otherwise).
  VulkanBufferBuilder& Size(VkDeviceSize bytes);
  VulkanBufferBuilder& Usage(VkBufferUsageFlags usage);
  // Host-visible and mapped; prefers host-cached memory when `for_readback`.
  VulkanBufferBuilder& HostVisible(bool for_readback = false);

  // kResourceExhausted on out of memory, kNotFound without a fitting memory type.
  Result<VulkanBuffer> Build() const;

 private:
  const VulkanDevice& device_;
  VkDeviceSize size_ = 0;
  VkBufferUsageFlags usage_ = 0;
  bool host_visible_ = false;
  bool readback_ = false;
};

// A host-visible transfer source holding a copy of `bytes` bytes of `data`,
// flushed for the device: what an upload to device-local memory copies from.
Result<VulkanBuffer> StagingBufferWith(const VulkanDevice& device, const void* data, size_t bytes);

}  // namespace cvbar
