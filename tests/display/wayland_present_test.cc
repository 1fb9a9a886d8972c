// Frames through a Wayland window onto a compositor's output, end to end:
// a Vulkan instance with the window's InstanceExtensions, its surface on
// Mesa lavapipe (whose Wayland WSI hands frames over as wl_shm buffers), the
// surface's support, capabilities and formats, a swapchain made with raw
// Vulkan calls, one colour cleared into each image and presented, and a
// screenshot of weston's headless output (pixman renderer, weston_fixture.h)
// that must show that colour everywhere.
#include <gtest/gtest.h>
#include <vulkan/vulkan.h>

#include <algorithm>
#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "client/display/wayland_window.h"
#include "client/gpu/vulkan_check.h"
#include "client/gpu/vulkan_handle.h"
#include "client/gpu/vulkan_instance.h"
#include "tests/display/weston_fixture.h"

namespace cvbar {
namespace {

using testing_util::Weston;

#define ASSERT_VK(call)                                                                        \
  do {                                                                                         \
    const VkResult _r = (call);                                                                \
    ASSERT_EQ(_r, VK_SUCCESS) << #call << ": " << (VkResultName(_r) ? VkResultName(_r) : "?"); \
  } while (0)

// Lavapipe when present: a GPU driver's Wayland WSI wants linux-dmabuf, which
// weston's headless backend with pixman does not offer.
VkPhysicalDevice PickDevice(VkInstance instance) {
  uint32_t n = 0;
  vkEnumeratePhysicalDevices(instance, &n, nullptr);
  std::vector<VkPhysicalDevice> devices(n);
  vkEnumeratePhysicalDevices(instance, &n, devices.data());
  for (VkPhysicalDevice d : devices) {
    VkPhysicalDeviceProperties p;
    vkGetPhysicalDeviceProperties(d, &p);
    if (p.deviceType == VK_PHYSICAL_DEVICE_TYPE_CPU) return d;
  }
  return devices.empty() ? VK_NULL_HANDLE : devices[0];
}

// One image layout transition of a whole colour image.
void Barrier(VkCommandBuffer cmd, VkImage image, VkImageLayout from, VkImageLayout to,
             VkAccessFlags src, VkAccessFlags dst) {
  VkImageMemoryBarrier b{};
  b.sType = VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER;
  b.srcAccessMask = src;
  b.dstAccessMask = dst;
  b.oldLayout = from;
  b.newLayout = to;
  b.srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
  b.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
  b.image = image;
  b.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
  vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_ALL_COMMANDS_BIT, VK_PIPELINE_STAGE_ALL_COMMANDS_BIT,
                       0, 0, nullptr, 0, nullptr, 1, &b);
}

TEST(WaylandPresent, AClearedImageReachesTheCompositorsOutput) {
  constexpr int kWidth = 640, kHeight = 480;
  Weston weston({.width = kWidth, .height = kHeight});
  ASSERT_TRUE(weston.ok()) << weston.error();
  WindowPlacement placement;
  placement.screen = "headless";  // fullscreen: the window covers the screenshot
  Result<std::unique_ptr<DisplayWindow>> opened = OpenWaylandWindow(placement);
  ASSERT_TRUE(opened.ok()) << opened.status().ToString();
  DisplayWindow& window = **opened;

  Result<VulkanInstance> instance = VulkanInstanceBuilder()
                                        .AppName("cvbar-wayland-present-test")
                                        .Extensions(window.InstanceExtensions())
                                        .Build();
  ASSERT_TRUE(instance.ok()) << instance.status().ToString();
  const VkInstance vk = instance->handle();
  const VkPhysicalDevice physical = PickDevice(vk);
  ASSERT_NE(physical, VK_NULL_HANDLE) << "no Vulkan device";

  VkOwned<VkSurfaceKHR, vkDestroySurfaceKHR> surface;
  Status made = window.CreateSurface(vk, physical, surface.Receive(vk));
  ASSERT_TRUE(made.ok()) << made.ToString();

  // A queue family that can clear images (graphics or compute) and present.
  uint32_t families = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(physical, &families, nullptr);
  std::vector<VkQueueFamilyProperties> props(families);
  vkGetPhysicalDeviceQueueFamilyProperties(physical, &families, props.data());
  uint32_t family = UINT32_MAX;
  for (uint32_t i = 0; i < families && family == UINT32_MAX; ++i) {
    VkBool32 present = VK_FALSE;
    ASSERT_VK(vkGetPhysicalDeviceSurfaceSupportKHR(physical, i, surface.get(), &present));
    if (present && (props[i].queueFlags & (VK_QUEUE_GRAPHICS_BIT | VK_QUEUE_COMPUTE_BIT)))
      family = i;
  }
  ASSERT_NE(family, UINT32_MAX) << "no queue family presents to the Wayland surface";

  VkSurfaceCapabilitiesKHR caps;
  ASSERT_VK(vkGetPhysicalDeviceSurfaceCapabilitiesKHR(physical, surface.get(), &caps));
  ASSERT_TRUE(caps.supportedUsageFlags & VK_IMAGE_USAGE_TRANSFER_DST_BIT);
  // Wayland leaves the size to the swapchain (0xFFFFFFFF): the window's.
  VkExtent2D extent = caps.currentExtent;
  if (extent.width == UINT32_MAX) {
    extent = {static_cast<uint32_t>(window.placement().width),
              static_cast<uint32_t>(window.placement().height)};
  }
  EXPECT_EQ(extent.width, static_cast<uint32_t>(kWidth));
  EXPECT_EQ(extent.height, static_cast<uint32_t>(kHeight));

  uint32_t format_count = 0;
  ASSERT_VK(vkGetPhysicalDeviceSurfaceFormatsKHR(physical, surface.get(), &format_count, nullptr));
  std::vector<VkSurfaceFormatKHR> formats(format_count);
  ASSERT_VK(
      vkGetPhysicalDeviceSurfaceFormatsKHR(physical, surface.get(), &format_count, formats.data()));
  // UNORM, so the cleared values land unchanged (an sRGB format would encode them).
  auto unorm = std::find_if(formats.begin(), formats.end(), [](const VkSurfaceFormatKHR& f) {
    return f.format == VK_FORMAT_B8G8R8A8_UNORM || f.format == VK_FORMAT_R8G8B8A8_UNORM;
  });
  ASSERT_NE(unorm, formats.end()) << format_count << " surface formats, no 8-bit UNORM one";

  const float priority = 1.0f;
  VkDeviceQueueCreateInfo queue_info{};
  queue_info.sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO;
  queue_info.queueFamilyIndex = family;
  queue_info.queueCount = 1;
  queue_info.pQueuePriorities = &priority;
  const char* swapchain_ext = VK_KHR_SWAPCHAIN_EXTENSION_NAME;
  VkDeviceCreateInfo device_info{};
  device_info.sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO;
  device_info.queueCreateInfoCount = 1;
  device_info.pQueueCreateInfos = &queue_info;
  device_info.enabledExtensionCount = 1;
  device_info.ppEnabledExtensionNames = &swapchain_ext;
  VkOwned<VkDevice, vkDestroyDevice> device;
  ASSERT_VK(vkCreateDevice(physical, &device_info, nullptr, device.Receive()));
  const VkDevice dev = device.get();
  VkQueue queue;
  vkGetDeviceQueue(dev, family, 0, &queue);

  VkSwapchainCreateInfoKHR sc{};
  sc.sType = VK_STRUCTURE_TYPE_SWAPCHAIN_CREATE_INFO_KHR;
  sc.surface = surface.get();
  sc.minImageCount = std::max(caps.minImageCount, 2u);
  if (caps.maxImageCount != 0) sc.minImageCount = std::min(sc.minImageCount, caps.maxImageCount);
  sc.imageFormat = unorm->format;
  sc.imageColorSpace = unorm->colorSpace;
  sc.imageExtent = extent;
  sc.imageArrayLayers = 1;
  sc.imageUsage = VK_IMAGE_USAGE_TRANSFER_DST_BIT;
  sc.imageSharingMode = VK_SHARING_MODE_EXCLUSIVE;
  sc.preTransform = caps.currentTransform;
  sc.compositeAlpha = (caps.supportedCompositeAlpha & VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR)
                          ? VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR
                          : VK_COMPOSITE_ALPHA_INHERIT_BIT_KHR;
  sc.presentMode = VK_PRESENT_MODE_FIFO_KHR;  // always supported
  sc.clipped = VK_TRUE;
  VkOwned<VkSwapchainKHR, vkDestroySwapchainKHR> swapchain;
  ASSERT_VK(vkCreateSwapchainKHR(dev, &sc, nullptr, swapchain.Receive(dev)));
  uint32_t image_count = 0;
  ASSERT_VK(vkGetSwapchainImagesKHR(dev, swapchain.get(), &image_count, nullptr));
  std::vector<VkImage> images(image_count);
  ASSERT_VK(vkGetSwapchainImagesKHR(dev, swapchain.get(), &image_count, images.data()));

  VkCommandPoolCreateInfo pool_info{};
  pool_info.sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO;
  pool_info.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  pool_info.queueFamilyIndex = family;
  VkOwned<VkCommandPool, vkDestroyCommandPool> pool;
  ASSERT_VK(vkCreateCommandPool(dev, &pool_info, nullptr, pool.Receive(dev)));
  VkCommandBufferAllocateInfo alloc{};
  alloc.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO;
  alloc.commandPool = pool.get();
  alloc.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  alloc.commandBufferCount = 1;
  VkCommandBuffer cmd;
  ASSERT_VK(vkAllocateCommandBuffers(dev, &alloc, &cmd));
  VkFenceCreateInfo fence_info{};
  fence_info.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO;
  VkOwned<VkFence, vkDestroyFence> fence;
  ASSERT_VK(vkCreateFence(dev, &fence_info, nullptr, fence.Receive(dev)));

  // (255, 128, 64) in 8 bits: 0.5 and 0.25 of 255 round to 128 and 64.
  const VkClearColorValue colour = {{1.0f, 0.5f, 0.25f, 1.0f}};
  const VkImageSubresourceRange whole = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
  for (uint32_t frame = 0; frame < image_count + 1; ++frame) {
    uint32_t index = 0;
    const VkResult acquired = vkAcquireNextImageKHR(dev, swapchain.get(), UINT64_MAX,
                                                    VK_NULL_HANDLE, fence.get(), &index);
    ASSERT_TRUE(acquired == VK_SUCCESS || acquired == VK_SUBOPTIMAL_KHR) << VkResultName(acquired);
    ASSERT_VK(vkWaitForFences(dev, 1, fence.address(), VK_TRUE, UINT64_MAX));
    ASSERT_VK(vkResetFences(dev, 1, fence.address()));

    VkCommandBufferBeginInfo begin{};
    begin.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO;
    begin.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
    ASSERT_VK(vkBeginCommandBuffer(cmd, &begin));
    Barrier(cmd, images[index], VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0,
            VK_ACCESS_TRANSFER_WRITE_BIT);
    vkCmdClearColorImage(cmd, images[index], VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, &colour, 1,
                         &whole);
    Barrier(cmd, images[index], VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
            VK_IMAGE_LAYOUT_PRESENT_SRC_KHR, VK_ACCESS_TRANSFER_WRITE_BIT, 0);
    ASSERT_VK(vkEndCommandBuffer(cmd));
    VkSubmitInfo submit{};
    submit.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO;
    submit.commandBufferCount = 1;
    submit.pCommandBuffers = &cmd;
    ASSERT_VK(vkQueueSubmit(queue, 1, &submit, fence.get()));
    ASSERT_VK(vkWaitForFences(dev, 1, fence.address(), VK_TRUE, UINT64_MAX));
    ASSERT_VK(vkResetFences(dev, 1, fence.address()));

    VkPresentInfoKHR present{};
    present.sType = VK_STRUCTURE_TYPE_PRESENT_INFO_KHR;
    present.swapchainCount = 1;
    present.pSwapchains = swapchain.address();
    present.pImageIndices = &index;
    const VkResult shown = vkQueuePresentKHR(queue, &present);
    ASSERT_TRUE(shown == VK_SUCCESS || shown == VK_SUBOPTIMAL_KHR) << VkResultName(shown);
    WindowEvents e = window.Poll();
    ASSERT_FALSE(e.lost || e.close_requested) << e.why;
  }
  ASSERT_VK(vkQueueWaitIdle(queue));

  std::string out;
  const std::string png = weston.Screenshot(&out);
  ASSERT_FALSE(png.empty()) << "weston-screenshooter wrote nothing: " << out << "\n"
                            << weston.log();
  const cv::Mat shot = cv::imread(png, cv::IMREAD_COLOR);
  ASSERT_EQ(shot.cols, kWidth);
  ASSERT_EQ(shot.rows, kHeight);
  cv::Mat match;
  cv::inRange(shot, cv::Scalar(62, 126, 253), cv::Scalar(66, 130, 255), match);  // BGR, +-2
  const cv::Vec3b centre = shot.at<cv::Vec3b>(kHeight / 2, kWidth / 2);
  EXPECT_EQ(cv::countNonZero(match), kWidth * kHeight)
      << "centre pixel BGR " << int(centre[0]) << "," << int(centre[1]) << "," << int(centre[2]);
  vkFreeCommandBuffers(dev, pool.get(), 1, &cmd);
}

}  // namespace
}  // namespace cvbar
