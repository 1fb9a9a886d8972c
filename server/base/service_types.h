// Plain types of the pose service's queries, shared by the daemon, the
// network layers and the clients. proto/cvbar.proto mirrors them on the wire.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "server/base/pose.h"

namespace cvbar {

// What a server says about itself when a client connects.
struct ServerInfo {
  uint32_t protocol_version = 1;
  std::string server_name;
  std::vector<std::string> capabilities;  // e.g. "pose-stream", "get-pose", "teach"
  double canvas_width_m = 0.0;            // the world frame's canvas, metres
  double canvas_height_m = 0.0;
};

struct ObjectInfo {
  std::string name;
  std::string kind;  // "head", "point", "rigid"
  int dof = 3;
};

// One node of the world model (scene graph).
struct WorldNode {
  std::string name;
  std::string kind;            // "real" (driven by tracking) or "virtual"
  std::string parent;          // empty for a child of the world root
  std::string tracked_object;  // real nodes: the tracked object driving it
  std::string mesh;            // virtual nodes
  std::string material;        // virtual nodes
  Eigen::Vector3d position_in_parent = Eigen::Vector3d::Zero();
  Eigen::Quaterniond parent_from_node = Eigen::Quaterniond::Identity();
  // Resolved pose in the world, filled when the graph is queried.
  Eigen::Vector3d position_in_world = Eigen::Vector3d::Zero();
  Eigen::Quaterniond world_from_node = Eigen::Quaterniond::Identity();
};

struct WorldSnapshot {
  uint64_t version = 0;  // bumps when the graph changes
  std::vector<WorldNode> nodes;
};

// Daemon health: named figures (rates in Hz, latencies in ms, counters).
struct Stats {
  std::map<std::string, double> values;
};

// Teaching a marker's colour from pixels of one camera's latest frame.
struct TeachRequest {
  int camera = 0;
  int x = 0, y = 0, width = 1, height = 1;  // image rectangle, pixels
  std::string marker;
};

struct TeachResult {
  std::string marker;
  double hue_min = 0, hue_max = 0, sat_min = 0, val_min = 0;  // OpenCV ranges (hue 0..180)
};

}  // namespace cvbar
