#include "server/trackd/world_model.h"

#include <algorithm>

namespace cvbar {

int WorldModel::IndexOf(const std::string& name) const {
  for (size_t i = 0; i < nodes_.size(); ++i)
    if (nodes_[i].name == name) return static_cast<int>(i);
  return -1;
}

bool WorldModel::IsAncestor(int maybe_ancestor, int node) const {
  for (int i = node; i >= 0; i = IndexOf(nodes_[i].parent))
    if (i == maybe_ancestor) return true;
  return false;
}

bool WorldModel::HasVirtualAncestor(int parent) const {
  for (int i = parent; i >= 0; i = IndexOf(nodes_[i].parent))
    if (nodes_[i].kind == "virtual") return true;
  return false;
}

Status WorldModel::AddNode(WorldNode node) {
  std::lock_guard<std::mutex> lock(mu_);
  const std::string where = "world node '" + node.name + "'";
  if (node.name.empty()) return InvalidArgument("world node: name: must not be empty");
  if (node.kind != "real" && node.kind != "virtual") {
    return InvalidArgument(where + ": kind: must be 'real' or 'virtual', not '" + node.kind + "'");
  }
  if (IndexOf(node.name) >= 0) return InvalidArgument(where + ": name: already defined");
  if (node.kind == "virtual" && !node.tracked_object.empty()) {
    return InvalidArgument(where + ": object: only a real node can be driven by tracking");
  }
  int parent = -1;
  if (!node.parent.empty()) {
    parent = IndexOf(node.parent);
    if (parent < 0) {
      return InvalidArgument(where + ": parent: no node named '" + node.parent +
                             "' (define it first)");
    }
    if (node.kind == "real" && HasVirtualAncestor(parent)) {
      return InvalidArgument(where + ": a real object cannot be attached below virtual '" +
                             node.parent + "'");
    }
  }
  node.parent_from_node.rotation.normalize();
  nodes_.push_back(std::move(node));
  ++version_;
  return OkStatus();
}

Status WorldModel::Attach(const std::string& name, const std::string& parent) {
  std::lock_guard<std::mutex> lock(mu_);
  const int i = IndexOf(name);
  if (i < 0) return NotFound("world: no node named '" + name + "'");
  int p = -1;
  if (!parent.empty()) {
    p = IndexOf(parent);
    if (p < 0) return NotFound("world: no node named '" + parent + "'");
    if (IsAncestor(i, p)) {
      return InvalidArgument("world node '" + name + "': attaching below '" + parent +
                             "' would make a cycle");
    }
    if (nodes_[i].kind == "real" && HasVirtualAncestor(p)) {
      return InvalidArgument("world node '" + name +
                             "': a real object cannot be attached below virtual '" + parent + "'");
    }
  }
  // A real node being attached must not carry virtual ancestors for its real
  // descendants either: they are below it, so the check above covers them.
  nodes_[i].parent = parent;
  // Keep parents before children: stable re-sort by depth.
  std::vector<std::pair<int, WorldNode>> by_depth;
  for (size_t k = 0; k < nodes_.size(); ++k) {
    int depth = 0;
    for (int j = IndexOf(nodes_[k].parent); j >= 0; j = IndexOf(nodes_[j].parent)) ++depth;
    by_depth.emplace_back(depth, nodes_[k]);
  }
  std::stable_sort(by_depth.begin(), by_depth.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  for (size_t k = 0; k < nodes_.size(); ++k) nodes_[k] = std::move(by_depth[k].second);
  ++version_;
  return OkStatus();
}

void WorldModel::UpdateFromPoses(const PoseFrame& frame) {
  std::lock_guard<std::mutex> lock(mu_);
  for (auto& node : nodes_) {
    if (node.tracked_object.empty()) continue;
    const ObjectPose* pose = frame.Find(node.tracked_object);
    if (!pose) continue;
    node.world_from_node = pose->world_from_object;
  }
}

WorldSnapshot WorldModel::Snapshot() const {
  std::lock_guard<std::mutex> lock(mu_);
  WorldSnapshot snap;
  snap.version = version_;
  snap.nodes = nodes_;
  // Parents precede children, so one forward pass resolves every pose.
  for (auto& node : snap.nodes) {
    if (!node.tracked_object.empty()) continue;  // pose already in the world
    Rigid3d world_from_parent;
    for (const auto& p : snap.nodes) {
      if (p.name == node.parent) {
        world_from_parent = p.world_from_node;
        break;
      }
    }
    node.world_from_node = world_from_parent * node.parent_from_node;
  }
  return snap;
}

uint64_t WorldModel::version() const {
  std::lock_guard<std::mutex> lock(mu_);
  return version_;
}

}  // namespace cvbar
