// WorldModel: the scene graph of real and virtual objects.
//
// Every node has a pose relative to its parent (the world root when it has
// none). Real nodes stand for physical things: a real node bound to a tracked
// object takes that object's pose in the world each frame; an unbound real
// node (a camera mount, the canvas) is fixed relative to its real parent.
// Virtual nodes (meshes with a material) hang below real or virtual nodes and
// follow them: a virtual tool on a tracked wand moves with the wand.
//
// Invariant: no real node is attached below a virtual one -- what the
// tracker measures can drive the virtual world, never the other way round.
// AddNode() refuses such a graph, as it refuses duplicate names, unknown
// parents and cycles.
//
//   WorldModel world;
//   world.AddNode({.name = "wand", .kind = "real", .tracked_object = "wand"});
//   world.AddNode({.name = "probe", .kind = "virtual", .parent = "wand",
//                  .mesh = "probe.obj", .position_in_parent = {0, 0, -0.1}});
//   world.UpdateFromPoses(frame);
//   WorldSnapshot s = world.Snapshot();   // world poses resolved
//
// Thread-safe: the tracking thread updates, the network thread snapshots.
#pragma once

#include <mutex>
#include <string>
#include <vector>

#include "server/base/pose.h"
#include "server/base/service_types.h"
#include "server/base/status.h"

namespace cvbar {

class WorldModel {
 public:
  // Adds a node; kind must be "real" or "virtual". The parent must exist.
  // Bumps version(). Fails with INVALID_ARGUMENT naming the node.
  Status AddNode(WorldNode node);
  // Moves a node below another (empty: the root). Refuses a real node below a
  // virtual one and cycles.
  Status Attach(const std::string& name, const std::string& parent);
  // Real nodes bound to tracked objects take their poses from the frame.
  // Objects not in the frame keep their last pose.
  void UpdateFromPoses(const PoseFrame& frame);
  // The graph with every node's world pose resolved, parents before children.
  WorldSnapshot Snapshot() const;
  // Structure version: bumps on AddNode/Attach, not on pose updates.
  uint64_t version() const;

 private:
  int IndexOf(const std::string& name) const;  // -1 when absent
  bool IsAncestor(int maybe_ancestor, int node) const;
  bool HasVirtualAncestor(int parent) const;

  mutable std::mutex mu_;
  std::vector<WorldNode> nodes_;  // parents precede children
  uint64_t version_ = 0;
};

}  // namespace cvbar
