// VkResult -> Status: how Vulkan failures become cvbar runtime errors.
//
// Every Vulkan call that can fail at run time (out of memory, device lost,
// missing feature) goes through CVBAR_VK_RETURN_IF_ERROR, which turns a
// non-success VkResult into a Status naming the call and the result code:
//   "vkCreateDevice: VK_ERROR_INITIALIZATION_FAILED"
#pragma once

#include <vulkan/vulkan.h>

#include <string>

#include "server/base/status.h"

namespace cvbar {

// "VK_ERROR_OUT_OF_DEVICE_MEMORY"; nullptr for codes it does not know.
const char* VkResultName(VkResult result);

// OK for VK_SUCCESS; otherwise kResourceExhausted for out-of-memory codes,
// kUnavailable for device loss, kInternal for the rest, with "<what>: <code>".
Status VkStatus(VkResult result, const char* what);

}  // namespace cvbar

#define CVBAR_VK_RETURN_IF_ERROR(call) CVBAR_RETURN_IF_ERROR(::cvbar::VkStatus((call), #call))
