#include "server/vision/pose_history.h"

#include <algorithm>
#include <cstdio>
#include <string>

#include "server/base/clock.h"

namespace cvbar {

namespace {

std::string Ms(double seconds) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f ms", seconds * 1e3);
  return buf;
}

}  // namespace

Status PoseHistoryOptions::Check() const {
  if (capacity < 2) return InvalidArgument("history.capacity: must be >= 2");
  if (!(max_extrapolation_s >= 0)) {
    return InvalidArgument("history.max_extrapolation_s: must be >= 0");
  }
  if (!(max_gap_s > 0)) return InvalidArgument("history.max_gap_s: must be > 0");
  return OkStatus();
}

PoseHistory::PoseHistory(const PoseHistoryOptions& options) : options_(options) {
  CVBAR_CHECK(options_.Check().ok());
  ring_.resize(options_.capacity);
}

const PoseSample& PoseHistory::Get(int i) const { return ring_[(head_ + i) % options_.capacity]; }

const PoseSample& PoseHistory::oldest() const {
  CVBAR_CHECK(size_ > 0);
  return Get(0);
}

const PoseSample& PoseHistory::newest() const {
  CVBAR_CHECK(size_ > 0);
  return Get(size_ - 1);
}

void PoseHistory::Clear() {
  head_ = 0;
  size_ = 0;
}

Status PoseHistory::Push(const PoseSample& sample) {
  if (size_ > 0 && sample.t_ns <= newest().t_ns) {
    return InvalidArgument("history: sample at " + std::to_string(sample.t_ns) +
                           " ns is not after the newest at " + std::to_string(newest().t_ns) +
                           " ns");
  }
  if (size_ < options_.capacity) {
    ring_[(head_ + size_) % options_.capacity] = sample;
    ++size_;
  } else {
    ring_[head_] = sample;
    head_ = (head_ + 1) % options_.capacity;
  }
  return OkStatus();
}

Result<PoseSample> PoseHistory::At(int64_t t_ns) const {
  if (size_ == 0) return FailedPrecondition("history: no pose recorded yet");
  const PoseSample& first = oldest();
  const PoseSample& last = newest();
  if (t_ns < first.t_ns) {
    return OutOfRange("history: time is " + Ms(NsToSeconds(first.t_ns - t_ns)) +
                      " before the oldest pose kept (history spans " +
                      Ms(NsToSeconds(last.t_ns - first.t_ns)) + ")");
  }
  if (t_ns >= last.t_ns) {
    const double dt = NsToSeconds(t_ns - last.t_ns);
    if (dt > options_.max_extrapolation_s) {
      return OutOfRange("history: time is " + Ms(dt) +
                        " after the newest pose, beyond history.max_extrapolation_s = " +
                        Ms(options_.max_extrapolation_s));
    }
    PoseSample out = last;
    out.t_ns = t_ns;
    out.world_from_object.translation += last.velocity_in_world * dt;
    if (last.dof == 6) {
      const Eigen::Vector3d r = last.angular_velocity_in_world * dt;
      const double angle = r.norm();
      if (angle > 1e-15) {
        out.world_from_object.rotation = (Eigen::Quaterniond(Eigen::AngleAxisd(angle, r / angle)) *
                                          last.world_from_object.rotation)
                                             .normalized();
      }
    }
    return out;
  }
  // Binary search for the last sample at or before t (exists: t >= oldest).
  int lo = 0, hi = size_ - 1;  // Get(lo).t <= t < Get(hi).t
  while (hi - lo > 1) {
    const int mid = (lo + hi) / 2;
    (Get(mid).t_ns <= t_ns ? lo : hi) = mid;
  }
  const PoseSample& a = Get(lo);
  const PoseSample& b = Get(hi);
  if (t_ns == a.t_ns) return a;
  const double gap = NsToSeconds(b.t_ns - a.t_ns);
  if (gap > options_.max_gap_s) {
    return NotFound("history: no pose at that time (the object was not tracked for " + Ms(gap) +
                    ", above history.max_gap_s = " + Ms(options_.max_gap_s) + ")");
  }
  const double s = static_cast<double>(t_ns - a.t_ns) / static_cast<double>(b.t_ns - a.t_ns);
  PoseSample out;
  out.t_ns = t_ns;
  out.world_from_object.translation =
      (1 - s) * a.world_from_object.translation + s * b.world_from_object.translation;
  out.velocity_in_world = (1 - s) * a.velocity_in_world + s * b.velocity_in_world;
  out.dof = std::max(a.dof, b.dof);
  if (a.dof == 6 && b.dof == 6) {
    out.world_from_object.rotation =
        a.world_from_object.rotation.slerp(s, b.world_from_object.rotation).normalized();
    out.angular_velocity_in_world =
        (1 - s) * a.angular_velocity_in_world + s * b.angular_velocity_in_world;
  } else if (out.dof == 6) {
    const PoseSample& o = a.dof == 6 ? a : b;
    out.world_from_object.rotation = o.world_from_object.rotation;
    out.angular_velocity_in_world = o.angular_velocity_in_world;
  }
  return out;
}

}  // namespace cvbar
