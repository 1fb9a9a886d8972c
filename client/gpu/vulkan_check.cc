#include "client/gpu/vulkan_check.h"

#include <cstdio>
#include <cstring>
#include <string>

namespace cvbar {

const char* VkResultName(VkResult result) {
  switch (result) {
#define CVBAR_VK_CASE(x) \
  case x:                \
    return #x
    CVBAR_VK_CASE(VK_SUCCESS);
    CVBAR_VK_CASE(VK_NOT_READY);
    CVBAR_VK_CASE(VK_TIMEOUT);
    CVBAR_VK_CASE(VK_EVENT_SET);
    CVBAR_VK_CASE(VK_EVENT_RESET);
    CVBAR_VK_CASE(VK_INCOMPLETE);
    CVBAR_VK_CASE(VK_ERROR_OUT_OF_HOST_MEMORY);
    CVBAR_VK_CASE(VK_ERROR_OUT_OF_DEVICE_MEMORY);
    CVBAR_VK_CASE(VK_ERROR_INITIALIZATION_FAILED);
    CVBAR_VK_CASE(VK_ERROR_DEVICE_LOST);
    CVBAR_VK_CASE(VK_ERROR_MEMORY_MAP_FAILED);
    CVBAR_VK_CASE(VK_ERROR_LAYER_NOT_PRESENT);
    CVBAR_VK_CASE(VK_ERROR_EXTENSION_NOT_PRESENT);
    CVBAR_VK_CASE(VK_ERROR_FEATURE_NOT_PRESENT);
    CVBAR_VK_CASE(VK_ERROR_INCOMPATIBLE_DRIVER);
    CVBAR_VK_CASE(VK_ERROR_TOO_MANY_OBJECTS);
    CVBAR_VK_CASE(VK_ERROR_FORMAT_NOT_SUPPORTED);
    CVBAR_VK_CASE(VK_ERROR_FRAGMENTED_POOL);
    CVBAR_VK_CASE(VK_ERROR_UNKNOWN);
    CVBAR_VK_CASE(VK_ERROR_OUT_OF_POOL_MEMORY);
    CVBAR_VK_CASE(VK_ERROR_INVALID_EXTERNAL_HANDLE);
    CVBAR_VK_CASE(VK_ERROR_FRAGMENTATION);
    CVBAR_VK_CASE(VK_ERROR_INVALID_OPAQUE_CAPTURE_ADDRESS);
#undef CVBAR_VK_CASE
    default:
      return nullptr;
  }
}

Status VkStatus(VkResult result, const char* what) {
  if (result == VK_SUCCESS) return OkStatus();
  char code[32];
  const char* name = VkResultName(result);
  if (name == nullptr) {
    std::snprintf(code, sizeof(code), "VK_RESULT(%d)", static_cast<int>(result));
    name = code;
  }
  // Keep only the function name of the call expression: "vkCreateDevice(...)" -> "vkCreateDevice".
  std::string call(what);
  if (size_t paren = call.find('('); paren != std::string::npos) call.resize(paren);
  std::string message = call + ": " + name;
  switch (result) {
    case VK_ERROR_OUT_OF_HOST_MEMORY:
    case VK_ERROR_OUT_OF_DEVICE_MEMORY:
    case VK_ERROR_OUT_OF_POOL_MEMORY:
    case VK_ERROR_TOO_MANY_OBJECTS:
    case VK_ERROR_FRAGMENTED_POOL:
      return ResourceExhausted(std::move(message));
    case VK_ERROR_DEVICE_LOST:
      return Unavailable(std::move(message));
    default:
      return Internal(std::move(message));
  }
}

}  // namespace cvbar
