#include "client/gpu/vulkan_instance.h"

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <string_view>
#include <vector>

#include "client/gpu/vulkan_check.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

constexpr const char* kValidationLayer = "VK_LAYER_KHRONOS_validation";

// Process-wide, as the layer's callbacks may come from any thread that
// calls Vulkan; trivially destructible, so the exit check can read it.
std::atomic<uint64_t> g_validation_errors{0};

VKAPI_ATTR VkBool32 VKAPI_CALL DebugCallback(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                             VkDebugUtilsMessageTypeFlagsEXT,
                                             const VkDebugUtilsMessengerCallbackDataEXT* data,
                                             void*) {
  // The loader ends its messages with a newline; the log line has its own.
  std::string_view m = data->pMessage != nullptr ? data->pMessage : "";
  while (!m.empty() && m.back() == '\n') m.remove_suffix(1);
  const int n = static_cast<int>(m.size());
  if (severity & VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT) {
    g_validation_errors.fetch_add(1, std::memory_order_relaxed);
    CVBAR_LOG(kError, "vulkan", "%.*s", n, m.data());
  } else {
    CVBAR_LOG(kWarn, "vulkan", "%.*s", n, m.data());
  }
  return VK_FALSE;
}

// Strict validation: an atexit check, so any binary (a test, cvbar-render)
// that saw a validation error ends with status 1 whatever main returned.
// _Exit, as exit() may not be called again from an atexit handler.
void ExitOnValidationErrors() {
  const uint64_t n = g_validation_errors.load();
  if (n == 0) return;
  std::fprintf(stderr, "cvbar: %llu Vulkan validation error%s (CVBAR_VK_VALIDATION=strict)\n",
               (unsigned long long)n, n == 1 ? "" : "s");
  std::fflush(nullptr);
  std::_Exit(1);
}

bool HasLayer(const char* name) {
  uint32_t count = 0;
  if (vkEnumerateInstanceLayerProperties(&count, nullptr) != VK_SUCCESS) return false;
  std::vector<VkLayerProperties> layers(count);
  if (vkEnumerateInstanceLayerProperties(&count, layers.data()) != VK_SUCCESS) return false;
  for (const auto& l : layers)
    if (std::strcmp(l.layerName, name) == 0) return true;
  return false;
}

}  // namespace

uint64_t VulkanInstance::validation_errors() { return g_validation_errors.load(); }

VulkanInstanceBuilder::VulkanInstanceBuilder() {
  const char* env = std::getenv("CVBAR_VK_VALIDATION");
  strict_ = env != nullptr && std::strcmp(env, "strict") == 0;
  validation_ = strict_ || (env != nullptr && std::strcmp(env, "1") == 0);
}

VulkanInstanceBuilder& VulkanInstanceBuilder::AppName(std::string name) {
  app_name_ = std::move(name);
  return *this;
}

VulkanInstanceBuilder& VulkanInstanceBuilder::RequireApiVersion(uint32_t version) {
  api_version_ = version;
  return *this;
}

VulkanInstanceBuilder& VulkanInstanceBuilder::RequestValidation(bool enable) {
  validation_ = enable;
  if (!enable) strict_ = false;
  return *this;
}

VulkanInstanceBuilder& VulkanInstanceBuilder::RequireValidation(bool require) {
  strict_ = require;
  if (require) validation_ = true;
  return *this;
}

VulkanInstanceBuilder& VulkanInstanceBuilder::Extensions(std::vector<const char*> names) {
  extensions_ = std::move(names);
  return *this;
}

bool VulkanInstance::has_extension(const char* name) const {
  return std::find(extensions_.begin(), extensions_.end(), name) != extensions_.end();
}

