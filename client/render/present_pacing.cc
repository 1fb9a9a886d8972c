// Late latching, shown times and the late correction (present_pacing.h).
#include "client/render/present_pacing.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "client/view/late_correction.h"
#include "server/base/clock.h"

namespace cvbar {
namespace {

// Sleeps until t (CLOCK_MONOTONIC), in slices so that a stop flag ends it.
void SleepUntil(int64_t t_ns, const std::atomic<int>* stop) {
  for (;;) {
    if (stop != nullptr && stop->load(std::memory_order_relaxed) != 0) return;
    const int64_t left = t_ns - MonotonicNowNs();
    if (left <= 0) return;
    std::this_thread::sleep_for(std::chrono::nanoseconds(std::min<int64_t>(left, 50'000'000)));
  }
}

}  // namespace

PresentPacer::PresentPacer(DisplaySink* display, bool late_latch, double margin_ms,
                           double refresh_hz)
    : display_(display),
      late_latch_(late_latch),
      margin_ns_(std::llround(margin_ms * 1e6)),
      vblank_(display != nullptr ? display->refresh_period_ns() : 0),
      virtual_refresh_(refresh_hz > 0),
      virtual_vblank_(refresh_hz > 0 ? std::llround(1e9 / refresh_hz) : 0) {}

const VblankClock& PresentPacer::vblank() const {
  return display_->clock_has_vblank() || !virtual_refresh_ ? vblank_ : virtual_vblank_;
}

int64_t PresentPacer::predicted_frame_ns() const {
  if (durations_.empty()) return 0;
  std::vector<int64_t> d = durations_;
  const size_t k = std::min(d.size() - 1, size_t(0.9 * double(d.size() - 1) + 0.5));
  std::nth_element(d.begin(), d.begin() + long(k), d.end());
  return d[k];
}

void PresentPacer::NoteDroppedFrame(int64_t sampled_ns, const RenderTimes& times) {
  if (durations_.size() >= 32) durations_.erase(durations_.begin());
  durations_.push_back(times.render_end_ns - sampled_ns);
}

int64_t PresentPacer::StartFrame(int64_t latency_ns, const std::atomic<int>* stop,
                                 int64_t target_ns) {
  const int64_t duration = predicted_frame_ns() + margin_ns_;
  const int64_t now = MonotonicNowNs();
  const VblankClock& clock = vblank();
  const bool paced = clock.period_ns() > 0;
  int64_t target = target_ns;
  if (target == 0) target = paced ? clock.NextAtOrAfter(now + duration) : now + latency_ns;
  if (target_ns > 0 || (late_latch_ && paced)) SleepUntil(target - duration, stop);
  // Not shown early: on a vsync display within half a refresh of its
  // vblank (FIFO shows it there), without one at the vblank itself.
  if (target_ns > 0 || paced) {
    const int64_t early = display_->clock_has_vblank() ? clock.period_ns() / 2 : 0;
    display_->HoldPresentUntil(target - early);
  }
  return target;
}

std::optional<FrameTimes> PresentPacer::EndFrame(uint64_t index, const ViewerPose& viewer,
                                                 int64_t sampled_ns, int64_t target_ns,
                                                 const RenderTimes& times) {
  FrameTimes t;
  t.index = index;
  t.capture_ns =
      viewer.t_pose_ns != 0 ? viewer.t_display_ns - std::llround(viewer.pose_age_s * 1e9) : 0;
  t.sampled_ns = sampled_ns;
  t.render_start_ns = times.render_start_ns;
  t.render_end_ns = times.render_end_ns;
  t.warp_end_ns = times.output_end_ns;
  t.target_ns = target_ns;
  // A frame is shown within a few refreshes; a display that reports nothing
  // in 250 ms will not.
  Result<PresentedFrame> shown = display_->WaitShown(index, 250'000'000);
  if (durations_.size() >= 32) durations_.erase(durations_.begin());
  durations_.push_back(t.warp_end_ns - t.sampled_ns);
  if (!shown.ok()) {
    ++unshown_;
    return std::nullopt;
  }
  if (shown->skipped) ++skipped_;
  // The output pass ends at its fence; a present clock coarser than that
  // (the queue's) cannot say it was shown before.
  t.shown_ns = std::max(shown->shown_ns, t.warp_end_ns);
  if (display_->clock_has_vblank())
    vblank_.Observe(shown->shown_ns, shown->msc);
  else if (virtual_refresh_)
    virtual_vblank_.Observe(target_ns);  // the grid's phase: the vblank it was held for
  stats_.Add(t);
  return t;
}

std::string PresentPacer::Report() const {
  char line[256];
  const int64_t period = vblank().period_ns();
  std::snprintf(line, sizeof line,
                "render: presented %zu frames (%d skipped by the display, %d without a shown "
                "time), refresh %.2f Hz%s, late latching %s\n",
                stats_.count(), skipped_, unshown_, period > 0 ? 1e9 / double(period) : 0.0,
                display_->clock_has_vblank() ? "" : " (virtual: the display has no vblank)",
                late_latch_ ? "on" : "off");
  std::string text = line;
  if (stats_.count() > 0) text += stats_.Format(PresentClockName(display_->clock()));
  return text;
}

Result<double> LateCorrect(PoseInput& poses, const StereoRigOptions& rig,
                           const std::vector<ScreenOutput>& outputs, const StereoFrame& rendered,
                           int64_t t_display_ns, double depth_m, const CanvasRect& rect,
                           WarpStage* warp) {
  CVBAR_ASSIGN_OR_RETURN(const ViewerPose now, poses.Sample(rendered.index, t_display_ns));
  const Eigen::Vector2d centre(0.5 * (rect.x0 + rect.x1), 0.5 * (rect.y0 + rect.y1));
  double moved = 0;
  for (size_t v = 0; v < rendered.viewports.size(); ++v) {
    const Eye eye = outputs.empty() ? rendered.viewports[v].eye : outputs[v].eye;
    const Eigen::Vector3d& eye_now =
        eye == Eye::kRight ? now.right_eye_in_world : now.left_eye_in_world;
    const Eigen::Vector3d& eye_then = rendered.viewports[v].frustum.eye_in_world;
    moved = std::max(moved, (eye_now - eye_then).norm());
    const CanvasSimilarity m =
        LateCorrection(rig.canvas, eye_then, eye_now, depth_m).InShiftedFrame(centre);
    warp->SetLateCorrection(static_cast<int>(v), m.scale, m.offset.x(), m.offset.y());
  }
  return moved;
}

}  // namespace cvbar
