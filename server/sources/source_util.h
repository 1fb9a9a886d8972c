// Building blocks shared by the frame sources: a thread-safe per-camera
// status board and an interruptible monotonic sleep.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

#include "server/sources/frame_source.h"

namespace cvbar {

// Per-camera counters behind a mutex; every method is thread-safe.
class StatusBoard {
 public:
  explicit StatusBoard(std::vector<std::string> names);
  int size() const { return static_cast<int>(status_.size()); }
  // A frame of camera `camera` was handed out at now_ns (CLOCK_MONOTONIC);
  // updates the smoothed rate.
  void Delivered(int camera, int64_t now_ns);
  void Dropped(int camera, uint64_t count = 1);
  void SetConnected(int camera, bool connected);
  void SetError(int camera, std::string error);  // also keeps the state
  std::vector<CameraStatus> Snapshot() const;

 private:
  mutable std::mutex mu_;
  std::vector<CameraStatus> status_;
  std::vector<int64_t> last_ns_;
  std::vector<double> mean_dt_s_;
};

// A stop flag that can wake sleepers. Stop() is sticky.
class StopSignal {
 public:
  void Stop();
  bool stopped() const { return stopped_.load(); }
  // Sleeps until CLOCK_MONOTONIC reaches t_ns; false when stopped first.
  bool SleepUntil(int64_t t_ns);
  // Sleeps for seconds; false when stopped first.
  bool SleepFor(double seconds);

 private:
  std::atomic<bool> stopped_{false};
  std::mutex mu_;
  std::condition_variable cv_;
};

// "cam0", "cam1", ... unless the config names the camera.
std::vector<std::string> CameraNames(const std::vector<SourceCameraConfig>& cameras, int count);

}  // namespace cvbar
