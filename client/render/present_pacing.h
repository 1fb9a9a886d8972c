// The presented run's per-frame timing: PresentPacer decides when a frame
// starts and for which display time its pose is predicted (late latching),
// waits until it was shown and records its times; LateCorrect re-aims the
// rendered eye images at the newest pose just before the warp pass.
//
// Late latching: from the recent frames' duration (sample to the end of the
// output pass, their 90th percentile) plus a margin, the next vblank that
// can still be made is vblank(now + duration); the frame sleeps until that
// vblank minus the duration, samples the pose then, predicted to the
// vblank, and presents just before it. Without late latching a frame starts
// at once, predicted to the same vblank.
//
// The vblanks are the display's where its present times fall on them
// (present wait, X Present events). A display that shows an image the
// moment it is put (Mesa's software WSI on X: lavapipe, Xvfb) has none; the
// pacer then keeps a virtual refresh of refresh_hz and holds each present
// until its vblank, as a vsync display would (0: no refresh, each frame is
// shown when done and predicted latency_ms ahead).
//
// Frame lock (frame_lock.h) gives the display time instead: frame k of the
// group is shown at the group's t0 + k / rate, so the frame starts at that
// time minus the duration.
//
//   PresentPacer pacer(display, options);
//   const int64_t t_display = pacer.StartFrame(latency_ns, stop);
//   ... sample, render (LateCorrect in the late hook), present ...
//   pacer.EndFrame(frame_index, viewer, sampled_ns, renderer.last_times());
#pragma once

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "client/render/display_sink.h"
#include "client/render/frame_timing.h"
#include "client/render/pose_input.h"
#include "client/render/screen_config.h"
#include "client/render/volume_renderer.h"
#include "client/render/warp_stage.h"
#include "client/view/viewport.h"
#include "server/base/status.h"

namespace cvbar {

class PresentPacer {
 public:
  PresentPacer(DisplaySink* display, bool late_latch, double margin_ms, double refresh_hz);
  // Sleeps (late latching; returns early when *stop becomes nonzero) and
  // returns the display time to predict the pose to: the vblank to make, or
  // now + latency_ns. target_ns > 0 (a frame lock's time): that time, the
  // frame started its predicted duration before it.
  int64_t StartFrame(int64_t latency_ns, const std::atomic<int>* stop, int64_t target_ns = 0);
  // After the frame was presented: waits (bounded) for its shown time and
  // records the frame's times; the times, or nothing when it was never shown.
  std::optional<FrameTimes> EndFrame(uint64_t index, const ViewerPose& viewer, int64_t sampled_ns,
                                     int64_t target_ns, const RenderTimes& times);
  const LatencyStats& stats() const { return stats_; }
  // The report's lines: presents, frames shown/skipped, the clock, the
  // refresh, and the motion-to-photon line.
  std::string Report() const;
  // The predicted duration of a frame (sample to output end: the 90th
  // percentile of the last 32 frames'), ns; 0 before the first.
  int64_t predicted_frame_ns() const;
  // A frame that was not shown (a frame lock dropped it) still took this
  // long from its sample to the end of its render pass.
  void NoteDroppedFrame(int64_t sampled_ns, const RenderTimes& times);

 private:
  // The vblanks to pace to: the display's, or the virtual refresh.
  const VblankClock& vblank() const;

  DisplaySink* display_;
  bool late_latch_;
  int64_t margin_ns_;
  VblankClock vblank_;          // from the display's present times
  bool virtual_refresh_;        // refresh_hz > 0
  VblankClock virtual_vblank_;  // refresh_hz, anchored at the shown frames' targets
  LatencyStats stats_;
  int unshown_ = 0, skipped_ = 0;
  std::vector<int64_t> durations_;  // sample to output end, the last 32 frames
};

// The late correction of every output of `rendered` for the newest pose of
// `poses` at the frame's display time: each output's warp samples its eye
// image where the eye it was rendered for saw the depth plane's points that
// the newest eye sees at each pixel (client/view/late_correction.h).
// `outputs` maps outputs to eyes (empty: the two eyes). Returns how far the
// eyes moved since the render started (max over the outputs), metres.
Result<double> LateCorrect(PoseInput& poses, const StereoRigOptions& rig,
                           const std::vector<ScreenOutput>& outputs, const StereoFrame& rendered,
                           int64_t t_display_ns, double depth_m, const CanvasRect& rect,
                           WarpStage* warp);

}  // namespace cvbar
