// VulkanInstance: the Vulkan instance of cvbar-render (headless unless asked).
//
// Headless by default: no window-system extension is requested, so the
// renderer needs no X, Wayland or surface and runs on Mesa lavapipe in a
// container as on any GPU. A display sink asks for the surface extensions of
// its windows (Extensions()).
//
// Validation (the Khronos layer, Debian's vulkan-validationlayers) is off
// unless asked for:
//   CVBAR_VK_VALIDATION=1       on if the layer is installed, else one warning
//                               and the instance is created without it
//   CVBAR_VK_VALIDATION=strict  required: Build() fails when the layer is
//                               missing, and a process that saw any
//                               validation error exits 1 at its end (after
//                               "cvbar: N Vulkan validation errors" on
//                               stderr), so a test run under it fails
// The debug messenger logs every warning and error (CVBAR_LOG "vulkan") and
// counts the errors process-wide (validation_errors()).
// Built through VulkanInstanceBuilder in the spirit of vk-bootstrap:
//
//   Result<VulkanInstance> instance = VulkanInstanceBuilder()
//       .AppName("cvbar-render").RequireApiVersion(VK_API_VERSION_1_2).Build();
//
// Move-only; destroying it destroys the VkInstance (destroy devices first).
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <string>
#include <vector>

#include "client/gpu/vulkan_handle.h"
#include "server/base/status.h"

namespace cvbar {

class VulkanInstance {
 public:
  VulkanInstance() = default;
  VulkanInstance(VulkanInstance&& other) noexcept = default;
  // The messenger goes before its instance (MoveAssignByRebuild).
  VulkanInstance& operator=(VulkanInstance&& other) noexcept {
    return MoveAssignByRebuild(*this, std::move(other));
  }

  VkInstance handle() const { return instance_.get(); }
  uint32_t api_version() const { return api_version_; }
  bool validation_enabled() const { return static_cast<bool>(messenger_); }
  // True when `name` was enabled (Extensions(), or debug utils for validation).
  bool has_extension(const char* name) const;
  // ERROR-severity messages of every validating instance of this process
  // so far (0 without validation).
  static uint64_t validation_errors();

 private:
  friend class VulkanInstanceBuilder;
  VkOwned<VkInstance, vkDestroyInstance> instance_;
  VkOwned<VkDebugUtilsMessengerEXT, DestroyDebugMessenger> messenger_;  // destroyed first
  uint32_t api_version_ = 0;
  std::vector<std::string> extensions_;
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
  // Validation as CVBAR_VK_VALIDATION=strict (above); implies RequestValidation.
  VulkanInstanceBuilder& RequireValidation(bool require);
  // Instance extensions to enable (a window's surface extensions); Build()
  // fails with kUnavailable naming the first one the loader lacks.
  VulkanInstanceBuilder& Extensions(std::vector<const char*> names);

  // kUnavailable when no Vulkan loader/driver answers ("no Vulkan driver:
  // vkCreateInstance: VK_ERROR_INCOMPATIBLE_DRIVER"), kFailedPrecondition
  // when the loader is older than the required version or required
  // validation is not installed ("CVBAR_VK_VALIDATION=strict:
  // VK_LAYER_KHRONOS_validation is not installed (Debian: vulkan-validationlayers)").
  Result<VulkanInstance> Build() const;

 private:
  std::string app_name_ = "cvbar";
  uint32_t api_version_ = VK_API_VERSION_1_2;
  bool validation_ = false;
  bool strict_ = false;
  std::vector<const char*> extensions_;
};

}  // namespace cvbar
