// The tracking daemon: a frame source feeding the tracker, the world model
// and the pose server, on two threads.
//
//   tracking thread   source.Next() -> Tracker::Process -> world model,
//                     pose histories -> PoseServer::Publish, pose dump,
//                     recording; a health line every stats_interval_s
//   network thread    PoseServer (server/net, Boost.Asio) answering queries
//                     through this class's PoseService methods
//
// A frame set in which a camera delivered nothing is tracked from the
// cameras that did; a source that fails is retried (live) or ends the run
// (offline, at the end of a recording or sequence). Stop() (or SIGINT /
// SIGTERM in TrackdMain) ends the run cleanly: the tracking thread stops
// first, then the server, then everything is freed.
//
// Offline mode runs the pipeline as fast as it can, without a server, and
// writes one JSON line per frame set to --dump-poses (atomically at the end).
#pragma once

#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "server/net/pose_service.h"
#include "server/trackd/config.h"
#include "server/trackd/world_model.h"
#include "server/vision/pose_history.h"

namespace cvbar {

class PoseServer;
class RecordingWriter;

struct RunOptions {
  bool offline = false;    // no server; as fast as possible; ends with the source
  std::string dump_poses;  // JSONL output, one line per frame set
  std::string record;      // record the raw frame sets to this file
  int64_t max_frames = 0;  // stop after this many frame sets; 0: no limit
};

class Daemon final : public PoseService {
 public:
  // Builds the source, the rig and the tracker; errors name the config field.
  static Result<std::unique_ptr<Daemon>> Create(DaemonConfig config, RunOptions run);
  ~Daemon() override;

  // Runs until Stop(), the end of a finite source or max_frames. Returns OK or
  // the error that ended the run.
  Status Run();
  // Thread-safe; Run() returns soon after.
  void Stop() { stop_ = true; }
  // The server's port once Run() has started it (0 before, or offline).
  int port() const { return port_.load(); }

  // PoseService
  ServerInfo Info() const override;
  Result<ObjectPose> GetPose(const std::string& name, std::optional<int64_t> at_ns) override;
  std::vector<ObjectInfo> ListObjects() override;
  DaemonStats GetStats() override;
  WorldSnapshot GetWorld() override;
  void Teach(const TeachRequest& request, std::function<void(Result<TeachResult>)> done) override;

 private:
  Daemon(DaemonConfig config, RunOptions run);
  void OnFrame(const FrameSet& set, const PoseFrame& poses);
  void LogHealth();
  Result<TeachResult> TeachNow(const TeachRequest& request);
  Result<ObjectPose> PoseAtLocked(const ObjectPose& latest, int64_t t_ns) const;

  DaemonConfig config_;
  RunOptions run_;
  std::unique_ptr<FrameSource> source_;
  std::unique_ptr<Tracker> tracker_;
  std::unique_ptr<PoseServer> server_;
  std::unique_ptr<RecordingWriter> recorder_;
  Rig rig_;
  WorldModel world_;
  std::atomic<bool> stop_{false};
  std::atomic<int> port_{0};

  // Guards everything below; held briefly by both threads.
  mutable std::mutex mu_;
  std::mutex tracker_mu_;  // the tracker runs under it; Teach takes it too
  PoseFrame latest_;
  FrameSet latest_frames_;
  std::map<std::string, PoseHistory> history_;  // measured poses, for time queries
  TrackerStats tracker_stats_;
  uint64_t frames_ = 0;
  uint64_t source_errors_ = 0;
  double rate_hz_ = 0.0;
  double latency_ms_ = 0.0;  // capture -> publish, smoothed
  int64_t rate_window_start_ns_ = 0;
  uint64_t rate_window_frames_ = 0;
};

// The cvbar-trackd command line: parses options, loads the config, runs.
int TrackdMain(int argc, char** argv);

}  // namespace cvbar