Result<VulkanInstance> VulkanInstanceBuilder::Build() const {
  uint32_t loader_version = VK_API_VERSION_1_0;
  if (vkEnumerateInstanceVersion(&loader_version) != VK_SUCCESS)
    loader_version = VK_API_VERSION_1_0;
  if (loader_version < api_version_) {
    return FailedPrecondition("Vulkan loader offers " +
                              std::to_string(VK_API_VERSION_MAJOR(loader_version)) + "." +
                              std::to_string(VK_API_VERSION_MINOR(loader_version)) + ", need " +
                              std::to_string(VK_API_VERSION_MAJOR(api_version_)) + "." +
                              std::to_string(VK_API_VERSION_MINOR(api_version_)));
  }

  bool validation = validation_;
  if (strict_ && !HasLayer(kValidationLayer)) {
    return FailedPrecondition(std::string("CVBAR_VK_VALIDATION=strict: ") + kValidationLayer +
                              " is not installed (Debian: vulkan-validationlayers)");
  }
  if (validation && !HasLayer(kValidationLayer)) {
    CVBAR_LOG(kWarn, "render", "CVBAR_VK_VALIDATION=1 but %s is not installed; running without",
              kValidationLayer);
    validation = false;
  }
  std::vector<const char*> layers;
  std::vector<const char*> extensions;
  if (validation) {
    layers.push_back(kValidationLayer);
    extensions.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
  }
  if (!extensions_.empty()) {
    uint32_t count = 0;
    CVBAR_VK_RETURN_IF_ERROR(vkEnumerateInstanceExtensionProperties(nullptr, &count, nullptr));
    std::vector<VkExtensionProperties> offered(count);
    CVBAR_VK_RETURN_IF_ERROR(
        vkEnumerateInstanceExtensionProperties(nullptr, &count, offered.data()));
    for (const char* name : extensions_) {
      const bool found = std::any_of(offered.begin(), offered.end(), [name](const auto& e) {
        return std::strcmp(e.extensionName, name) == 0;
      });
      if (!found) return Unavailable(std::string("the Vulkan loader has no ") + name);
      if (std::none_of(extensions.begin(), extensions.end(),
                       [name](const char* e) { return std::strcmp(e, name) == 0; }))
        extensions.push_back(name);
    }
  }

  VkApplicationInfo app{};

  app.sType = VK_STRUCTURE_TYPE_APPLICATION_INFO;
  app.pApplicationName = app_name_.c_str();
  app.applicationVersion = VK_MAKE_API_VERSION(0, 0, 1, 0);
  app.pEngineName = "cvbar";
  app.engineVersion = VK_MAKE_API_VERSION(0, 0, 1, 0);
  app.apiVersion = api_version_;

  VkInstanceCreateInfo info{};

  info.sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO;
  info.pApplicationInfo = &app;
  info.enabledLayerCount = static_cast<uint32_t>(layers.size());
  info.ppEnabledLayerNames = layers.data();
  info.enabledExtensionCount = static_cast<uint32_t>(extensions.size());
  info.ppEnabledExtensionNames = extensions.data();

  VulkanInstance instance;
  instance.api_version_ = api_version_;
  instance.extensions_.assign(extensions.begin(), extensions.end());
  VkResult r = vkCreateInstance(&info, nullptr, instance.instance_.Receive());
  if (r != VK_SUCCESS) {
    return Unavailable(std::string("no Vulkan driver: vkCreateInstance: ") +
                       (VkResultName(r) ? VkResultName(r) : "error"));
  }

  if (validation) {
    VkDebugUtilsMessengerCreateInfoEXT m{};
    m.sType = VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT;
    m.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                        VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
    m.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
                    VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                    VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT;
    m.pfnUserCallback = DebugCallback;
    auto create = reinterpret_cast<PFN_vkCreateDebugUtilsMessengerEXT>(
        vkGetInstanceProcAddr(instance.handle(), "vkCreateDebugUtilsMessengerEXT"));
    if (create) {
      CVBAR_VK_RETURN_IF_ERROR(
          create(instance.handle(), &m, nullptr, instance.messenger_.Receive(instance.handle())));
    }
    if (strict_ && !instance.messenger_) {
      return FailedPrecondition(
          "CVBAR_VK_VALIDATION=strict: no VK_EXT_debug_utils messenger to count errors with");
    }
    if (strict_) {
      static std::once_flag once;
      std::call_once(once, [] { std::atexit(ExitOnValidationErrors); });
    }
    CVBAR_LOG(kInfo, "render", "Vulkan validation enabled%s", strict_ ? " (strict)" : "");
  }
  return instance;
}

}  // namespace cvbar
