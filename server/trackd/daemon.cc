#include "server/trackd/daemon.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <thread>

#include "server/base/clock.h"
#include "server/base/log.h"
#include "server/net/pose_server.h"
#include "server/sources/pose_generator.h"
#include "server/trackd/console_sink.h"
#include "server/trackd/health_sink.h"
#include "server/trackd/parameters.h"
#include "server/trackd/pose_dump_sink.h"
#include "server/trackd/pose_store.h"
#include "server/trackd/publish_sink.h"
#include "server/trackd/recorder_sink.h"
#include "server/trackd/sd_notify.h"
#include "server/trackd/teach_desk.h"
#include "server/trackd/world_sink.h"

namespace cvbar {

Daemon::Daemon(DaemonConfig config, RunOptions run)
    : config_(std::move(config)), run_(std::move(run)) {}

Daemon::~Daemon() { (void)StopAll(); }

Result<std::unique_ptr<Daemon>> Daemon::Create(DaemonConfig config, RunOptions run) {
  std::unique_ptr<Daemon> d(new Daemon(std::move(config), std::move(run)));
  const DaemonConfig& c = d->config_;
  if (d->run_.offline) d->config_.source.realtime = false;
  CVBAR_ASSIGN_OR_RETURN(d->source_, MakeFrameSource(d->config_.source));
  // source.kind poses: the generator's poses go straight to the sinks, no
  // rig and no tracker (Loop() asks poses_ instead of tracker_).
  d->poses_ = dynamic_cast<const PoseGeneratorSource*>(d->source_.get());
  if (d->poses_) {
    if (!d->run_.record.empty())
      return InvalidArgument(c.path + ": source.kind poses has no images to --record");
    d->objects_ = d->poses_->Objects();
    for (const WorldNode& n : c.world) {
      Status s = d->world_.AddNode(n);
      if (!s.ok()) return InvalidArgument(c.path + ": world: " + s.message());
    }
    return d;
  }
  Rig rig;
  if (!c.calibration.empty()) {
    CVBAR_ASSIGN_OR_RETURN(rig, LoadCalibrationRig(c));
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
  d->params_ = c.tracker;
  d->objects_ = d->tracker_->Objects();
  for (const WorldNode& n : c.world) {
    Status s = d->world_.AddNode(n);
    if (!s.ok()) return InvalidArgument(c.path + ": world: " + s.message());
  }
  d->rig_ = rig;
  return d;
}

Status Daemon::StartSinks() {
  // Frame-set sinks.
  TeachDesk::Store store;
  if (config_.path.front() != '<') {  // a real file: keep what was taught
    const std::string path = config_.path;
    store = [path](const std::vector<MarkerSpec>& retuned) {
      return StoreMarkerColours(path, retuned);
    };
  }
  teach_ = std::make_unique<TeachDesk>(std::move(store));
  frame_fanout_.push_back(teach_.get());
  if (!run_.record.empty())
    frame_sinks_.push_back(std::make_unique<RecorderSink>(run_.record, rig_));

  // Tracker sinks, in push order: the state queries read first, then the
  // world, the network, the files and the log.
  PoseStore::Options po;
  po.history_capacity =
      static_cast<int>(std::clamp(config_.history_s * config_.source.fps * 1.25, 16.0, 1e5));
  po.max_extrapolation_s = config_.max_extrapolation_s;
  std::vector<std::string> names;
  for (const ObjectInfo& o : objects_) names.push_back(o.name);
  store_ = std::make_unique<PoseStore>(po, std::move(names));
  tracker_fanout_.push_back(store_.get());
  tracker_sinks_.push_back(std::make_unique<WorldSink>(&world_));
  if (server_) tracker_sinks_.push_back(std::make_unique<PublishSink>(server_.get(), &world_));
  if (config_.console.enabled && !run_.offline) {  // the operator console (server/console)
    CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<ConsoleSink> console,
                           ConsoleSink::Create(config_, rig_, *source_, this));
    tracker_sinks_.push_back(std::move(console));
  }
  if (!run_.dump_poses.empty()) {
    CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<PoseDumpSink> dump,
                           PoseDumpSink::Create(run_.dump_poses));
    tracker_sinks_.push_back(std::move(dump));
  }
  HealthSink::Options ho;
  ho.interval_s = config_.stats_interval_s;
  ho.capture_clock_is_local = config_.source.realtime;
  health_ = std::make_unique<HealthSink>(ho, [this] { return GetStats(); });

