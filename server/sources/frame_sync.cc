#include "server/sources/frame_sync.h"

#include <algorithm>
#include <cstdlib>
#include <limits>

namespace cvbar {

Status FrameSyncOptions::Check() const {
  if (camera_count < 1) return InvalidArgument("frame_sync.camera_count: must be >= 1");
  if (tolerance_ns <= 0) return InvalidArgument("source.v4l2.pair_tolerance_ms: must be > 0");
  if (max_wait_ns < 0) return InvalidArgument("source.v4l2.max_wait_ms: must be >= 0");
  if (max_queue < 2) return InvalidArgument("frame_sync.max_queue: must be >= 2");
  return OkStatus();
}

FrameSynchronizer::FrameSynchronizer(FrameSyncOptions options)
    : options_(options),
      queues_(static_cast<size_t>(options.camera_count)),
      connected_(static_cast<size_t>(options.camera_count), true),
      last_pushed_ns_(static_cast<size_t>(options.camera_count),
                      std::numeric_limits<int64_t>::min()),
      dropped_(static_cast<size_t>(options.camera_count), 0),
      missing_(static_cast<size_t>(options.camera_count), 0) {
  CVBAR_CHECK(options_.Check().ok());
}

void FrameSynchronizer::Push(int camera, CameraFrame frame) {
  CVBAR_CHECK(camera >= 0 && camera < options_.camera_count);
  const size_t c = static_cast<size_t>(camera);
  if (frame.t_capture_ns <= last_pushed_ns_[c]) {
    ++dropped_[c];
    return;
  }
  last_pushed_ns_[c] = frame.t_capture_ns;
  queues_[c].push_back(std::move(frame));
  while (queues_[c].size() > options_.max_queue) {
    queues_[c].pop_front();
    ++dropped_[c];
  }
}

void FrameSynchronizer::SetConnected(int camera, bool connected) {
  CVBAR_CHECK(camera >= 0 && camera < options_.camera_count);
  connected_[static_cast<size_t>(camera)] = connected;
  if (!connected) {
    // What a lost camera had queued is stale by the time it comes back.
    dropped_[static_cast<size_t>(camera)] += queues_[static_cast<size_t>(camera)].size();
    queues_[static_cast<size_t>(camera)].clear();
  }
}

FrameSet FrameSynchronizer::Emit(const std::vector<bool>& take) {
  FrameSet set;
  set.seq = next_seq_++;
  set.frames.resize(queues_.size());
  int64_t sum = 0;
  int n = 0;
  for (size_t c = 0; c < queues_.size(); ++c) {
    if (take[c]) {
      set.frames[c] = std::move(queues_[c].front());
      queues_[c].pop_front();
      sum += set.frames[c].t_capture_ns;
      ++n;
    } else {
      ++missing_[c];
    }
  }
  set.t_capture_ns = n > 0 ? sum / n : 0;
  return set;
}

std::optional<FrameSet> FrameSynchronizer::Pop(int64_t now_ns) {
  const size_t n = queues_.size();
  while (true) {
    // Rule 1: discard heads that no other camera's frame can match.
    int64_t newest_head = std::numeric_limits<int64_t>::min();
    bool any = false;
    for (size_t c = 0; c < n; ++c) {
      if (!queues_[c].empty()) {
        newest_head = std::max(newest_head, queues_[c].front().t_capture_ns);
        any = true;
      }
    }
    if (!any) return std::nullopt;
    bool discarded = false;
    for (size_t c = 0; c < n; ++c) {
      while (!queues_[c].empty() &&
             queues_[c].front().t_capture_ns < newest_head - options_.tolerance_ns) {
        queues_[c].pop_front();
        ++dropped_[c];
        discarded = true;
      }
    }
    if (discarded) continue;  // the newest head may have changed

    bool all = true;
    for (size_t c = 0; c < n; ++c) {
      if (connected_[c] && queues_[c].empty()) all = false;
    }
    if (all) {
      // Rule 2: each camera moves to its frame nearest to the others' heads.
      bool moved = false;
      for (size_t c = 0; c < n; ++c) {
        if (queues_[c].size() < 2) continue;
        double ref = 0;
        int others = 0;
        for (size_t o = 0; o < n; ++o) {
          if (o != c && !queues_[o].empty())
            ref += static_cast<double>(queues_[o].front().t_capture_ns), ++others;
        }
        if (others == 0) continue;
        ref /= others;
        const double d0 = std::abs(static_cast<double>(queues_[c][0].t_capture_ns) - ref);
        const double d1 = std::abs(static_cast<double>(queues_[c][1].t_capture_ns) - ref);
        if (d1 < d0) {
          queues_[c].pop_front();
          ++dropped_[c];
          moved = true;
        }
      }
      if (moved) continue;
      std::vector<bool> take(n);
      for (size_t c = 0; c < n; ++c) take[c] = !queues_[c].empty();
      return Emit(take);
    }
    // Rule 3: a connected camera has nothing; wait up to max_wait.
    int64_t oldest_head = std::numeric_limits<int64_t>::max();
    for (size_t c = 0; c < n; ++c) {
      if (!queues_[c].empty()) oldest_head = std::min(oldest_head, queues_[c].front().t_capture_ns);
    }
    if (now_ns - oldest_head < options_.max_wait_ns) return std::nullopt;
    std::vector<bool> take(n);
    for (size_t c = 0; c < n; ++c) take[c] = !queues_[c].empty();
    return Emit(take);
  }
}

}  // namespace cvbar
