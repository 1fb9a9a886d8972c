// VulkanDevice: the physical device, the logical device and the one compute
// queue cvbar-render uses, plus a command pool for that queue.
//
// Selection: a discrete GPU if one exists, else an integrated or virtual GPU,
// else a CPU device (Mesa lavapipe, "llvmpipe"); among equals the first one
// enumerated. CVBAR_VK_DEVICE=<substring> picks the first device whose name
// contains it instead; Select("NAME|INDEX") (cvbar-render --device) picks
// by name substring or by the index ListPhysicalDevices() prints. The device must support the
// required API version and have a queue family with compute; graphics is not needed.
//
//   Result<VulkanDevice> device = VulkanDeviceBuilder(instance).Build();
//   device->name();  // "llvmpipe (LLVM 15.0.6, 256 bits)"
//
// Move-only; destroy every object created from it before it, and it before
// the VulkanInstance.
#pragma once

#include <vulkan/vulkan.h>

#include <functional>
#include <string>
#include <vector>

#include "client/gpu/vulkan_handle.h"
#include "client/gpu/vulkan_instance.h"
#include "server/base/status.h"

namespace cvbar {

class VulkanDevice {
 public:
  VulkanDevice() = default;
  // Waits for the queue to go idle, then destroys the pool and the device.
  ~VulkanDevice() { WaitIdle(); }
  VulkanDevice(VulkanDevice&& other) noexcept = default;
  // The pool goes before its device (MoveAssignByRebuild).
  VulkanDevice& operator=(VulkanDevice&& other) noexcept {
    return MoveAssignByRebuild(*this, std::move(other));
  }

  VkDevice handle() const { return device_.get(); }
  VkPhysicalDevice physical() const { return physical_; }
  VkQueue queue() const { return queue_; }
  uint32_t queue_family() const { return queue_family_; }
  VkCommandPool command_pool() const { return command_pool_.get(); }
  const VkPhysicalDeviceProperties& properties() const { return properties_; }
  const std::string& name() const { return name_; }
  bool is_cpu() const { return properties_.deviceType == VK_PHYSICAL_DEVICE_TYPE_CPU; }
  // True when the device extension `name` was enabled (VulkanDeviceBuilder::
  // Extensions or OptionalExtensions).
  bool has_extension(const char* name) const;

  // Index of a memory type allowed by type_bits that has all of `required`
  // (and, among those, one that also has `preferred` if any does).
  // kNotFound when none has `required`.
  Result<uint32_t> FindMemoryType(uint32_t type_bits, VkMemoryPropertyFlags required,
                                  VkMemoryPropertyFlags preferred = 0) const;

  // Records `record` into a fresh command buffer, submits it and waits for
  // completion. For set-up and uploads only: it allocates, so the per-frame
  // path never calls it.
  Status SubmitAndWait(const std::function<void(VkCommandBuffer)>& record) const;

  // A primary command buffer from the device's pool and an unsignalled
  // fence, for a submission recorded once and replayed every frame; the
  // caller frees them (vkFreeCommandBuffers, vkDestroyFence).
  Status CreateCommandBufferAndFence(VkCommandBuffer* cmd, VkFence* fence) const;
  // Resets `fence` and submits `cmd` alone on the queue, signalling it.
  Status Submit(VkCommandBuffer cmd, VkFence fence) const;

  // Waits until the queue is idle (teardown, tests).
  void WaitIdle() const;

 private:
  friend class VulkanDeviceBuilder;
  VkPhysicalDevice physical_ = VK_NULL_HANDLE;
  VkOwned<VkDevice, vkDestroyDevice> device_;
  VkQueue queue_ = VK_NULL_HANDLE;
  uint32_t queue_family_ = 0;
  VkOwned<VkCommandPool, vkDestroyCommandPool> command_pool_;  // after device_: destroyed first
  VkPhysicalDeviceProperties properties_{};
  VkPhysicalDeviceMemoryProperties memory_{};
  std::string name_;
  std::vector<std::string> extensions_;
};

// One physical device as cvbar-render --list-devices shows it.
struct PhysicalDeviceInfo {
  int index = 0;        // enumeration order, what --device INDEX picks
  std::string name;     // "llvmpipe (LLVM 15.0.6, 256 bits)"
  std::string type;     // "discrete GPU", "integrated GPU", "virtual GPU", "CPU", "other"
  std::string driver;   // driver name and info ("llvmpipe Mesa 22.3.6"), "" when not reported
  std::string api;      // "1.3.230"
  bool usable = false;  // has a compute queue and the instance's API version
};
// Every physical device of the instance (possibly none).
Result<std::vector<PhysicalDeviceInfo>> ListPhysicalDevices(const VulkanInstance& instance);
// One line per device: "0: llvmpipe (...) [CPU, driver llvmpipe Mesa 22.3.6, Vulkan 1.3.230]".
std::string FormatPhysicalDevices(const std::vector<PhysicalDeviceInfo>& devices);

class VulkanDeviceBuilder {
 public:
  explicit VulkanDeviceBuilder(const VulkanInstance& instance);
  // Default true: a discrete GPU wins over every other type.
  VulkanDeviceBuilder& PreferDiscrete(bool prefer);
  // Default: the instance's API version.
  VulkanDeviceBuilder& RequireApiVersion(uint32_t version);
  // Picks the first device whose name contains `substring` (empty: any).
  // Default: $CVBAR_VK_DEVICE.
  VulkanDeviceBuilder& NameContains(std::string substring);
  // "" (the default rule), a decimal index into ListPhysicalDevices(), or a
  // name substring; overrides NameContains.
  VulkanDeviceBuilder& Select(std::string name_or_index);
  // Device extensions every candidate must have (a display: VK_KHR_swapchain).
  VulkanDeviceBuilder& Extensions(std::vector<const char*> names);
  // Enabled where the chosen device has them (VK_KHR_present_id and
  // VK_KHR_present_wait: their features are enabled with them).
  VulkanDeviceBuilder& OptionalExtensions(std::vector<const char*> names);
  // Requires shaderStorageImageWriteWithoutFormat (a compute pass writing
  // straight into a swapchain image of whatever format the surface offers);
  // without it the feature is still enabled where supported.
  VulkanDeviceBuilder& StorageWriteWithoutFormat(bool require);

  // kUnavailable "no Vulkan device with compute and Vulkan 1.2 (looked for
  // ...; 1 device found: ...)" when nothing fits; kInternal when
  // vkCreateDevice fails.
  Result<VulkanDevice> Build() const;

 private:
  const VulkanInstance& instance_;
  bool prefer_discrete_ = true;
  uint32_t api_version_;
  std::string name_contains_;
  int index_ = -1;  // Select() with a number
  std::vector<const char*> extensions_;
  std::vector<const char*> optional_extensions_;
  bool storage_write_without_format_ = false;
  // Why a candidate is passed over ("" when it fits): the error's detail.
  std::string Unfit(VkPhysicalDevice p) const;
};

}  // namespace cvbar
