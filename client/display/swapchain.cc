// Swapchain creation, recreation, acquire and present (swapchain.h).
#include "client/display/swapchain.h"

#include <algorithm>

#include "client/gpu/vulkan_check.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

VkPresentModeKHR ToVk(PresentMode mode) {
  switch (mode) {
    case PresentMode::kFifo:
      return VK_PRESENT_MODE_FIFO_KHR;
    case PresentMode::kMailbox:
      return VK_PRESENT_MODE_MAILBOX_KHR;
    case PresentMode::kImmediate:
      return VK_PRESENT_MODE_IMMEDIATE_KHR;
  }
  return VK_PRESENT_MODE_FIFO_KHR;
}

const char* VkModeName(VkPresentModeKHR m) {
  switch (m) {
    case VK_PRESENT_MODE_FIFO_KHR:
      return "fifo";
    case VK_PRESENT_MODE_MAILBOX_KHR:
      return "mailbox";
    case VK_PRESENT_MODE_IMMEDIATE_KHR:
      return "immediate";
    case VK_PRESENT_MODE_FIFO_RELAXED_KHR:
      return "fifo-relaxed";
    default:
      return "other";
  }
}

}  // namespace

const char* PresentModeName(PresentMode mode) { return VkModeName(ToVk(mode)); }

Result<PresentMode> ParsePresentMode(const std::string& text) {
  if (text == "fifo") return PresentMode::kFifo;
  if (text == "mailbox") return PresentMode::kMailbox;
  if (text == "immediate") return PresentMode::kImmediate;
  return InvalidArgument("'" + text + "' is not fifo|mailbox|immediate");
}

Result<std::unique_ptr<Swapchain>> Swapchain::Create(const VulkanDevice& device,
                                                     VkSurfaceKHR surface, int width, int height,
                                                     PresentMode mode, bool present_barrier) {
  CVBAR_CHECK(device.has_extension(VK_KHR_SWAPCHAIN_EXTENSION_NAME));
  const VkPhysicalDevice p = device.physical();
  uint32_t n = 0;
  CVBAR_VK_RETURN_IF_ERROR(vkGetPhysicalDeviceSurfacePresentModesKHR(p, surface, &n, nullptr));
  std::vector<VkPresentModeKHR> modes(n);
  CVBAR_VK_RETURN_IF_ERROR(vkGetPhysicalDeviceSurfacePresentModesKHR(p, surface, &n, modes.data()));
  if (std::find(modes.begin(), modes.end(), ToVk(mode)) == modes.end()) {
    std::string offered;
    for (VkPresentModeKHR m : modes)
      offered += (offered.empty() ? "" : ", ") + std::string(VkModeName(m));
    return Unavailable(std::string("present mode ") + PresentModeName(mode) +
                       " is not offered by " + device.name() +
                       " for this window (offered: " + offered + ")");
  }
  std::unique_ptr<Swapchain> s(new Swapchain(device, surface, mode));
  s->present_id_ = device.has_extension(VK_KHR_PRESENT_ID_EXTENSION_NAME);
  s->present_wait_ = device.has_extension(VK_KHR_PRESENT_WAIT_EXTENSION_NAME);
  s->present_barrier_ =
      present_barrier && device.has_extension(VK_NV_PRESENT_BARRIER_EXTENSION_NAME);
  if (s->present_wait_) {
    s->wait_for_present_ = reinterpret_cast<PFN_vkWaitForPresentKHR>(
        vkGetDeviceProcAddr(device.handle(), "vkWaitForPresentKHR"));
    s->present_wait_ = s->wait_for_present_ != nullptr;
  }
  VkSemaphoreCreateInfo si{};
  si.sType = VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO;
  CVBAR_VK_RETURN_IF_ERROR(
      vkCreateSemaphore(device.handle(), &si, nullptr, s->acquired_.Receive(device.handle())));
  CVBAR_RETURN_IF_ERROR(s->Build(width, height));
  return s;
}

Swapchain::~Swapchain() { device_.WaitIdle(); }

