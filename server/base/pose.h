// Plain pose types shared by the tracker, the network layers and the renderer.
// The wire format (proto/cvbar.proto) is converted to and from these structs
// only inside the network layers, so nothing else includes protobuf headers.
//
// Frames and units: metres; the world frame is the canvas frame (origin at the
// canvas centre, x right, y up, z towards the viewer); orientations are unit
// quaternions world_from_object stored (w, x, y, z); times int64 ns on the
// daemon's CLOCK_MONOTONIC.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "server/base/rigid3.h"

namespace cvbar {

// A pose at one time with its rates: what a filter estimates and a pose
// history keeps.
struct PoseSample {
  int64_t t_ns = 0;
  Rigid3d world_from_object;
  Eigen::Vector3d velocity_in_world = Eigen::Vector3d::Zero();          // m/s, of the origin
  Eigen::Vector3d angular_velocity_in_world = Eigen::Vector3d::Zero();  // rad/s
  int dof = 3;  // 6: rotation and angular velocity are estimated; 3: rotation is identity
};

struct ObjectPose {
  std::string name;
  Rigid3d world_from_object;  // filtered, at the capture time; rotation identity when dof 3
  // This frame's unfiltered measurement (triangulation / Kabsch), equal to
  // world_from_object when the object has no filter.
  Rigid3d raw_world_from_object;
  Eigen::Vector3d velocity_in_world = Eigen::Vector3d::Zero();          // m/s, filtered
  Eigen::Vector3d angular_velocity_in_world = Eigen::Vector3d::Zero();  // rad/s, filtered
  bool tracked = false;      // false: pose is the last known one (stale)
  double stale_age_s = 0.0;  // age of the last measurement; 0 when tracked
  int dof = 3;               // 3: point, 6: rigid body (orientation valid)
};

struct PoseFrame {
  uint64_t seq = 0;
  int64_t t_capture_ns = 0;  // mid-exposure of the camera frames used
  int64_t t_receive_ns = 0;  // when the daemon had those frames (0: unknown)
  int64_t t_publish_ns = 0;  // when the daemon sent this frame
  std::vector<ObjectPose> objects;

  const ObjectPose* Find(const std::string& name) const {
    for (const auto& o : objects)
      if (o.name == name) return &o;
    return nullptr;
  }
};

}  // namespace cvbar
