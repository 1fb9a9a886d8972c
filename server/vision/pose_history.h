// A short history of one object's filtered poses, to answer "where was (or
// will be) it at time t".
//
// Concept. The tracker pushes each filtered pose (time-ordered) into a ring
// buffer of fixed capacity; the oldest samples fall out. At(t) answers:
//   oldest <= t <= newest   interpolation between the two samples around t:
//                           position and velocity linearly, orientation by
//                           slerp. Across a gap longer than max_gap_s (the
//                           object was lost) nothing is interpolated:
//                           NOT_FOUND.
//   newest < t <= newest + max_extrapolation_s
//                           prediction from the newest sample at its
//                           (filtered) velocity and angular velocity.
//   beyond that             OUT_OF_RANGE naming history.max_extrapolation_s.
//   t < oldest              OUT_OF_RANGE (the history no longer reaches back).
//   no samples              FAILED_PRECONDITION.
// Units: metres, seconds, int64 ns. Not thread-safe: the owner (the daemon's
// object table) guards it with its own lock.
//
// Example:
//   PoseHistory history({.capacity = 256, .max_extrapolation_s = 0.05});
//   history.Push(sample);                     // each frame
//   Result<PoseSample> p = history.At(t_ns);  // from the query service
#pragma once

#include <cstdint>
#include <vector>

#include "server/base/pose.h"
#include "server/base/status.h"

namespace cvbar {

struct PoseHistoryOptions {
  // Samples kept (at 60 Hz, 256 is about 4 s). >= 2.
  int capacity = 256;
  // How far past the newest sample At() predicts. Seconds, >= 0.
  double max_extrapolation_s = 0.05;
  // Longest gap between two samples that is interpolated. Seconds, > 0.
  double max_gap_s = 0.25;
  // Names the first wrong field, e.g. "history.capacity: must be >= 2".
  Status Check() const;
};

class PoseHistory {
 public:
  // options.Check() must pass (a bug otherwise: CVBAR_CHECK).
  explicit PoseHistory(const PoseHistoryOptions& options = {});

  // Appends a sample; its t_ns must be after the newest one's, or it is
  // rejected (INVALID_ARGUMENT, nothing changes). Drops the oldest when full.
  Status Push(const PoseSample& sample);
  // The pose at t_ns as described above.
  Result<PoseSample> At(int64_t t_ns) const;
  void Clear();

  int size() const { return size_; }
  bool empty() const { return size_ == 0; }
  // Oldest/newest sample; size() > 0 (a bug otherwise).
  const PoseSample& oldest() const;
  const PoseSample& newest() const;

 private:
  const PoseSample& Get(int i) const;  // i-th oldest

  PoseHistoryOptions options_;
  std::vector<PoseSample> ring_;
  int head_ = 0;  // index of the oldest sample
  int size_ = 0;
};

}  // namespace cvbar
