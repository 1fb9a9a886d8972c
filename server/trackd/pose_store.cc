#include "server/trackd/pose_store.h"

#include <algorithm>

#include "server/base/clock.h"

namespace cvbar {

PoseStore::PoseStore(Options options, std::vector<std::string> objects)
    : options_(options), objects_(std::move(objects)) {}

Status PoseStore::Push(const TrackerOutput& output) {
  const PoseFrame& poses = output.poses;
  std::lock_guard<std::mutex> lock(mu_);
  latest_ = poses;
  for (const ObjectPose& p : poses.objects) {
    if (!p.tracked) continue;
    auto it = history_.find(p.name);
    if (it == history_.end()) {
      PoseHistoryOptions ho;
      ho.capacity = options_.history_capacity;
      ho.max_extrapolation_s = options_.max_extrapolation_s;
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
  return OkStatus();
}

Result<ObjectPose> PoseStore::GetPose(const std::string& name, std::optional<int64_t> at_ns) const {
  std::lock_guard<std::mutex> lock(mu_);
  const ObjectPose* latest = latest_.Find(name);
  if (!latest) {
    if (std::find(objects_.begin(), objects_.end(), name) != objects_.end())
      return Unavailable("object '" + name + "' has no pose yet");
    return NotFound("no object named '" + name + "'");
  }
  if (!at_ns) return *latest;
  auto it = history_.find(name);
  if (it == history_.end() || it->second.empty())
    return Unavailable("object '" + name + "' has not been measured yet");
  Result<PoseSample> s = it->second.At(*at_ns);
  if (!s.ok()) return Status(s.status().code(), "object '" + name + "': " + s.status().message());
  ObjectPose p = *latest;
  p.world_from_object = s->world_from_object;
  p.velocity_in_world = s->velocity_in_world;
  p.angular_velocity_in_world = s->angular_velocity_in_world;
  const int64_t newest = it->second.newest().t_ns;
  p.tracked = *at_ns <= newest;  // extrapolated poses are predictions
  p.stale_age_s = std::max(0.0, NsToSeconds(*at_ns - newest));
  return p;
}

std::vector<ObjectStats> PoseStore::ObjectStatsNow() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<ObjectStats> out;
  for (const ObjectPose& p : latest_.objects) out.push_back({p.name, p.tracked, p.stale_age_s});
  return out;
}

}  // namespace cvbar
