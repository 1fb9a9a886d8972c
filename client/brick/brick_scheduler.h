// BrickScheduler: the VoxelCache's outer strategy. From the head pose and
// both eyes' frusta it decides which bricks of a BrickStore a frame needs,
// at which resolution, and how urgently.
//
// Concepts
// - Screen-space error: a brick at level L has voxels 2^L times the level-0
//   voxel. Seen from an eye at distance r (metres, to the brick's nearest
//   point), one voxel spans about voxel_m * 2^L / r radians; a viewport's
//   pixel (times the pixel stride) spans pixel_m / eye_distance radians. The
//   level a brick needs is the coarsest whose voxel spans at most
//   `pixel_error` pixels in every viewport that sees it.
// - Selection is an octree walk from the coarsest level down: a brick that
//   no viewport's frustum touches, or that the transfer function makes
//   invisible (its [min, max] maps to alpha 0 everywhere), stops the walk;
//   a brick whose error is small enough is a leaf (wanted); else its
//   children are visited. Black and white bricks are leaves at any level
//   (they need no voxels).
// - Tiers: leaves and the rays' misses are kVisible; the next finer level of
//   each leaf and the leaves for the head predicted `predict_s` ahead (from
//   the head's velocity between frames) are kPrefetch; bricks wanted in the
//   last `recent_frames` frames and not now are kRecent. Within a tier a
//   larger screen-space error comes first.
//
// Not thread-safe (the render thread owns it).
//
//   BrickScheduler sched(store, {});
//   sched.SetTransferFunction(tf);
//   sched.Plan(frame, info, placement, /*stride=*/1, misses, &requests);
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "client/brick/brick_cache.h"
#include "client/brick/brick_store.h"
#include "client/view/viewport.h"
#include "client/volume/transfer_function.h"
#include "client/volume/volume_placement.h"

namespace cvbar {

struct BrickSchedulerOptions {
  double pixel_error = 1.0;  // voxel footprint allowed, pixels (> 0)
  double predict_s = 0.1;    // head prediction for prefetch, seconds (>= 0)
  int recent_frames = 30;    // frames a brick stays kRecent (>= 0)
  // The most payload bricks the visible tier may hold (0: no limit): the
  // smaller of the GPU pool and the RAM tier, less a margin. When the view
  // needs more at pixel_error, the walk is repeated with a larger error
  // (x1.25 each time) until the leaves fit, so what is wanted can become
  // resident instead of evicting itself; effective_pixel_error() says what
  // was used (the ray marcher's level choice follows it).
  size_t max_visible_bricks = 0;
  Status Check() const;
};

class BrickScheduler {
 public:
  BrickScheduler(const BrickStore& store, const BrickSchedulerOptions& options);
  // Per-brick visibility from each brick's stored [min, max] (no voxels read).
  void SetTransferFunction(const TransferFunction& tf);
  bool visible_under_tf(BrickId id) const;
  // Replaces *out with this frame's requests (unsorted; BrickCache orders
  // them). misses: bricks the rays wanted last frame but did not find.
  void Plan(const StereoFrame& frame, const VolumeInfo& info, const VolumePlacement& placement,
            int pixel_stride, std::span<const BrickId> misses, std::vector<BrickRequest>* out);
  // The level each level-0 brick wants after the last Plan() (-1: not
  // needed), level-0 grid order: for tests and the overlay.
  const std::vector<int8_t>& wanted_level() const { return wanted_level_; }
  // The pixel error the last Plan() used: options.pixel_error, or larger
  // when the view needed more than max_visible_bricks.
  double effective_pixel_error() const { return effective_pixel_error_; }

 private:
  // One viewport as the walk sees it.
  struct View {
    Eigen::Matrix4d clip_from_world;
    Eigen::Vector3d eye_in_world;
    double rad_per_px = 0;  // one (strided) pixel's angle at the canvas
  };
  struct Node {
    int level, x, y, z;  // a brick by its level and grid position
  };
  // Screen-space error (pixels) of one voxel of brick (level, x, y, z): the
  // largest over the views whose frustum touches its box (any view when
  // `cull` is false); false when none does.
  bool Error(const std::vector<View>& views, int level, int x, int y, int z, bool cull,
             double* error_px) const;
  // The octree walk for `views`: emits its leaves with payload in `tier`;
  // the visible pass also records wanted_level_ and leaves_.
  // threshold: the pixel error a leaf may have. With out null, only counts
  // the payload leaves (returned) and records nothing.
  size_t Walk(const std::vector<View>& views, BrickPriority tier, double threshold,
              std::vector<BrickRequest>* out);
  void Emit(BrickId id, BrickPriority tier, float score, std::vector<BrickRequest>* out);
  bool HasPayload(BrickId id) const;

  const BrickStore& store_;
  BrickSchedulerOptions options_;
  double effective_pixel_error_ = 0;
  std::vector<uint8_t> tf_visible_;  // per brick
  std::vector<int8_t> wanted_level_;
  std::vector<uint32_t> last_wanted_frame_;  // per brick, frame counter
  uint32_t frame_counter_ = 0;
  bool have_last_head_ = false;
  Eigen::Vector3d last_head_ = Eigen::Vector3d::Zero();
  int64_t last_t_ns_ = 0;
  // Per frame, reused (no allocation in steady state).
  Eigen::Matrix4d world_from_texture_ = Eigen::Matrix4d::Identity();
  Eigen::Matrix3d texture_from_world_ = Eigen::Matrix3d::Identity();
  double voxel_m_ = 0;             // largest level-0 voxel edge in the world, metres
  std::vector<uint32_t> emitted_;  // per brick: the frame it was last emitted in
  std::vector<View> views_, predicted_views_;
  std::vector<Node> stack_;
  std::vector<std::pair<BrickId, float>> leaves_;  // visible leaves and their error
  std::vector<BrickId> recent_, recent_next_;
};

}  // namespace cvbar
