// DisplaySink: cvbar-render's --sink display -- every output (eye or
// projector) on a real display through a Vulkan swapchain, written straight
// by the last output stage (the warp; render_stage.h), never read back.
//
// Life cycle, in the composition's order:
//   Open()            the windows (X11, Wayland, or direct-mode displays),
//                     before any Vulkan object, so a missing X server is a
//                     one-line error before the volume is read;
//   InstanceExtensions() / CreateSurfaces()   what the renderer's instance
//                     needs and the hook it calls (RendererOptions);
//   Attach(device)    the swapchains; then VolumeRenderer::SetPresenter(sink).
// Per frame the renderer calls Acquire / RenderedSemaphores / Present
// (FramePresenter); the frame loop polls the windows (PollWindows: a closed
// window ends the run, a resized one gets a new swapchain) and collects the
// present times (WaitShown).
//
// Present time of a frame, best source first: VK_KHR_present_wait (the
// driver says when the image was shown), the X server's Present
// CompleteNotify (its ust: the vblank the image went out on), else the
// moment vkQueuePresentKHR returned (Mesa's software WSI, lavapipe on X,
// puts the image into the window at once: no Present events come, which the
// sink notices at the first frame). Output 0 is the timing reference.
//
// HoldPresentUntil(t) makes the next present wait until t: a frame that is
// to be shown at a display time (frame lock, or a display without vblank
// where the pacer keeps a virtual refresh) is not shown early.
//
// Destroy it before the renderer (surfaces and swapchains belong to the
// renderer's instance and device).
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "client/display/direct_display.h"
#include "client/display/display_window.h"
#include "client/display/swapchain.h"
#include "client/gpu/vulkan_device.h"
#include "client/gpu/vulkan_handle.h"
#include "client/render/output_sink.h"
#include "client/render/volume_renderer.h"
#include "server/base/status.h"

namespace cvbar {

// One output: where, and in which present mode.
struct DisplayOutput {
  WindowPlacement placement;
  PresentMode mode = PresentMode::kFifo;
};

struct DisplaySinkOptions {
  DisplayBackend backend = DisplayBackend::kX11;
  DirectDisplayOptions direct;  // kDirect: how the displays are taken
  // Join the driver's present barrier where it has one (VK_NV_present_barrier;
  // --swap-barrier asks for it).
  bool present_barrier = false;
  std::vector<DisplayOutput> outputs;  // one per viewport, in viewport order
  // An acquire that finds no image for this long polls the windows and tries
  // again; after give_up_ms in all it is an error (a display that stopped).
  int acquire_poll_ms = 100;
  int give_up_ms = 5000;
};

// Where a present time came from.
enum class PresentClock { kPresentWait, kWindowSystem, kQueuePresent };
const char* PresentClockName(PresentClock clock);  // "present-wait", "x11-present", "queue-present"

struct PresentedFrame {
  uint64_t frame_index = 0;
  int64_t queued_ns = 0;  // vkQueuePresentKHR returned
  int64_t shown_ns = 0;   // reached the screen (the best source's time)
  uint64_t msc = 0;       // the display's vblank counter then (X11), else 0
  bool skipped = false;   // replaced before it was shown (MAILBOX/IMMEDIATE)
  PresentClock clock = PresentClock::kQueuePresent;
  uint64_t present_id = 0;  // VK_KHR_present_id of output 0's present
};

class DisplaySink final : public OutputSink, public FramePresenter {
 public:
  // Opens one window per options.outputs. Errors: the window system's
  // (kUnavailable "cannot open X display ..."), a bad placement.
  static Result<std::unique_ptr<DisplaySink>> Open(const DisplaySinkOptions& options);
  ~DisplaySink() override;

  std::vector<const char*> InstanceExtensions() const;
  // The surfaces, owned by the sink (RendererOptions::make_surfaces).
  Result<std::vector<VkSurfaceKHR>> CreateSurfaces(VkInstance instance, VkPhysicalDevice physical);
  // The swapchains, one per window at its size, on the renderer's device.
  Status Attach(const VulkanDevice& device);

  // OutputSink: nothing to write (the renderer presents).
  Status Consume(const StereoFrame&, int, const RgbaImageView&) override { return OkStatus(); }

  // FramePresenter. Acquire is kCancelled when a window was closed while it
  // waited for an image (the frame loop then ends the run cleanly).
  Status FillPresentImages(std::vector<ViewportTarget>& targets) override;
  Status Acquire(std::vector<ViewportTarget>& targets, std::vector<VkSemaphore>* wait,
                 bool* changed) override;
  void RenderedSemaphores(const std::vector<ViewportTarget>& targets,
                          std::vector<VkSemaphore>* signal) override;
  Status Present(const StereoFrame& frame, const std::vector<ViewportTarget>& targets) override;

  // The windows' events since the last call, merged: close_requested when
  // any window was closed; a resize is handled here (the swapchain is
  // rebuilt at the next Acquire).
  WindowEvents PollWindows();
  // The present of frame `index` with its shown time, waiting at most
  // timeout_ns for it (kUnavailable when it never came: the time it was
  // queued is all there is, and `clock` says so). Frames before it that
  // nobody asked for are dropped.
  Result<PresentedFrame> WaitShown(uint64_t index, int64_t timeout_ns);
  // The next Present() waits until t_ns (CLOCK_MONOTONIC; at most 1 s
  // ahead); 0: at once.
  void HoldPresentUntil(int64_t t_ns) { hold_until_ns_ = t_ns; }
  // True when the present times are the display's (present wait, X
  // Present), so they fall on vblanks.
  bool clock_has_vblank() const { return clock() != PresentClock::kQueuePresent; }
  // The refresh period of output 0 when known (RandR), else 0.
  int64_t refresh_period_ns() const;
  // Where the present times come from.
  PresentClock clock() const;
  const DisplaySinkOptions& options() const { return options_; }
  const DisplayWindow& window(int output) const { return *windows_[output]; }

 private:
  explicit DisplaySink(DisplaySinkOptions options) : options_(std::move(options)) {}
  // Matches the window system's completions of output 0 to pending presents.
  void CollectCompletions();

  DisplaySinkOptions options_;
  std::vector<std::unique_ptr<DisplayWindow>> windows_;
  // After the windows: destroyed before them. Surfaces before swapchains.
  std::vector<VkOwned<VkSurfaceKHR, vkDestroySurfaceKHR>> surfaces_;
  std::vector<std::unique_ptr<Swapchain>> swapchains_;
  std::vector<Swapchain*> chains_;      // swapchains_, as PresentTogether takes them
  std::vector<uint64_t> generations_;   // swapchain generation the targets hold
  std::vector<uint32_t> acquired_;      // per output, this frame's image
  uint64_t presents_ = 0;               // present ids, from 1
  std::deque<PresentedFrame> pending_;  // presented, shown time not yet known (output 0)
  std::deque<PresentedFrame> shown_;    // shown time known, not yet taken
  // Window events polled inside the sink (WaitShown) and not yet handed
  // out: the next PollWindows() returns them, so a close that arrives while
  // the sink waits for a shown time still ends the run.
  WindowEvents held_events_;
  int64_t hold_until_ns_ = 0;
  bool window_clock_seen_ = false;    // an X Present completion arrived
  bool window_clock_absent_ = false;  // none came for the first frame: not this WSI
};

}  // namespace cvbar