  for (auto& s : frame_sinks_) frame_fanout_.push_back(s.get());
  for (auto& s : tracker_sinks_) tracker_fanout_.push_back(s.get());
  tracker_fanout_.push_back(health_.get());
  return OkStatus();
}

Status Daemon::Run() {
  CVBAR_RETURN_IF_ERROR(source_->Start());
  // Some sources (recordings) know their cameras only once started.
  if (static_cast<int>(rig_.cameras.size()) != source_->camera_count()) {
    source_->Stop();
    return InvalidArgument(config_.path + ": calibration has " +
                           std::to_string(rig_.cameras.size()) + " cameras but the source has " +
                           std::to_string(source_->camera_count()));
  }
  CVBAR_LOG(kInfo, "trackd", "source: %s", source_->Describe().c_str());
  if (!run_.offline) {
    server_ = std::make_unique<PoseServer>(this, config_.network.ServerOptions());
  }
  Status result = StartSinks();
  running_ = result.ok();
  if (result.ok() && server_) {
    result = server_->Start();
    if (result.ok()) {
      port_ = server_->port();
      CVBAR_LOG(kInfo, "trackd", "serving cvbar.v1 on %s:%d", config_.network.bind_address.c_str(),
                port_.load());
      // Type=notify (server/trackd/systemd): ready once queries are answered.
      const std::string ready = "READY=1\nSTATUS=serving cvbar.v1 on " +
                                config_.network.bind_address + ":" + std::to_string(port_.load());
      if (Status n = NotifySystemd(ready); !n.ok())
        CVBAR_LOG(kWarn, "trackd", "sd_notify: %s", n.message().c_str());
    }
  }
  const int64_t t_start = MonotonicNowNs();
  if (result.ok()) result = Loop();
  if (server_) (void)NotifySystemd("STOPPING=1");
  const double elapsed_s = NsToSeconds(MonotonicNowNs() - t_start);
  const uint64_t frames = health_ ? health_->frames() : 0;
  const double pipeline_ms = tracker_ ? tracker_->stats().total_ms : 0.0;
  Status stopped = StopAll();
  if (result.ok()) result = stopped;
  std::fprintf(stderr,
               "cvbar-trackd: %llu frame sets in %.2f s = %.1f frame sets/s; "
               "pipeline %.3f ms per set\n",
               static_cast<unsigned long long>(frames), elapsed_s,
               elapsed_s > 0 ? frames / elapsed_s : 0.0, pipeline_ms);
  return result;
}

Status Daemon::Loop() {
  uint64_t frames = 0;
  while (!stop_) {
    if (tracker_) {  // between frame sets: the tracker is idle (none for source.kind poses)
      ApplyParameters();
      teach_->Serve(tracker_.get());
    }
    Result<FrameSet> set = source_->Next();
    if (!set.ok()) {
      if (set.status().code() == StatusCode::kOutOfRange) {
        CVBAR_LOG(kInfo, "trackd", "source ended: %s", set.status().message().c_str());
        return OkStatus();
      }
      if (set.status().code() == StatusCode::kCancelled && stop_) return OkStatus();
      CVBAR_RETURN_IF_ERROR(OnSourceError(set.status()));
      continue;
    }
    set->t_receive_ns = MonotonicNowNs();
    PoseFrame poses = poses_ ? poses_->Poses(*set) : tracker_->Process(*set);
    poses.t_receive_ns = set->t_receive_ns;
    poses.t_publish_ns = MonotonicNowNs();
    for (FrameSetSink* sink : frame_fanout_) CVBAR_RETURN_IF_ERROR(sink->Push(*set));
    static const TrackerStats kNoPipeline;  // source.kind poses
    const TrackerOutput out{*set, poses, tracker_ ? tracker_->stats() : kNoPipeline,
                            tracker_.get()};
    for (TrackerSink* sink : tracker_fanout_) CVBAR_RETURN_IF_ERROR(sink->Push(out));
    if (run_.max_frames > 0 && static_cast<int64_t>(++frames) >= run_.max_frames) break;
  }
  return OkStatus();
}

