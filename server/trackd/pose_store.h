// PoseStore: the daemon's memory of poses, for queries from the network
// thread. A TrackerSink that keeps the newest PoseFrame and, per tracked
// object, a short PoseHistory of its filtered poses at their capture times,
// so "where was the head at t" is answered by interpolation and "where will
// it be" by prediction within max_extrapolation_s (see pose_history.h).
//
// Thread-safe: Push() on the tracking thread, the queries from any thread,
// each under one short lock.
#pragma once

#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "server/base/service_types.h"
#include "server/trackd/sink.h"
#include "server/vision/pose_history.h"

namespace cvbar {

class PoseStore final : public TrackerSink {
 public:
  struct Options {
    int history_capacity = 256;        // samples kept per object
    double max_extrapolation_s = 0.1;  // how far past the newest sample GetPose predicts
  };
  // `objects`: every object name the tracker can publish, to tell "not yet
  // seen" (UNAVAILABLE) from "no such object" (NOT_FOUND).
  PoseStore(Options options, std::vector<std::string> objects);

  Status Push(const TrackerOutput& output) override;

  // The latest pose of `name`, or (at_ns given) its pose at that daemon time.
  Result<ObjectPose> GetPose(const std::string& name, std::optional<int64_t> at_ns) const;
  // Tracked flag and staleness of every object in the latest frame.
  std::vector<ObjectStats> ObjectStatsNow() const;

 private:
  Options options_;
  std::vector<std::string> objects_;
  mutable std::mutex mu_;
  PoseFrame latest_;
  std::map<std::string, PoseHistory> history_;
};

}  // namespace cvbar
