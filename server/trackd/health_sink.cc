#include "server/trackd/health_sink.h"

#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {

HealthSink::HealthSink(Options options, std::function<DaemonStats()> all_stats)
    : options_(options), all_stats_(std::move(all_stats)) {}

Status HealthSink::Push(const TrackerOutput& output) {
  const int64_t now = output.poses.t_publish_ns;
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++frames_;
    tracker_ = output.stats;
    if (options_.capture_clock_is_local) {
      const double latency = NsToSeconds(now - output.poses.t_capture_ns) * 1e3;
      latency_ms_ = frames_ == 1 ? latency : 0.9 * latency_ms_ + 0.1 * latency;
    }
    if (window_start_ns_ == 0) window_start_ns_ = now;
    ++window_frames_;
    const double window_s = NsToSeconds(now - window_start_ns_);
    if (window_s >= 1.0) {
      rate_hz_ = window_frames_ / window_s;
      window_start_ns_ = now;
      window_frames_ = 0;
    }
  }
  if (options_.interval_s <= 0) return OkStatus();
  if (next_log_ns_ == 0) next_log_ns_ = now + SecondsToNs(options_.interval_s);
  if (now >= next_log_ns_) {
    next_log_ns_ = now + SecondsToNs(options_.interval_s);
    const DaemonStats s = all_stats_();
    CVBAR_LOG(kInfo, "trackd",
              "%.1f frame sets/s, pipeline %.3f ms (motion %.3f colour %.3f blobs %.3f), "
              "latency %.2f ms, reprojection %.3f px, %d clients",
              s.rate_hz, s.pipeline.total_ms, s.pipeline.motion_ms, s.pipeline.colour_ms,
              s.pipeline.blob_ms, s.latency_ms, s.reprojection_rms_px,
              static_cast<int>(s.server.clients));
  }
  return OkStatus();
}

void HealthSink::Fill(DaemonStats* s) const {
  std::lock_guard<std::mutex> lock(mu_);
  const TrackerStats& t = tracker_;
  s->frames = frames_;
  s->rate_hz = rate_hz_;
  s->latency_ms = latency_ms_;
  s->reprojection_rms_px = t.reprojection_rms_px;
  s->blobs = t.blobs;
  s->points = t.points;
  s->pipeline = {t.motion_ms,        t.colour_ms,  t.blob_ms, t.correspondence_ms,
                 t.triangulation_ms, t.objects_ms, t.total_ms};
  if (s->cameras.size() < t.camera_missing_frames.size())
    s->cameras.resize(t.camera_missing_frames.size());
  for (size_t i = 0; i < t.camera_missing_frames.size(); ++i)
    s->cameras[i].frames_missing = static_cast<uint64_t>(t.camera_missing_frames[i]);
  for (size_t i = 0; i < t.camera_bad_size_frames.size() && i < s->cameras.size(); ++i)
    s->cameras[i].frames_bad_size = static_cast<uint64_t>(t.camera_bad_size_frames[i]);
}

uint64_t HealthSink::frames() const {
  std::lock_guard<std::mutex> lock(mu_);
  return frames_;
}

}  // namespace cvbar