Status Daemon::OnSourceError(const Status& error) {
  ++source_errors_;
  if (!source_->live()) {
    // Files and recordings do not heal: retrying would spin on the same frame.
    return Status(error.code(), "source: " + error.message());
  }
  const int64_t now = MonotonicNowNs();
  if (error.message() != last_source_error_ || now - last_source_log_ns_ > SecondsToNs(10.0)) {
    if (unlogged_source_errors_ > 0) {
      CVBAR_LOG(kWarn, "trackd", "source: %s (and %llu more errors since the last report)",
                error.ToString().c_str(), static_cast<unsigned long long>(unlogged_source_errors_));
    } else {
      CVBAR_LOG(kWarn, "trackd", "source: %s", error.ToString().c_str());
    }
    last_source_error_ = error.message();
    last_source_log_ns_ = now;
    unlogged_source_errors_ = 0;
  } else {
    ++unlogged_source_errors_;
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  return OkStatus();
}

Status Daemon::StopAll() {
  // Phase 1: stop every thread and close every file, in pipeline order.
  if (source_) source_->Stop();
  if (server_) server_->Stop();
  running_ = false;
  Status first;
  auto keep = [&first](Status s) {
    if (first.ok() && !s.ok()) first = std::move(s);
  };
  for (FrameSetSink* sink : frame_fanout_) keep(sink->Stop());
  for (TrackerSink* sink : tracker_fanout_) keep(sink->Stop());
  frame_fanout_.clear();
  tracker_fanout_.clear();
  return first;  // phase 2: the members are freed by the destructor
}

ServerInfo Daemon::Info() const {
  ServerInfo info;
  info.server_name = config_.name;
  info.capabilities = {
      "pose-stream", "get-pose",      "get-pose-at", "list-objects", "get-stats",        "world",
      "teach",       "set-parameter", "clock-sync",  "udp-stream",   "subscribe-options"};
  info.canvas_width_m = config_.canvas.width_m;
  info.canvas_height_m = config_.canvas.height_m;
  return info;
}

Result<ObjectPose> Daemon::GetPose(const std::string& name, std::optional<int64_t> at_ns) {
  if (!running_) return Unavailable("the daemon is not running");
  return store_->GetPose(name, at_ns);
}

std::vector<ObjectInfo> Daemon::ListObjects() { return objects_; }

WorldSnapshot Daemon::GetWorld() { return world_.Snapshot(); }

DaemonStats Daemon::GetStats() {
  DaemonStats s;
  s.source_errors = source_errors_;
  if (!running_) return s;
  const std::vector<CameraStatus> cams = source_->camera_status();
  s.cameras.resize(cams.size());
  for (size_t i = 0; i < cams.size(); ++i) {
    CameraStats& c = s.cameras[i];
    c.fps = cams[i].fps;
    c.frames_delivered = cams[i].frames_delivered;
    c.frames_dropped = cams[i].frames_dropped;
    c.connected = cams[i].connected;
  }
  health_->Fill(&s);
  s.objects = store_->ObjectStatsNow();
  if (server_) s.server = server_->stats();
  return s;
}

void Daemon::Teach(const TeachRequest& request, std::function<void(Result<TeachResult>)> done) {
  if (!running_) {
    done(Unavailable("teach: the daemon is not running"));
    return;
  }
  if (poses_) {  // not tracker_, which the tracking thread replaces
    done(FailedPrecondition("teach: source.kind poses has no images to teach from"));
    return;
  }
  teach_->Submit(request, std::move(done));
}

Result<Parameter> Daemon::SetParameter(const std::string& key, const std::string& value) {
  // poses_, not tracker_: the tracking thread replaces tracker_ at any time.
  if (poses_) {
    return FailedPrecondition("set " + key +
                              ": source.kind poses generates poses; there is no tracker to tune");
  }
  std::lock_guard<std::mutex> lock(params_mu_);
  Parameter now;
  CVBAR_RETURN_IF_ERROR(SetTrackerParameter(key, value, &params_, &now));
  params_changed_ = true;
  CVBAR_LOG(kInfo, "trackd", "parameter %s = %s (applied from the next frame set; not stored)",
            now.key.c_str(), now.value.c_str());
  return now;
}

std::vector<Parameter> Daemon::ListParameters() {
  std::lock_guard<std::mutex> lock(params_mu_);
  return ListTrackerParameters(params_);
}

void Daemon::ApplyParameters() {
  TrackerOptions options;
  {
    std::lock_guard<std::mutex> lock(params_mu_);
    if (!params_changed_) return;
    options = params_;
    params_changed_ = false;
  }
  // The options as set, with the colours taught meanwhile (teaching changes
  // only the markers, on this thread).
  options.markers = tracker_->options().markers;
  Result<std::unique_ptr<Tracker>> rebuilt = Tracker::Create(options, rig_);
  if (!rebuilt.ok()) {
    CVBAR_LOG(kWarn, "trackd", "parameters not applied: %s", rebuilt.status().ToString().c_str());
    return;
  }
  tracker_ = std::move(rebuilt).value();
}

}  // namespace cvbar
