#include "server/sources/source_util.h"

#include <chrono>

#include "server/base/clock.h"

namespace cvbar {

StatusBoard::StatusBoard(std::vector<std::string> names)
    : status_(names.size()), last_ns_(names.size(), 0), mean_dt_s_(names.size(), 0.0) {
  for (size_t i = 0; i < names.size(); ++i) status_[i].name = std::move(names[i]);
}

void StatusBoard::Delivered(int camera, int64_t now_ns) {
  std::lock_guard<std::mutex> lock(mu_);
  const size_t i = static_cast<size_t>(camera);
  CameraStatus& s = status_[i];
  ++s.frames_delivered;
  if (last_ns_[i] != 0 && now_ns > last_ns_[i]) {
    const double dt = NsToSeconds(now_ns - last_ns_[i]);
    // Exponential smoothing over ~20 frames; the first interval seeds it.
    mean_dt_s_[i] = mean_dt_s_[i] == 0.0 ? dt : 0.95 * mean_dt_s_[i] + 0.05 * dt;
    s.fps = mean_dt_s_[i] > 0 ? 1.0 / mean_dt_s_[i] : 0.0;
  }
  last_ns_[i] = now_ns;
}

void StatusBoard::Dropped(int camera, uint64_t count) {
  std::lock_guard<std::mutex> lock(mu_);
  status_[static_cast<size_t>(camera)].frames_dropped += count;
}

void StatusBoard::SetConnected(int camera, bool connected) {
  std::lock_guard<std::mutex> lock(mu_);
  status_[static_cast<size_t>(camera)].connected = connected;
}

void StatusBoard::SetError(int camera, std::string error) {
  std::lock_guard<std::mutex> lock(mu_);
  status_[static_cast<size_t>(camera)].last_error = std::move(error);
}

std::vector<CameraStatus> StatusBoard::Snapshot() const {
  std::lock_guard<std::mutex> lock(mu_);
  return status_;
}

void StopSignal::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopped_ = true;
  }
  cv_.notify_all();
}

bool StopSignal::SleepUntil(int64_t t_ns) {
  // steady_clock is CLOCK_MONOTONIC in libstdc++, the clock of MonotonicNowNs.
  const auto deadline = std::chrono::steady_clock::time_point(std::chrono::nanoseconds(t_ns));
  std::unique_lock<std::mutex> lock(mu_);
  return !cv_.wait_until(lock, deadline, [this] { return stopped_.load(); });
}

bool StopSignal::SleepFor(double seconds) {
  return SleepUntil(MonotonicNowNs() + SecondsToNs(seconds));
}

std::vector<std::string> CameraNames(const std::vector<SourceCameraConfig>& cameras, int count) {
  std::vector<std::string> names;
  for (int i = 0; i < count; ++i) {
    const size_t k = static_cast<size_t>(i);
    names.push_back(k < cameras.size() && !cameras[k].name.empty() ? cameras[k].name
                                                                   : "cam" + std::to_string(i));
  }
  return names;
}

}  // namespace cvbar
