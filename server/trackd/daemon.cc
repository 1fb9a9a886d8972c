#include "server/trackd/daemon.h"

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <thread>

#include "server/base/clock.h"
#include "server/base/file_util.h"
#include "server/base/log.h"
#include "server/base/pose_json.h"
#include "server/net/pose_server.h"
#include "server/sources/recording.h"

namespace cvbar {

Daemon::Daemon(DaemonConfig config, RunOptions run)
    : config_(std::move(config)), run_(std::move(run)) {}

Daemon::~Daemon() {
  // Two-phase teardown: stop the threads (server io, source capture), then free.
  if (server_) server_->Stop();
  if (source_) source_->Stop();
}

Result<std::unique_ptr<Daemon>> Daemon::Create(DaemonConfig config, RunOptions run) {
  std::unique_ptr<Daemon> d(new Daemon(std::move(config), std::move(run)));
  const DaemonConfig& c = d->config_;
  if (run.offline) d->config_.source.realtime = false;
  CVBAR_ASSIGN_OR_RETURN(d->source_, MakeFrameSource(d->config_.source));
  Rig rig;
  if (!c.calibration.empty()) {
    CVBAR_ASSIGN_OR_RETURN(rig, LoadRig(c.calibration));
  } else if (std::optional<Rig> own = d->source_->BuiltinRig()) {
    rig = *own;
  } else if (c.source.kind == "recording" &&
             std::filesystem::exists(c.source.recording.path + ".rig.yaml")) {
    // cvbar-trackd --record keeps the rig beside the recording.
    CVBAR_ASSIGN_OR_RETURN(rig, LoadRig(c.source.recording.path + ".rig.yaml"));
  } else {
    return InvalidArgument(c.path + ": calibration: needed for source kind '" + c.source.kind +
                           "' (only the synthetic rig knows its own calibration)");
  }
  Result<std::unique_ptr<Tracker>> tracker = Tracker::Create(c.tracker, rig);
  if (!tracker.ok())
    return Status(tracker.status().code(), c.path + ": " + tracker.status().message());
  d->tracker_ = std::move(tracker).value();
  for (const WorldNode& n : c.world) {
    Status s = d->world_.AddNode(n);
    if (!s.ok()) return InvalidArgument(c.path + ": world: " + s.message());
  }
  d->rig_ = rig;
  return d;
}

Status Daemon::Run() {
  if (!run_.offline) {
    PoseServer::Options so;
    so.bind_address = config_.network.bind_address;
    so.port = config_.network.port;
    so.max_clients = config_.network.max_clients;
    so.hello_timeout_ms = static_cast<int>(std::lround(config_.network.hello_timeout_s * 1e3));
    so.write_timeout_ms = static_cast<int>(std::lround(config_.network.write_timeout_s * 1e3));
    server_ = std::make_unique<PoseServer>(this, so);
    CVBAR_RETURN_IF_ERROR(server_->Start());
    port_ = server_->port();
    CVBAR_LOG(kInfo, "trackd", "serving cvbar.v1 on %s:%d", so.bind_address.c_str(), port_.load());
    server_->PublishWorld(world_.Snapshot());
  }
  CVBAR_RETURN_IF_ERROR(source_->Start());
  // Some sources (recordings) know their cameras only once started.
  if (static_cast<int>(rig_.cameras.size()) != source_->camera_count()) {
    source_->Stop();
    return InvalidArgument(config_.path + ": calibration has " +
                           std::to_string(rig_.cameras.size()) + " cameras but the source has " +
                           std::to_string(source_->camera_count()));
  }
  CVBAR_LOG(kInfo, "trackd", "source: %s", source_->Describe().c_str());

  std::string dump;
  const int64_t t_run_start = MonotonicNowNs();
  int64_t next_health_ns = t_run_start + SecondsToNs(config_.stats_interval_s);
  uint64_t world_version = world_.version();
  Status result;
  while (!stop_) {
    Result<FrameSet> set = source_->Next();
    if (!set.ok()) {
      if (set.status().code() == StatusCode::kOutOfRange) {
        CVBAR_LOG(kInfo, "trackd", "source ended: %s", set.status().message().c_str());
        break;
      }
      ++source_errors_;
      CVBAR_LOG(kWarn, "trackd", "source: %s", set.status().ToString().c_str());
      if (run_.offline) {
        result = set.status();
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      continue;
    }
    PoseFrame poses;
    {
      std::lock_guard<std::mutex> lock(tracker_mu_);
      poses = tracker_->Process(*set);
    }
    poses.t_publish_ns = MonotonicNowNs();
    OnFrame(*set, poses);
    if (server_) {
      server_->Publish(poses);
      if (world_.version() != world_version) {
        world_version = world_.version();
        server_->PublishWorld(world_.Snapshot());
      }
    }
    if (!run_.dump_poses.empty()) {
      dump += PoseFrameJson(poses, /*with_publish_time=*/false);
      dump += '\n';
    }
    if (!run_.record.empty() && !recorder_) {
      std::vector<std::string> names;
      for (const CameraModel& cam : rig_.cameras) names.push_back(cam.name);
      Result<std::unique_ptr<RecordingWriter>> w =
          RecordingWriter::Create(run_.record, HeaderFor(*set, names));
      if (!w.ok()) {
        result = w.status();
        break;
      }
      recorder_ = std::move(w).value();
      result = SaveRig(rig_, run_.record + ".rig.yaml");
      if (!result.ok()) break;
    }
    if (recorder_) {
      Status s = recorder_->Append(*set);
      if (!s.ok()) {
        result = s;
        break;
      }
    }
    if (config_.stats_interval_s > 0 && poses.t_publish_ns >= next_health_ns) {
      LogHealth();
      next_health_ns = poses.t_publish_ns + SecondsToNs(config_.stats_interval_s);
    }
    if (run_.max_frames > 0 && static_cast<int64_t>(frames_) >= run_.max_frames) break;
  }
  const double elapsed_s = NsToSeconds(MonotonicNowNs() - t_run_start);
  source_->Stop();
  if (recorder_) {
    Status s = recorder_->Close();
    if (result.ok()) result = s;
  }
  if (!run_.dump_poses.empty()) {
    Status s = WriteFileAtomic(run_.dump_poses, dump);
    if (result.ok()) result = s;
  }
  if (server_) server_->Stop();
  std::lock_guard<std::mutex> lock(mu_);
  std::fprintf(stderr,
               "cvbar-trackd: %llu frame sets in %.2f s = %.1f frame sets/s; "
               "pipeline %.3f ms per set\n",
               static_cast<unsigned long long>(frames_), elapsed_s,
               elapsed_s > 0 ? frames_ / elapsed_s : 0.0, tracker_stats_.total_ms);
  return result;
}

void Daemon::OnFrame(const FrameSet& set, const PoseFrame& poses) {
  world_.UpdateFromPoses(poses);
  std::lock_guard<std::mutex> lock(mu_);
  ++frames_;
  latest_ = poses;
  latest_frames_ = set;  // cv::Mat shares pixels: no copy
  tracker_stats_ = tracker_->stats();
  for (const ObjectPose& p : poses.objects) {
    if (!p.tracked) continue;
    auto it = history_.find(p.name);
    if (it == history_.end()) {
      PoseHistoryOptions ho;
      ho.capacity =
          static_cast<int>(std::clamp(config_.history_s * config_.source.fps * 1.25, 16.0, 1e5));
      ho.max_extrapolation_s = config_.max_extrapolation_s;
      it = history_.emplace(p.name, PoseHistory(ho)).first;
    }
    PoseSample sample;
    sample.t_ns = poses.t_capture_ns;
    sample.world_from_object = p.world_from_object;
    sample.velocity_in_world = p.velocity_in_world;
    sample.angular_velocity_in_world = p.angular_velocity_in_world;
    sample.dof = p.dof;
    (void)it->second.Push(sample);  // a repeated timestamp is skipped
  }
  if (config_.source.realtime) {  // capture times are on this host's clock
    const double latency = NsToSeconds(poses.t_publish_ns - poses.t_capture_ns) * 1e3;
    latency_ms_ = frames_ == 1 ? latency : 0.9 * latency_ms_ + 0.1 * latency;
  }
  if (rate_window_start_ns_ == 0) rate_window_start_ns_ = poses.t_publish_ns;
  ++rate_window_frames_;
  const double window_s = NsToSeconds(poses.t_publish_ns - rate_window_start_ns_);
  if (window_s >= 1.0) {
    rate_hz_ = rate_window_frames_ / window_s;
    rate_window_start_ns_ = poses.t_publish_ns;
    rate_window_frames_ = 0;
  }
}

void Daemon::LogHealth() {
  const DaemonStats s = GetStats();
  CVBAR_LOG(kInfo, "trackd",
            "%.1f frame sets/s, pipeline %.3f ms (motion %.3f colour %.3f blobs %.3f), "
            "latency %.2f ms, reprojection %.3f px, %d clients",
            s.rate_hz, s.pipeline.total_ms, s.pipeline.motion_ms, s.pipeline.colour_ms,
            s.pipeline.blob_ms, s.latency_ms, s.reprojection_rms_px,
            static_cast<int>(s.server.clients));
}

ServerInfo Daemon::Info() const {
  ServerInfo info;
  info.server_name = config_.name;
  info.capabilities = {"pose-stream", "get-pose", "get-pose-at", "list-objects",
                       "get-stats",   "world",    "teach"};
  info.canvas_width_m = config_.canvas.width_m;
  info.canvas_height_m = config_.canvas.height_m;
  return info;
}

Result<ObjectPose> Daemon::GetPose(const std::string& name, std::optional<int64_t> at_ns) {
  std::lock_guard<std::mutex> lock(mu_);
  const ObjectPose* latest = latest_.Find(name);
  if (!latest) {
    for (const ObjectSpec& o : config_.tracker.objects)
      if (o.name == name) return Unavailable("object '" + name + "' has no pose yet");
    return NotFound("no object named '" + name + "'");
  }
  if (!at_ns) return *latest;
  return PoseAtLocked(*latest, *at_ns);
}

Result<ObjectPose> Daemon::PoseAtLocked(const ObjectPose& latest, int64_t t_ns) const {
  auto it = history_.find(latest.name);
  if (it == history_.end() || it->second.empty())
    return Unavailable("object '" + latest.name + "' has not been measured yet");
  Result<PoseSample> s = it->second.At(t_ns);
  if (!s.ok())
    return Status(s.status().code(), "object '" + latest.name + "': " + s.status().message());
  ObjectPose p = latest;
  p.world_from_object = s->world_from_object;
  p.velocity_in_world = s->velocity_in_world;
  p.angular_velocity_in_world = s->angular_velocity_in_world;
  p.tracked = t_ns <= it->second.newest().t_ns;  // extrapolated poses are predictions
  p.stale_age_s = std::max(0.0, NsToSeconds(t_ns - it->second.newest().t_ns));
  return p;
}

std::vector<ObjectInfo> Daemon::ListObjects() { return tracker_->Objects(); }

WorldSnapshot Daemon::GetWorld() { return world_.Snapshot(); }

DaemonStats Daemon::GetStats() {
  DaemonStats s;
  std::lock_guard<std::mutex> lock(mu_);
  const TrackerStats& t = tracker_stats_;
  s.frames = frames_;
  s.rate_hz = rate_hz_;
  s.latency_ms = latency_ms_;
  s.reprojection_rms_px = t.reprojection_rms_px;
  s.blobs = t.blobs;
  s.points = t.points;
  s.source_errors = source_errors_;
  s.pipeline = {t.motion_ms,        t.colour_ms,  t.blob_ms, t.correspondence_ms,
                t.triangulation_ms, t.objects_ms, t.total_ms};
  const std::vector<CameraStatus> cams = source_->camera_status();
  s.cameras.resize(cams.size());
  for (size_t i = 0; i < cams.size(); ++i) {
    CameraStats& c = s.cameras[i];
    c.fps = cams[i].fps;
    c.frames_delivered = cams[i].frames_delivered;
    c.frames_dropped = cams[i].frames_dropped;
    c.connected = cams[i].connected;
    if (i < t.camera_missing_frames.size())
      c.frames_missing = static_cast<uint64_t>(t.camera_missing_frames[i]);
  }
  for (const ObjectPose& p : latest_.objects)
    s.objects.push_back({p.name, p.tracked, p.stale_age_s});
  if (server_) s.server = server_->stats();
  return s;
}

// Runs on the network thread for now (it takes the tracker lock and writes the
// config file); the interface lets it move to the tracking thread.
void Daemon::Teach(const TeachRequest& request, std::function<void(Result<TeachResult>)> done) {
  done(TeachNow(request));
}

Result<TeachResult> Daemon::TeachNow(const TeachRequest& request) {
  FrameSet frames;
  {
    std::lock_guard<std::mutex> lock(mu_);
    frames = latest_frames_;
  }
  Result<TeachResult> r = [&] {
    std::lock_guard<std::mutex> lock(tracker_mu_);
    return tracker_->Teach(frames, request);
  }();
  if (!r.ok()) return r;
  if (config_.path.front() != '<') {  // a real file: keep what was taught
    for (const MarkerSpec& m : tracker_->options().markers) {
      if (m.name != request.marker) continue;
      Status s = StoreMarkerColour(config_.path, m.name, m.colour);
      if (!s.ok()) CVBAR_LOG(kWarn, "trackd", "teach: not stored: %s", s.ToString().c_str());
    }
  }
  CVBAR_LOG(kInfo, "trackd", "taught '%s': hue %.0f..%.0f sat >= %.0f val >= %.0f",
            r->marker.c_str(), r->hue_min, r->hue_max, r->sat_min, r->val_min);
  return r;
}

}  // namespace cvbar
