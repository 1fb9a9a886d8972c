// FakePoseService: a deterministic in-memory PoseService for the network
// tests (server, client, CLI). It stands in for the daemon, not for the
// network: everything on the wire is the real thing.
//
//   head  (6 dof, tracked)   wand (3 dof, stale)   -- plus whatever Set() adds
//   GetPose(name, at_ns): NOT_FOUND "no object named 'x'"; with at_ns the
//     position is extrapolated by velocity * (at_ns - kRefNs)
//   GetPose("slow"): sleeps slow_ms first; GetPose("throw"): throws
//   GetStats: rate 59.94 Hz, latency 4.5 ms, two cameras, head tracked, wand
//     not (the server adds server.*)
//   Teach: OUT_OF_RANGE for camera >= 2, else echoes the rectangle into the
//     thresholds (hue_min = x, hue_max = x + w, sat_min = y, val_min = h);
//     answers at once, or, with defer_teach set, when the test calls
//     FinishTeaches() (from its own thread, as a daemon would);
//     marker "throw": throws before answering
#pragma once

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <functional>
#include <map>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "server/net/pose_service.h"

namespace cvbar::nettest {

inline constexpr int64_t kRefNs = 1'000'000'000;

// Polls `cond` every millisecond until it holds (true) or timeout_ms passes.
inline bool WaitUntil(const std::function<bool()>& cond, int timeout_ms = 5000) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (!cond()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

inline ObjectPose MakePose(const std::string& name, double k, int dof, bool tracked) {
  ObjectPose p;
  p.name = name;
  p.world_from_object.translation = Eigen::Vector3d(0.1 + k, -0.05 * k, 0.8 + 0.001 * k);
  p.world_from_object.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.3 + 0.01 * k, Eigen::Vector3d(1, 2, 3).normalized()));
  p.velocity_in_world = Eigen::Vector3d(0.25, -0.125, 0.5);
  p.raw_world_from_object.translation =
      p.world_from_object.translation + Eigen::Vector3d(0.001, 0, -0.001);
  p.tracked = tracked;
  p.stale_age_s = tracked ? 0.0 : 0.5;
  p.dof = dof;
  return p;
}

// A frame whose contents follow from seq, so receivers can check every field.
inline PoseFrame MakeFrame(uint64_t seq, int objects = 3) {
  PoseFrame f;
  f.seq = seq;
  f.t_capture_ns = kRefNs + static_cast<int64_t>(seq) * 16'666'667;
  f.t_receive_ns = f.t_capture_ns + 1'000'000;
  f.t_publish_ns = f.t_capture_ns + 3'000'000;
  for (int i = 0; i < objects; ++i)
    f.objects.push_back(
        MakePose("obj" + std::to_string(i), static_cast<double>(seq) + i, i == 0 ? 6 : 3, i != 2));
  return f;
}

class FakePoseService : public PoseService {
 public:
  FakePoseService() {
    info_.protocol_version = 1;
    info_.server_name = "fake-trackd";
    info_.capabilities = {"pose-stream", "get-pose", "teach"};
    info_.canvas_width_m = 2.4;
    info_.canvas_height_m = 1.8;
    Set(MakePose("head", 0.0, 6, true));
    Set(MakePose("wand", 1.0, 3, false));
    stats_.rate_hz = 59.94;
    stats_.latency_ms = 4.5;
    stats_.frames = 1234;
    stats_.pipeline.motion_ms = 0.75;
    stats_.cameras.resize(2);
    stats_.cameras[0].fps = 60;
    stats_.cameras[0].connected = true;
    stats_.cameras[1].fps = 59.5;
    stats_.cameras[1].frames_dropped = 3;
    stats_.objects = {{"head", true, 0.0}, {"wand", false, 0.5}};
    world_.version = 3;
    WorldNode n;
    n.name = "head_node";
    n.kind = "real";
    n.tracked_object = "head";
    n.world_from_node.translation = Eigen::Vector3d(0.1, 0, 0.8);
    world_.nodes.push_back(n);
    n = WorldNode{};
    n.name = "skull";
    n.kind = "virtual";
    n.parent = "head_node";
    n.mesh = "ch2.nii.gz";
    n.material = "bone";
    n.parent_from_node.translation = Eigen::Vector3d(0, -0.1, -0.05);
    world_.nodes.push_back(n);
  }