Status Swapchain::Build(int width, int height) {
  const VkPhysicalDevice p = device_.physical();
  const VkDevice dev = device_.handle();
  VkSurfaceCapabilitiesKHR caps;
  const VkResult cr = vkGetPhysicalDeviceSurfaceCapabilitiesKHR(p, surface_, &caps);
  if (cr == VK_ERROR_SURFACE_LOST_KHR) return Unavailable("the window's surface was lost");
  CVBAR_VK_RETURN_IF_ERROR(cr);
  if ((caps.supportedUsageFlags & VK_IMAGE_USAGE_STORAGE_BIT) == 0)
    return Unavailable(device_.name() +
                       " cannot write swapchain images from a compute shader "
                       "(no VK_IMAGE_USAGE_STORAGE_BIT for this surface)");
  uint32_t n = 0;
  CVBAR_VK_RETURN_IF_ERROR(vkGetPhysicalDeviceSurfaceFormatsKHR(p, surface_, &n, nullptr));
  std::vector<VkSurfaceFormatKHR> formats(n);
  CVBAR_VK_RETURN_IF_ERROR(vkGetPhysicalDeviceSurfaceFormatsKHR(p, surface_, &n, formats.data()));
  format_ = VK_FORMAT_UNDEFINED;
  VkColorSpaceKHR space = VK_COLOR_SPACE_SRGB_NONLINEAR_KHR;
  for (const VkSurfaceFormatKHR& f : formats) {
    if (f.format != VK_FORMAT_B8G8R8A8_UNORM && f.format != VK_FORMAT_R8G8B8A8_UNORM) continue;
    VkFormatProperties fp;
    vkGetPhysicalDeviceFormatProperties(p, f.format, &fp);
    if ((fp.optimalTilingFeatures & VK_FORMAT_FEATURE_STORAGE_IMAGE_BIT) == 0) continue;
    format_ = f.format;
    space = f.colorSpace;
    break;
  }
  if (format_ == VK_FORMAT_UNDEFINED)
    return Unavailable("the window offers no B8G8R8A8_UNORM or R8G8B8A8_UNORM format that " +
                       device_.name() + " can write from a compute shader");
  extent_ = caps.currentExtent;
  if (extent_.width == UINT32_MAX) {  // the surface takes the swapchain's size
    extent_.width =
        std::clamp(uint32_t(width), caps.minImageExtent.width, caps.maxImageExtent.width);
    extent_.height =
        std::clamp(uint32_t(height), caps.minImageExtent.height, caps.maxImageExtent.height);
  }
  if (extent_.width == 0 || extent_.height == 0)
    return Unavailable("the window has no area (minimised or unmapped)");
  // FIFO: one image shown, one queued, one being written.
  uint32_t count = std::max(caps.minImageCount, 3u);
  if (caps.maxImageCount > 0) count = std::min(count, caps.maxImageCount);

  VkSwapchainPresentBarrierCreateInfoNV barrier{};
  barrier.sType = VK_STRUCTURE_TYPE_SWAPCHAIN_PRESENT_BARRIER_CREATE_INFO_NV;
  barrier.presentBarrierEnable = VK_TRUE;
  VkSwapchainCreateInfoKHR info{};
  info.sType = VK_STRUCTURE_TYPE_SWAPCHAIN_CREATE_INFO_KHR;
  if (present_barrier_) info.pNext = &barrier;
  info.surface = surface_;
  info.minImageCount = count;
  info.imageFormat = format_;
  info.imageColorSpace = space;
  info.imageExtent = extent_;
  info.imageArrayLayers = 1;
  info.imageUsage = VK_IMAGE_USAGE_STORAGE_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT;
  info.imageSharingMode = VK_SHARING_MODE_EXCLUSIVE;
  info.preTransform = caps.currentTransform;
  info.compositeAlpha = (caps.supportedCompositeAlpha & VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR)
                            ? VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR
                            : VkCompositeAlphaFlagBitsKHR(caps.supportedCompositeAlpha &
                                                          -caps.supportedCompositeAlpha);
  info.presentMode = ToVk(mode_);
  info.clipped = VK_TRUE;
  info.oldSwapchain = swapchain_.get();
  VkSwapchainKHR made = VK_NULL_HANDLE;
  const VkResult r = vkCreateSwapchainKHR(dev, &info, nullptr, &made);
  if (r == VK_ERROR_SURFACE_LOST_KHR) return Unavailable("the window's surface was lost");
  CVBAR_VK_RETURN_IF_ERROR(r);
  views_.clear();
  swapchain_ = VkOwned<VkSwapchainKHR, vkDestroySwapchainKHR>(dev, made);  // frees the old one

  CVBAR_VK_RETURN_IF_ERROR(vkGetSwapchainImagesKHR(dev, made, &count, nullptr));
  std::vector<VkImage> images(count);
  CVBAR_VK_RETURN_IF_ERROR(vkGetSwapchainImagesKHR(dev, made, &count, images.data()));
  images_.assign(count, {});
  views_.resize(count);
  rendered_.resize(count);
  for (uint32_t i = 0; i < count; ++i) {
    VkImageViewCreateInfo vi{};
    vi.sType = VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO;
    vi.image = images[i];
    vi.viewType = VK_IMAGE_VIEW_TYPE_2D;
    vi.format = format_;
    vi.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
    CVBAR_VK_RETURN_IF_ERROR(vkCreateImageView(dev, &vi, nullptr, views_[i].Receive(dev)));
    images_[i] = {images[i], views_[i].get()};
    if (!rendered_[i]) {
      VkSemaphoreCreateInfo si{};
      si.sType = VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO;
      CVBAR_VK_RETURN_IF_ERROR(vkCreateSemaphore(dev, &si, nullptr, rendered_[i].Receive(dev)));
    }
  }
  stale_ = false;
  ++generation_;
  CVBAR_LOG(kInfo, "display", "swapchain %ux%u, %u images, %s, %s%s", extent_.width, extent_.height,
            count, format_ == VK_FORMAT_B8G8R8A8_UNORM ? "B8G8R8A8_UNORM" : "R8G8B8A8_UNORM",
            PresentModeName(mode_), present_barrier_ ? ", NV present barrier" : "");
  return OkStatus();
}

