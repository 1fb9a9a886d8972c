// The tracking daemon: a pipeline from a frame source through the tracker to
// sinks (sink.h), and the pose service the network layer answers from.
//
//   tracking thread   source.Next() -> Tracker::Process -> fan-out:
//                       frame-set sinks  recorder (--record), teach desk
//                       tracker sinks    pose store (queries), world model,
//                                        publisher (pose server), pose dump
//                                        (--dump-poses), health log
//                     and, between frame sets, the teach requests queued
//   network thread    PoseServer (server/net, Boost.Asio) answering queries
//                     through this class's PoseService methods, which read
//                     the sinks' state under their own short locks
//   worker threads    the teach desk's store, the source's capture threads
//
// The tracker is touched only by the tracking thread: nothing waits on it.
// The network thread never reads tracker_ (the tracking thread replaces it
// when parameters change); whether there is a tracker at all is poses_,
// fixed at Create.
//
// Errors of the source: OUT_OF_RANGE ends the run (exit 0); a source that is
// not live (files, recordings, the synthetic rig) is damaged for good after
// any other error, which ends the run with that error (the frame named, exit
// non-zero) after the frame sets before it were tracked, dumped and
// recorded; a live source (cameras) is retried, its errors counted and
// logged once per distinct message and then every 10 s at most.
//
// Start order, so that no query can see a half-started source: the source
// starts, then the sinks are built, then the server starts listening, and
// only then READY=1 goes to systemd (sd_notify.h; STOPPING=1 when it ends).
// Stop() (or SIGINT / SIGTERM in TrackdMain, trackd_cli.h) ends the run; teardown is
// two-phase: the source stops, the server stops (no query runs after it),
// the sinks stop in order (files closed, the teach desk's worker joined,
// waiting teach requests answered CANCELLED); then everything is freed.
//
// Offline mode runs the pipeline as fast as it can, without a server.
//
// source.kind poses (server/sources/pose_generator.h) replaces the tracker:
// the generator's known paths are pushed to the same tracker sinks, so the
// pose store, the stream and --dump-poses see them as tracked objects; there
// are no images to --record or teach from.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "server/net/pose_service.h"
#include "server/trackd/config.h"
#include "server/trackd/sink.h"
#include "server/trackd/world_model.h"

namespace cvbar {

class HealthSink;
class PoseGeneratorSource;
class PoseServer;
class PoseStore;
class TeachDesk;

struct RunOptions {
  bool offline = false;    // no server; as fast as possible; ends with the source
  std::string dump_poses;  // JSONL output, one line per frame set, streamed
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

  // PoseService (network thread; never blocks on the tracker or the disk)
  ServerInfo Info() const override;
  Result<ObjectPose> GetPose(const std::string& name, std::optional<int64_t> at_ns) override;
  std::vector<ObjectInfo> ListObjects() override;
  DaemonStats GetStats() override;
  WorldSnapshot GetWorld() override;
  void Teach(const TeachRequest& request, std::function<void(Result<TeachResult>)> done) override;
  // Run-time tracking parameters (server/trackd/parameters.h): validated
  // here by the config file's checks, then handed to the tracking thread,
  // which rebuilds the tracker with them between frame sets (the filters and
  // the motion background restart; taught colours are kept). Not written to
  // the config file. What waits for the tracking thread is one snapshot of
  // the options, not a queue of changes: any number of sets while it is
  // stalled costs no memory and is applied as one rebuild, the last value of
  // each key winning. FAILED_PRECONDITION for source.kind poses.
  Result<Parameter> SetParameter(const std::string& key, const std::string& value) override;
  std::vector<Parameter> ListParameters() override;

 private:
  Daemon(DaemonConfig config, RunOptions run);
  Status StartSinks();
  Status Loop();
  Status StopAll();
  // Tracking thread, between frame sets: applies the parameters set since.
  void ApplyParameters();
  // A source error: OK to go on (live), or the status that ends the run.
  Status OnSourceError(const Status& error);

  DaemonConfig config_;
  RunOptions run_;
  std::unique_ptr<FrameSource> source_;
  std::unique_ptr<Tracker> tracker_;  // tracking thread only; null for source.kind poses
  // source_ when it is the load generator; fixed at Create, so any thread may
  // read it (and ask it, rather than tracker_, whether there is a tracker).
  const PoseGeneratorSource* poses_ = nullptr;
  Rig rig_;
  std::vector<ObjectInfo> objects_;  // what ListObjects answers; fixed at Create
  WorldModel world_;
  std::unique_ptr<PoseServer> server_;
  std::unique_ptr<PoseStore> store_;
  std::unique_ptr<HealthSink> health_;
  std::unique_ptr<TeachDesk> teach_;
  std::vector<std::unique_ptr<FrameSetSink>> frame_sinks_;   // owned, besides teach_
  std::vector<std::unique_ptr<TrackerSink>> tracker_sinks_;  // owned, besides store_, health_
  std::vector<FrameSetSink*> frame_fanout_;                  // in push order
  std::vector<TrackerSink*> tracker_fanout_;
  std::atomic<bool> stop_{false};
  // SetParameter: the options as set (what ListParameters shows) and whether
  // the tracking thread has yet to apply them, under params_mu_. A flag, not
  // a queue: the pending state is bounded by construction.
  std::mutex params_mu_;
  TrackerOptions params_;
  bool params_changed_ = false;
  std::atomic<int> port_{0};
  std::atomic<bool> running_{false};  // the source has started and the sinks exist
  std::atomic<uint64_t> source_errors_{0};
  std::string last_source_error_;  // tracking thread only
  int64_t last_source_log_ns_ = 0;
  uint64_t unlogged_source_errors_ = 0;
};

}  // namespace cvbar
