// FrameSynchronizer: groups frames of free-running cameras into sets by
// nearest capture time. Pure logic (no threads, no clock): the V4L2 source
// feeds it from its capture threads under a lock and passes "now" in, tests
// feed it invented timestamps.
//
// Rules, applied on every Pop(now):
//   1. A queue head older than the newest head of another camera by more than
//      `tolerance_ns` can never be matched (that camera's later frames are
//      later still): it is discarded and counted as dropped.
//   2. When every connected camera has a frame, each camera takes the queued
//      frame nearest to the mean of the other cameras' heads, and the set of
//      heads (all within tolerance of each other) is emitted.
//   3. When some connected camera has nothing yet, the others wait until
//      their oldest head is `max_wait_ns` old (now - t_capture), then the set
//      is emitted without it (empty frame, counted as missing).
//   Disconnected cameras are not waited for; their slot is an empty frame.
//   A queue longer than max_queue loses its oldest frame (dropped).
// The set's t_capture_ns is the mean of its frames' times; seq counts sets.
//
//   FrameSynchronizer sync({.camera_count = 2, .tolerance_ns = 8'000'000,
//                           .max_wait_ns = 50'000'000});
//   sync.Push(0, frame_a);  sync.Push(1, frame_b);
//   if (std::optional<FrameSet> set = sync.Pop(MonotonicNowNs())) ...
#pragma once

#include <cstdint>
#include <deque>
#include <optional>
#include <vector>

#include "server/base/status.h"
#include "server/vision/frame.h"

namespace cvbar {

struct FrameSyncOptions {
  int camera_count = 2;
  int64_t tolerance_ns = 8'000'000;  // max spread of capture times in a set
  int64_t max_wait_ns = 50'000'000;  // how long present cameras wait for a late one
  size_t max_queue = 8;              // per camera
  Status Check() const;              // "source.v4l2.pair_tolerance_ms: must be > 0"
};

class FrameSynchronizer {
 public:
  explicit FrameSynchronizer(FrameSyncOptions options);  // aborts on bad options

  // Adds a frame of `camera`; frames of one camera must come in time order
  // (an older one than the last pushed is dropped).
  void Push(int camera, CameraFrame frame);
  // Connected cameras are waited for (default: all connected).
  void SetConnected(int camera, bool connected);
  // The next complete set, or a partial one after max_wait; nullopt: wait.
  std::optional<FrameSet> Pop(int64_t now_ns);

  uint64_t dropped(int camera) const { return dropped_[static_cast<size_t>(camera)]; }
  uint64_t missing(int camera) const { return missing_[static_cast<size_t>(camera)]; }
  size_t queued(int camera) const { return queues_[static_cast<size_t>(camera)].size(); }

 private:
  FrameSet Emit(const std::vector<bool>& take);

  FrameSyncOptions options_;
  std::vector<std::deque<CameraFrame>> queues_;
  std::vector<bool> connected_;
  std::vector<int64_t> last_pushed_ns_;
  std::vector<uint64_t> dropped_, missing_;
  uint64_t next_seq_ = 0;
};

}  // namespace cvbar
