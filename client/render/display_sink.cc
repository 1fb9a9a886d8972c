// The display sink: windows, surfaces, swapchains, presents and their times
// (display_sink.h).
#include "client/render/display_sink.h"

#include <algorithm>
#include <chrono>
#include <thread>
#include <utility>

#include "client/display/open_window.h"
#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {

const char* PresentClockName(PresentClock clock) {
  switch (clock) {
    case PresentClock::kPresentWait:
      return "present-wait";
    case PresentClock::kWindowSystem:
      return "x11-present";
    case PresentClock::kQueuePresent:
      return "queue-present";
  }
  return "?";
}

Result<std::unique_ptr<DisplaySink>> DisplaySink::Open(const DisplaySinkOptions& options) {
  if (options.outputs.empty()) return InvalidArgument("display: no outputs");
  std::unique_ptr<DisplaySink> sink(new DisplaySink(options));
  for (size_t i = 0; i < options.outputs.size(); ++i) {
    Result<std::unique_ptr<DisplayWindow>> w =
        OpenDisplayWindow(options.backend, options.outputs[i].placement, options.direct);
    if (!w.ok())
      return Status(w.status().code(), "output " + std::to_string(i) + ": " + w.status().message());
    const WindowPlacement& p = (*w)->placement();
    CVBAR_LOG(kInfo, "display", "output %zu: %s window %dx%d at +%d+%d%s%s", i,
              DisplayBackendName(options.backend), p.width, p.height, p.x, p.y,
              p.screen.empty() ? "" : " on ", p.screen.c_str());
    sink->windows_.push_back(std::move(*w));
  }
  return sink;
}

DisplaySink::~DisplaySink() {
  swapchains_.clear();  // before their surfaces
  surfaces_.clear();    // before the windows
}

std::vector<const char*> DisplaySink::InstanceExtensions() const {
  return windows_.front()->InstanceExtensions();
}

Result<std::vector<VkSurfaceKHR>> DisplaySink::CreateSurfaces(VkInstance instance,
                                                              VkPhysicalDevice physical) {
  std::vector<VkSurfaceKHR> made;
  surfaces_.clear();
  for (size_t i = 0; i < windows_.size(); ++i) {
    VkSurfaceKHR surface = VK_NULL_HANDLE;
    Status s = windows_[i]->CreateSurface(instance, physical, &surface);
    if (!s.ok()) return Status(s.code(), "output " + std::to_string(i) + ": " + s.message());
    surfaces_.emplace_back(instance, surface);
    made.push_back(surface);
  }
  return made;
}

Status DisplaySink::Attach(const VulkanDevice& device) {
  CVBAR_CHECK(surfaces_.size() == windows_.size());
  swapchains_.clear();
  for (size_t i = 0; i < windows_.size(); ++i) {
    const WindowPlacement& p = windows_[i]->placement();
    Result<std::unique_ptr<Swapchain>> chain =
        Swapchain::Create(device, surfaces_[i].get(), p.width, p.height, options_.outputs[i].mode,
                          options_.present_barrier);
    if (!chain.ok())
      return Status(chain.status().code(),
                    "output " + std::to_string(i) + ": " + chain.status().message());
    swapchains_.push_back(std::move(*chain));
  }
  chains_.clear();
  for (const auto& chain : swapchains_) chains_.push_back(chain.get());
  generations_.assign(swapchains_.size(), 0);
  acquired_.assign(swapchains_.size(), 0);
  CVBAR_LOG(kInfo, "display", "present times from %s", PresentClockName(clock()));
  return OkStatus();
}

Status DisplaySink::FillPresentImages(std::vector<ViewportTarget>& targets) {
  if (targets.size() != swapchains_.size())
    return InvalidArgument("display: " + std::to_string(swapchains_.size()) + " windows for " +
                           std::to_string(targets.size()) + " outputs");
  for (size_t v = 0; v < targets.size(); ++v) {
    const Swapchain& chain = *swapchains_[v];
    targets[v].present.clear();
    for (const SwapchainImage& img : chain.images())
      targets[v].present.push_back({img.image, img.view, chain.width(), chain.height()});
    targets[v].present_index = -1;
    generations_[v] = chain.generation();
  }
  return OkStatus();
}

Status DisplaySink::Acquire(std::vector<ViewportTarget>& targets, std::vector<VkSemaphore>* wait,
                            bool* changed) {
  *changed = false;
  for (size_t v = 0; v < swapchains_.size(); ++v) {
    Swapchain& chain = *swapchains_[v];
    const int64_t give_up = MonotonicNowNs() + int64_t(options_.give_up_ms) * 1000000;
    for (;;) {
      Result<uint32_t> index = chain.Acquire(uint64_t(options_.acquire_poll_ms) * 1000000);
      if (index.ok()) {
        acquired_[v] = *index;
        break;
      }
      // A window that went away ends the run; a resize rebuilds the
      // swapchain (PollWindows), and the frame loop sees the events later.
      held_events_ = PollWindows();
      if (held_events_.lost)
        return Unavailable(held_events_.why.empty() ? "the display was lost" : held_events_.why);
      // Closed: not an error; the frame loop ends the run (kCancelled).
      if (held_events_.close_requested)
        return Status(StatusCode::kCancelled, "output " + std::to_string(v) + ": window closed");
      if (MonotonicNowNs() > give_up)
        return Unavailable("output " + std::to_string(v) + ": " + index.status().message() +
                           " (gave up after " + std::to_string(options_.give_up_ms) + " ms)");
    }
    if (chain.generation() != generations_[v]) *changed = true;
    wait->push_back(chain.acquired());
  }
  if (*changed) CVBAR_RETURN_IF_ERROR(FillPresentImages(targets));
  for (size_t v = 0; v < swapchains_.size(); ++v) targets[v].present_index = int(acquired_[v]);
  return OkStatus();
}

