// VulkanInstance: the headless Vulkan instance of cvbar-render.
//
// Headless means no window-system extension is requested: the renderer
// needs no X, Wayland or surface, so it runs on Mesa lavapipe in a container
// as on any GPU. Validation layers are enabled only when asked for
// (CVBAR_VK_VALIDATION=1 or RequestValidation(true)) and only if the Khronos
// layer is installed; without it the instance is created anyway and logs one
// warning. Built through VulkanInstanceBuilder in the spirit of vk-bootstrap:
//
//   Result<VulkanInstance> instance = VulkanInstanceBuilder()
//       .AppName("cvbar-render").RequireApiVersion(VK_API_VERSION_1_2).Build();
//
// Move-only; destroying it destroys the VkInstance (destroy devices first).
#pragma once

#include <vulkan/vulkan.h>

#include <string>

#include "server/base/status.h"

namespace cvbar {

class VulkanInstance {
 public:
  VulkanInstance() = default;
  ~VulkanInstance();
  VulkanInstance(VulkanInstance&& other) noexcept;
  VulkanInstance& operator=(VulkanInstance&& other) noexcept;
  VulkanInstance(const VulkanInstance&) = delete;
  VulkanInstance& operator=(const VulkanInstance&) = delete;

  VkInstance handle() const { return instance_; }
  uint32_t api_version() const { return api_version_; }
  bool validation_enabled() const { return messenger_ != VK_NULL_HANDLE; }

 private:
  friend class VulkanInstanceBuilder;
  void Reset();
  VkInstance instance_ = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger_ = VK_NULL_HANDLE;
  uint32_t api_version_ = 0;
};

class VulkanInstanceBuilder {
 public:
  // Defaults: app "cvbar", Vulkan 1.2, validation from CVBAR_VK_VALIDATION.
  VulkanInstanceBuilder();
  VulkanInstanceBuilder& AppName(std::string name);
  // The loader must offer at least this version; Build() fails otherwise.
  VulkanInstanceBuilder& RequireApiVersion(uint32_t version);
  // Enables VK_LAYER_KHRONOS_validation and a debug messenger if installed.
  VulkanInstanceBuilder& RequestValidation(bool enable);

  // kUnavailable when no Vulkan loader/driver answers ("no Vulkan driver:
  // vkCreateInstance: VK_ERROR_INCOMPATIBLE_DRIVER"), kFailedPrecondition
  // when the loader is older than the required version.
  Result<VulkanInstance> Build() const;

 private:
  std::string app_name_ = "cvbar";
  uint32_t api_version_ = VK_API_VERSION_1_2;
  bool validation_ = false;
};

}  // namespace cvbar