Status Swapchain::Recreate(int width, int height) {
  device_.WaitIdle();
  return Build(width, height);
}

Result<uint32_t> Swapchain::Acquire(uint64_t timeout_ns) {
  for (int attempt = 0; attempt < 3; ++attempt) {
    if (stale_) CVBAR_RETURN_IF_ERROR(Recreate(width(), height()));
    uint32_t index = 0;
    const VkResult r = vkAcquireNextImageKHR(device_.handle(), swapchain_.get(), timeout_ns,
                                             acquired_.get(), VK_NULL_HANDLE, &index);
    if (r == VK_SUCCESS || r == VK_SUBOPTIMAL_KHR) {
      if (r == VK_SUBOPTIMAL_KHR) stale_ = true;  // shown once more, rebuilt next frame
      return index;
    }
    if (r == VK_ERROR_OUT_OF_DATE_KHR) {
      stale_ = true;
      continue;
    }
    if (r == VK_TIMEOUT || r == VK_NOT_READY)
      return Unavailable("no swapchain image within " + std::to_string(timeout_ns / 1000000) +
                         " ms");
    if (r == VK_ERROR_SURFACE_LOST_KHR) return Unavailable("the window's surface was lost");
    CVBAR_VK_RETURN_IF_ERROR(r);
  }
  return Unavailable("the swapchain stayed out of date after 3 rebuilds");
}

Status Swapchain::PresentTogether(const std::vector<Swapchain*>& chains,
                                  const std::vector<uint32_t>& indices, uint64_t present_id) {
  CVBAR_CHECK(!chains.empty() && chains.size() == indices.size());
  const size_t n = chains.size();
  std::vector<VkSwapchainKHR> handles(n);
  std::vector<VkSemaphore> waits(n);
  std::vector<uint64_t> ids(n, present_id);
  std::vector<VkResult> results(n, VK_SUCCESS);
  bool with_ids = present_id != 0;
  for (size_t i = 0; i < n; ++i) {
    handles[i] = chains[i]->swapchain_.get();
    waits[i] = chains[i]->rendered(indices[i]);
    with_ids = with_ids && chains[i]->present_id_;
  }
  VkPresentIdKHR id{};
  id.sType = VK_STRUCTURE_TYPE_PRESENT_ID_KHR;
  id.swapchainCount = static_cast<uint32_t>(n);
  id.pPresentIds = ids.data();
  VkPresentInfoKHR info{};
  info.sType = VK_STRUCTURE_TYPE_PRESENT_INFO_KHR;
  if (with_ids) info.pNext = &id;
  info.waitSemaphoreCount = static_cast<uint32_t>(n);
  info.pWaitSemaphores = waits.data();
  info.swapchainCount = static_cast<uint32_t>(n);
  info.pSwapchains = handles.data();
  info.pImageIndices = indices.data();
  info.pResults = results.data();
  const VkResult r = vkQueuePresentKHR(chains[0]->device_.queue(), &info);
  for (size_t i = 0; i < n; ++i) {
    // Out of date or suboptimal: shown or not, rebuilt before the next acquire.
    if (results[i] == VK_ERROR_OUT_OF_DATE_KHR || results[i] == VK_SUBOPTIMAL_KHR)
      chains[i]->stale_ = true;
    else if (results[i] == VK_ERROR_SURFACE_LOST_KHR)
      return Unavailable("output " + std::to_string(i) + ": the window's surface was lost");
    else if (results[i] != VK_SUCCESS)
      CVBAR_VK_RETURN_IF_ERROR(results[i]);
  }
  if (r != VK_SUCCESS && r != VK_SUBOPTIMAL_KHR && r != VK_ERROR_OUT_OF_DATE_KHR &&
      r != VK_ERROR_SURFACE_LOST_KHR)
    CVBAR_VK_RETURN_IF_ERROR(r);
  return OkStatus();
}

bool Swapchain::WaitForPresent(uint64_t id, uint64_t timeout_ns) const {
  if (!present_wait_ || id == 0) return false;
  return wait_for_present_(device_.handle(), swapchain_.get(), id, timeout_ns) == VK_SUCCESS;
}

}  // namespace cvbar