void DisplaySink::RenderedSemaphores(const std::vector<ViewportTarget>&,
                                     std::vector<VkSemaphore>* signal) {
  for (size_t v = 0; v < swapchains_.size(); ++v)
    signal->push_back(swapchains_[v]->rendered(acquired_[v]));
}

Status DisplaySink::Present(const StereoFrame& frame, const std::vector<ViewportTarget>&) {
  const int64_t hold = std::min(hold_until_ns_, MonotonicNowNs() + 1'000'000'000);
  hold_until_ns_ = 0;
  while (MonotonicNowNs() < hold)
    std::this_thread::sleep_for(
        std::chrono::nanoseconds(std::min<int64_t>(hold - MonotonicNowNs(), 1'000'000)));
  const uint64_t id = ++presents_;
  CVBAR_RETURN_IF_ERROR(Swapchain::PresentTogether(chains_, acquired_, id));
  PresentedFrame p;
  p.frame_index = frame.index;
  p.queued_ns = MonotonicNowNs();
  p.present_id = id;
  p.clock = clock();
  pending_.push_back(p);
  // Bounded: a window system that reports nothing keeps the last few only.
  while (pending_.size() > 64) pending_.pop_front();
  return OkStatus();
}

PresentClock DisplaySink::clock() const {
  if (!swapchains_.empty() && swapchains_[0]->has_present_wait()) return PresentClock::kPresentWait;
  if (windows_[0]->backend() == DisplayBackend::kX11 && !window_clock_absent_)
    return PresentClock::kWindowSystem;
  return PresentClock::kQueuePresent;
}

int64_t DisplaySink::refresh_period_ns() const { return windows_[0]->refresh_period_ns(); }

WindowEvents DisplaySink::PollWindows() {
  WindowEvents all = std::exchange(held_events_, WindowEvents{});
  for (size_t v = 0; v < windows_.size(); ++v) {
    const WindowEvents e = windows_[v]->Poll();
    all.close_requested |= e.close_requested;
    all.lost |= e.lost;
    if (e.resized) {
      all.resized = true;
      // Rebuilt at the next acquire: out of date from the driver's side, or
      // here for a driver that keeps presenting at the old size.
      const WindowPlacement& p = windows_[v]->placement();
      if (v < swapchains_.size() &&
          (p.width != swapchains_[v]->width() || p.height != swapchains_[v]->height())) {
        Status s = swapchains_[v]->Recreate(p.width, p.height);
        if (!s.ok()) {
          all.lost = true;
          all.why = "output " + std::to_string(v) + ": " + s.message();
        }
      }
    }
    if (all.why.empty() && !e.why.empty()) all.why = "output " + std::to_string(v) + ": " + e.why;
  }
  CollectCompletions();
  return all;
}

void DisplaySink::CollectCompletions() {
  if (clock() != PresentClock::kWindowSystem) return;
  for (const PresentCompletion& c : windows_[0]->TakePresentCompletions()) {
    window_clock_seen_ = true;
    if (pending_.empty()) break;  // a present of before this sink's (none expected)
    PresentedFrame p = pending_.front();
    pending_.pop_front();
    p.shown_ns = c.monotonic_ns;
    p.msc = c.msc;
    p.skipped = c.skipped;
    shown_.push_back(p);
    while (shown_.size() > 64) shown_.pop_front();
  }
}

Result<PresentedFrame> DisplaySink::WaitShown(uint64_t index, int64_t timeout_ns) {
  const int64_t deadline = MonotonicNowNs() + timeout_ns;
  for (;;) {
    while (!shown_.empty() && shown_.front().frame_index < index) shown_.pop_front();
    if (!shown_.empty() && shown_.front().frame_index == index) {
      PresentedFrame p = shown_.front();
      shown_.pop_front();
      return p;
    }
    while (!pending_.empty() && pending_.front().frame_index < index &&
           clock() != PresentClock::kWindowSystem)
      pending_.pop_front();
    auto it = std::find_if(pending_.begin(), pending_.end(),
                           [index](const PresentedFrame& p) { return p.frame_index == index; });
    if (it == pending_.end() && shown_.empty())
      return NotFound("frame " + std::to_string(index) + " was not presented");
    if (it != pending_.end() && clock() == PresentClock::kPresentWait) {
      const int64_t left = std::max<int64_t>(0, deadline - MonotonicNowNs());
      PresentedFrame p = *it;
      if (swapchains_[0]->WaitForPresent(p.present_id, uint64_t(left))) {
        p.shown_ns = MonotonicNowNs();
        pending_.erase(pending_.begin(), it + 1);
        return p;
      }
    }
    if (it != pending_.end() && clock() == PresentClock::kQueuePresent) {
      PresentedFrame p = *it;
      p.shown_ns = p.queued_ns;
      p.clock = PresentClock::kQueuePresent;
      pending_.erase(pending_.begin(), it + 1);
      return p;
    }
    // The X server sends no Present events for this WSI (software images):
    // the queue's time is all there is, from now on.
    if (clock() == PresentClock::kWindowSystem && !window_clock_seen_ && it != pending_.end() &&
        MonotonicNowNs() - it->queued_ns > 100'000'000) {
      window_clock_absent_ = true;
      CVBAR_LOG(kInfo, "display", "no X Present completions: present times from %s",
                PresentClockName(clock()));
      continue;
    }
    if (MonotonicNowNs() >= deadline) {
      return Unavailable("frame " + std::to_string(index) + ": no present time within " +
                         std::to_string(timeout_ns / 1000000) + " ms");
    }
    held_events_ = PollWindows();  // for the frame loop's next PollWindows()
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
}

}  // namespace cvbar
