// Swapchain: the images one display output shows, on a VkSurfaceKHR.
//
// The images are UNORM RGBA-class (B8G8R8A8 or R8G8B8A8, whichever the
// surface offers first), so the bytes the renderer computes are the bytes
// shown -- the same a PNG of the frame holds -- and they carry STORAGE usage,
// so the renderer's last compute pass (the warp) writes straight into them
// with format-less image stores (no copy, no blit). One view per image.
//
// Per frame: Acquire() (with a timeout, never an unbounded wait; it signals
// acquired()), the renderer's submission waits on acquired() and signals
// rendered(index), then PresentTogether(). An out-of-date or suboptimal swapchain
// (a resized window) is recreated in place on the next Acquire (generation()
// grows, so the renderer re-binds the new images); a lost surface is
// kUnavailable "... surface lost", which the display sink answers by making
// a new surface.
//
// With VK_KHR_present_id each present carries the frame's id, and with
// VK_KHR_present_wait WaitForPresent(id) returns when the image reached the
// screen (the frame loop's present time where the driver has it). With
// VK_NV_present_barrier (NVIDIA, with frame-lock hardware or a swap group set
// up in the driver) a swapchain made with present_barrier joins the
// driver's present barrier, so the displays of all machines flip together.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "client/gpu/vulkan_device.h"
#include "client/gpu/vulkan_handle.h"
#include "server/base/status.h"

namespace cvbar {

enum class PresentMode { kFifo, kMailbox, kImmediate };
// "fifo", "mailbox", "immediate".
const char* PresentModeName(PresentMode mode);
// The names above; kInvalidArgument "'x' is not fifo|mailbox|immediate".
Result<PresentMode> ParsePresentMode(const std::string& text);

struct SwapchainImage {
  VkImage image = VK_NULL_HANDLE;  // owned by the swapchain
  VkImageView view = VK_NULL_HANDLE;
};

class Swapchain {
 public:
  // A swapchain of width x height (the surface's current extent wins where it
  // has one) in `mode`. kUnavailable naming the mode and the offered ones
  // when the surface does not offer it, or when it offers no UNORM RGBA
  // format with storage usage.
  static Result<std::unique_ptr<Swapchain>> Create(const VulkanDevice& device, VkSurfaceKHR surface,
                                                   int width, int height, PresentMode mode,
                                                   bool present_barrier = false);
  ~Swapchain();
  Swapchain(const Swapchain&) = delete;
  Swapchain& operator=(const Swapchain&) = delete;

  // Rebuilds for a new size (waits for the device to be idle).
  Status Recreate(int width, int height);

  // The next image to write. Waits at most timeout_ns; kDeadlineExceeded-like
  // kUnavailable "no swapchain image within N ms" after it (the caller polls
  // the window and tries again). Recreates an out-of-date swapchain first.
  Result<uint32_t> Acquire(uint64_t timeout_ns);
  // Queues image indices[i] of every chains[i] for display, in one
  // vkQueuePresentKHR so that outputs driven by one machine flip together,
  // each after its rendered() semaphore; present_id 0: none (with
  // VK_KHR_present_id on every chain, each carries it). A chain out of date
  // or suboptimal is rebuilt before its next acquire; a lost surface is
  // kUnavailable naming the output (its index in `chains`).
  static Status PresentTogether(const std::vector<Swapchain*>& chains,
                                const std::vector<uint32_t>& indices, uint64_t present_id);
  // Blocks until present `id` was shown, or timeout_ns; false on timeout or
  // without VK_KHR_present_wait.
  bool WaitForPresent(uint64_t id, uint64_t timeout_ns) const;
  bool has_present_wait() const { return present_wait_; }

  const std::vector<SwapchainImage>& images() const { return images_; }
  VkSemaphore acquired() const { return acquired_.get(); }
  VkSemaphore rendered(uint32_t index) const { return rendered_[index].get(); }
  VkFormat format() const { return format_; }
  int width() const { return static_cast<int>(extent_.width); }
  int height() const { return static_cast<int>(extent_.height); }
  PresentMode mode() const { return mode_; }
  // Grows by one each time the images change.
  uint64_t generation() const { return generation_; }

 private:
  Swapchain(const VulkanDevice& device, VkSurfaceKHR surface, PresentMode mode)
      : device_(device), surface_(surface), mode_(mode) {}
  Status Build(int width, int height);

  const VulkanDevice& device_;
  VkSurfaceKHR surface_;
  PresentMode mode_;
  VkFormat format_ = VK_FORMAT_UNDEFINED;
  VkExtent2D extent_{};
  VkOwned<VkSwapchainKHR, vkDestroySwapchainKHR> swapchain_;
  std::vector<SwapchainImage> images_;
  std::vector<VkOwned<VkImageView, vkDestroyImageView>> views_;
  std::vector<VkOwned<VkSemaphore, vkDestroySemaphore>> rendered_;  // per image
  VkOwned<VkSemaphore, vkDestroySemaphore> acquired_;
  bool stale_ = false;  // out of date or suboptimal: rebuild before the next acquire
  bool present_id_ = false, present_wait_ = false;
  bool present_barrier_ = false;
  PFN_vkWaitForPresentKHR wait_for_present_ = nullptr;
  uint64_t generation_ = 0;
};

}  // namespace cvbar
