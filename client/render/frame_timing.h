// Frame timing of a presented run: when each part of each frame happened,
// the motion-to-photon latency they add up to, and the vblank prediction
// that late latching starts the frames from.
//
// Every frame records, on CLOCK_MONOTONIC: the capture time of the pose it
// used (the daemon's capture time mapped through the pose service's clock
// sync; 0 for a head without one: --head, --head-path), when the pose was
// sampled, render start and end, the end of the output pass (late sample,
// warp, overlay), and when it was shown (display_sink.h says from which
// source). The stages are consecutive, so
//   shown - capture = pose age + submit + render + warp + present
// for every frame, and LatencyStats prints each stage's p50 / p99 with the
// total's:
//   render: motion-to-photon p50 22.9 ms, p99 24.1 ms over 300 frames (capture -> shown,
//   queue-present); p50 pose age 10.4, submit 0.0, render 4.7, warp 0.8, present 7.0 ms;
//   sample -> shown p50 12.5 ms, p99 17.1 ms
//
// VblankClock learns the display's refresh from the shown times (or takes
// the window system's period) and says when the next vblank after a time
// is; the frame loop's late latching sleeps until that vblank minus the
// predicted frame time, so the pose is sampled as late as possible.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace cvbar {

struct FrameTimes {
  uint64_t index = 0;
  int64_t capture_ns = 0;  // 0: the pose has no capture time
  int64_t sampled_ns = 0;
  int64_t render_start_ns = 0;
  int64_t render_end_ns = 0;
  int64_t warp_end_ns = 0;  // the output submission's fence
  int64_t shown_ns = 0;
  int64_t target_ns = 0;  // the display time the pose was predicted for
  // The stages, ns; they add up to shown - capture (or shown - sampled
  // without a capture time, pose_age 0).
  int64_t pose_age() const { return capture_ns > 0 ? sampled_ns - capture_ns : 0; }
  int64_t submit() const { return render_start_ns - sampled_ns; }
  int64_t render() const { return render_end_ns - render_start_ns; }
  int64_t warp() const { return warp_end_ns - render_end_ns; }
  int64_t present() const { return shown_ns - warp_end_ns; }
  int64_t total() const { return shown_ns - (capture_ns > 0 ? capture_ns : sampled_ns); }
  // The renderer's own part: sample -> shown (what late latching cuts).
  int64_t sample_to_shown() const { return shown_ns - sampled_ns; }
};

// The recorded frames of a run (the last max_frames) and their statistics.
class LatencyStats {
 public:
  explicit LatencyStats(size_t max_frames = 100000) : max_frames_(max_frames) {}
  void Add(const FrameTimes& t);
  size_t count() const { return frames_.size(); }
  const std::vector<FrameTimes>& frames() const { return frames_; }
  bool has_capture() const;  // every frame had a capture time
  // Percentile q in [0, 1] of a stage over the frames, ms (0 without frames).
  double PercentileMs(int64_t (FrameTimes::*stage)() const, double q) const;
  // The exit line above; `clock` names the present time's source.
  std::string Format(const std::string& clock) const;
  // For the overlay: "M2P 41/52 MS" (p50/p99 of the last 120 frames).
  std::string OverlayLine() const;

 private:
  size_t max_frames_;
  std::vector<FrameTimes> frames_;
};

class VblankClock {
 public:
  // period_ns > 0: the window system's refresh period; 0: learn it.
  explicit VblankClock(int64_t period_ns = 0) : known_period_ns_(period_ns) {}
  // A frame was shown at t (a vblank), with the display's vblank counter
  // then when the window system gives it (0: not known).
  void Observe(int64_t shown_ns, uint64_t msc = 0);
  // The refresh period, ns: the known one; else from the vblank counter
  // (time over counts between shown frames); else the shortest interval
  // between the last shown frames. 0 until two were seen.
  int64_t period_ns() const;
  // The first vblank at or after t; t itself while nothing is known.
  int64_t NextAtOrAfter(int64_t t_ns) const;

 private:
  int64_t known_period_ns_;
  int64_t last_shown_ns_ = 0;
  uint64_t last_msc_ = 0;
  std::vector<double> periods_;  // the last 32 estimates
};

}  // namespace cvbar
