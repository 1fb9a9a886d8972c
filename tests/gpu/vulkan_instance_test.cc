// VulkanInstanceBuilder's instance extensions (client/gpu/vulkan_instance.h):
// the window-system ones a display window asks for are enabled, and one the
// loader lacks fails Build() with a line naming what was asked.
#include "client/gpu/vulkan_instance.h"

#include <gtest/gtest.h>

namespace cvbar {
namespace {

TEST(VulkanInstance, EnablesTheExtensionsAskedFor) {
  Result<VulkanInstance> instance =
      VulkanInstanceBuilder()
          .Extensions({VK_KHR_SURFACE_EXTENSION_NAME, "VK_KHR_wayland_surface"})
          .Build();
  ASSERT_TRUE(instance.ok()) << instance.status().ToString();
  // Only an instance with VK_KHR_surface enabled resolves its functions.
  EXPECT_NE(vkGetInstanceProcAddr(instance->handle(), "vkCreateWaylandSurfaceKHR"), nullptr);
}

TEST(VulkanInstance, AnExtensionTheLoaderLacksIsNamed) {
  Result<VulkanInstance> instance =
      VulkanInstanceBuilder().Extensions({"VK_CVBAR_no_such_extension"}).Build();
  ASSERT_FALSE(instance.ok());
  EXPECT_EQ(instance.status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(instance.status().message(), "the Vulkan loader has no VK_CVBAR_no_such_extension");
}

}  // namespace
}  // namespace cvbar