  void Set(const ObjectPose& p) {
    std::lock_guard<std::mutex> lock(mu_);
    poses_[p.name] = p;
  }
  void SetWorld(const WorldSnapshot& w) {
    std::lock_guard<std::mutex> lock(mu_);
    world_ = w;
  }

  ServerInfo Info() const override {
    std::lock_guard<std::mutex> lock(mu_);
    return info_;
  }

  Result<ObjectPose> GetPose(const std::string& name, std::optional<int64_t> at_ns) override {
    ++get_pose_calls;
    if (name == "slow") {
      std::this_thread::sleep_for(std::chrono::milliseconds(slow_ms));
      return MakePose("slow", 9.0, 3, true);
    }
    if (name == "throw") throw std::runtime_error("synthetic failure");
    std::lock_guard<std::mutex> lock(mu_);
    auto it = poses_.find(name);
    if (it == poses_.end()) return NotFound("no object named '" + name + "'");
    ObjectPose p = it->second;
    if (at_ns)
      p.world_from_object.translation +=
          p.velocity_in_world * (static_cast<double>(*at_ns - kRefNs) * 1e-9);
    return p;
  }

  std::vector<ObjectInfo> ListObjects() override {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<ObjectInfo> out;
    for (const auto& [name, p] : poses_)
      out.push_back({name, name == "head" ? "head" : (p.dof == 6 ? "rigid" : "point"), p.dof});
    return out;
  }

  DaemonStats GetStats() override {
    std::lock_guard<std::mutex> lock(mu_);
    return stats_;
  }

  WorldSnapshot GetWorld() override {
    std::lock_guard<std::mutex> lock(mu_);
    return world_;
  }

  void Teach(const TeachRequest& r, std::function<void(Result<TeachResult>)> done) override {
    if (r.marker == "throw") throw std::runtime_error("synthetic teach failure");
    Result<TeachResult> result = TeachNow(r);
    if (!defer_teach) {
      done(std::move(result));
      return;
    }
    std::lock_guard<std::mutex> lock(mu_);
    deferred_.emplace_back(std::move(done), std::move(result));
  }

  // One parameter, "filter.beta", a number >= 0 (as a daemon would check it).
  Result<Parameter> SetParameter(const std::string& key, const std::string& value) override {
    if (key != "filter.beta") return NotFound("no parameter '" + key + "'");
    char* end = nullptr;
    const double v = std::strtod(value.c_str(), &end);
    if (value.empty() || *end != '\0' || !(v >= 0))
      return InvalidArgument(key + " = '" + value + "': must be a number >= 0");
    std::lock_guard<std::mutex> lock(mu_);
    beta_ = value;
    return Parameter{key, beta_, "filter gain (>= 0)"};
  }
  std::vector<Parameter> ListParameters() override {
    std::lock_guard<std::mutex> lock(mu_);
    return {{"filter.beta", beta_, "filter gain (>= 0)"}};
  }

  // Teach calls waiting for FinishTeaches() (defer_teach).
  size_t pending_teaches() const {
    std::lock_guard<std::mutex> lock(mu_);
    return deferred_.size();
  }
  // Answers every deferred Teach, on the caller's thread.
  void FinishTeaches() {
    std::vector<std::pair<std::function<void(Result<TeachResult>)>, Result<TeachResult>>> todo;
    {
      std::lock_guard<std::mutex> lock(mu_);
      todo.swap(deferred_);
    }
    for (auto& [done, result] : todo) done(std::move(result));
  }

  std::atomic<int> get_pose_calls{0};
  int slow_ms = 300;
  std::atomic<bool> defer_teach{false};

 private:
  mutable std::mutex mu_;
  ServerInfo info_;
  std::map<std::string, ObjectPose> poses_;
  DaemonStats stats_;
  WorldSnapshot world_;
  std::string beta_ = "40";
  std::vector<std::pair<std::function<void(Result<TeachResult>)>, Result<TeachResult>>> deferred_;

  static Result<TeachResult> TeachNow(const TeachRequest& r) {
    if (r.camera >= 2)
      return OutOfRange("camera " + std::to_string(r.camera) + ": the rig has 2 cameras");
    return TeachResult{r.marker, static_cast<double>(r.x), static_cast<double>(r.x + r.width),
                       static_cast<double>(r.y), static_cast<double>(r.height)};
  }
};

}  // namespace cvbar::nettest
