// BrickScheduler: the octree walk by screen-space error, frustum and transfer
// function culling, and the priority tiers (header). Geometry: the texture
// cube [0,1]^3 spans the level-0 voxels [0, dims) along each index axis, so a
// level-L brick b covers texture [b*N*2^L, (b+1)*N*2^L) / dims, clamped to 1.
#include "client/brick/brick_scheduler.h"

#include <algorithm>
#include <cmath>

namespace cvbar {

Status BrickSchedulerOptions::Check() const {
  if (!(pixel_error > 0) || !std::isfinite(pixel_error)) {
    return InvalidArgument("pixel_error: must be > 0 and finite");
  }
  if (!(predict_s >= 0) || !std::isfinite(predict_s)) {
    return InvalidArgument("predict_s: must be >= 0 and finite");
  }
  if (recent_frames < 0) {
    return InvalidArgument("recent_frames: " + std::to_string(recent_frames) + " is < 0");
  }
  return OkStatus();
}

BrickScheduler::BrickScheduler(const BrickStore& store, const BrickSchedulerOptions& options)
    : store_(store), options_(options) {
  CVBAR_CHECK(options.Check().ok());
  const size_t n = store.brick_count();
  tf_visible_.assign(n, 1);  // everything visible until a transfer function is set
  last_wanted_frame_.assign(n, 0);
  emitted_.assign(n, 0);
  const LevelEntry& l0 = store.level(0);
  wanted_level_.assign(size_t(l0.grid[0]) * l0.grid[1] * l0.grid[2], -1);
}

void BrickScheduler::SetTransferFunction(const TransferFunction& tf) {
  // A brick is visible when some value in its [min, max] (voxel units, scaled
  // to the table's 256 entries; 16-bit stores rounded outwards) has alpha.
  const bool wide = store_.voxel_type() == BrickVoxelType::kU16;
  for (uint64_t i = 0; i < store_.brick_count(); ++i) {
    const BrickEntry& e = store_.entry(i);
    int lo = e.min, hi = e.max;
    if (wide) {
      lo = int(std::floor(double(e.min) * 255.0 / 65535.0));
      hi = int(std::ceil(double(e.max) * 255.0 / 65535.0));
    }
    lo = std::clamp(lo, 0, 255);
    hi = std::clamp(hi, lo, 255);
    tf_visible_[i] = tf.MaxAlpha(lo, hi) > 0 ? 1 : 0;
  }
}

bool BrickScheduler::visible_under_tf(BrickId id) const {
  return id < tf_visible_.size() && tf_visible_[id] != 0;
}

bool BrickScheduler::HasPayload(BrickId id) const {
  const BrickEntry& e = store_.entry(id);
  return e.compressed_bytes > 0 && (e.flags & (kBrickBlack | kBrickWhite | kBrickEmpty)) == 0;
}

namespace {

// A box is outside a frustum when all its corners are outside one of the six
// clip planes (Vulkan: -w <= x, y <= w, 0 <= z <= w). Conservative: a box
// near a frustum corner may pass although it misses.
bool OutsideFrustum(const Eigen::Matrix4d& clip_from_world,
                    const std::array<Eigen::Vector3d, 8>& corners) {
  Eigen::Matrix<double, 4, 8> c;
  for (int i = 0; i < 8; ++i) c.col(i) = clip_from_world * corners[i].homogeneous();
  const auto x = c.row(0).array(), y = c.row(1).array(), z = c.row(2).array(), w = c.row(3).array();
  return (x < -w).all() || (x > w).all() || (y < -w).all() || (y > w).all() || (z < 0).all() ||
         (z > w).all();
}

}  // namespace

bool BrickScheduler::Error(const std::vector<View>& views, int level, int x, int y, int z,
                           bool cull, double* error_px) const {
  const std::array<int, 3> dims = store_.dims();
  const double span = double(store_.brick_edge()) * double(1 << level);  // level-0 voxels
  const int b[3] = {x, y, z};
  Eigen::Vector3d lo, hi;
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::min(1.0, b[a] * span / dims[a]);
    hi[a] = std::min(1.0, (b[a] + 1) * span / dims[a]);
  }
  const Eigen::Matrix3d m = world_from_texture_.block<3, 3>(0, 0);
  const Eigen::Vector3d t = world_from_texture_.block<3, 1>(0, 3);
  std::array<Eigen::Vector3d, 8> corners;
  for (int i = 0; i < 8; ++i) {
    corners[i] = m * Eigen::Vector3d(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(),
                                     i & 4 ? hi.z() : lo.z()) +
                 t;
  }
  const double voxel_m = voxel_m_ * double(1 << level);
  bool seen = false;
  double err = 0;
  for (const View& v : views) {
    if (cull && OutsideFrustum(v.clip_from_world, corners)) continue;
    // The box's nearest point to the eye: clamp in texture space (exact for
    // the placed box, whose axes are orthogonal).
    const Eigen::Vector3d eye_t = texture_from_world_ * (v.eye_in_world - t);
    const Eigen::Vector3d near_w = m * eye_t.cwiseMax(lo).cwiseMin(hi) + t;
    const double r = std::max((v.eye_in_world - near_w).norm(), 1e-9);
    err = std::max(err, voxel_m / r / v.rad_per_px);
    seen = true;
  }
  *error_px = err;
  return seen;
}

void BrickScheduler::Emit(BrickId id, BrickPriority tier, float score,
                          std::vector<BrickRequest>* out) {
  if (emitted_[id] == frame_counter_) return;  // an earlier, more urgent tier has it
  emitted_[id] = frame_counter_;
  out->push_back({id, tier, score});
  if (tier == BrickPriority::kVisible) last_wanted_frame_[id] = frame_counter_;
}

size_t BrickScheduler::Walk(const std::vector<View>& views, BrickPriority tier, double threshold,
                            std::vector<BrickRequest>* out) {
  const bool count_only = out == nullptr;
  const bool visible_pass = tier == BrickPriority::kVisible && !count_only;
  size_t leaves = 0;
  const int top = store_.level_count() - 1;
  const LevelEntry& tl = store_.level(top);
  stack_.clear();
  for (int z = 0; z < tl.grid[2]; ++z)
    for (int y = 0; y < tl.grid[1]; ++y)
      for (int x = 0; x < tl.grid[0]; ++x) stack_.push_back({top, x, y, z});
  const LevelEntry& l0 = store_.level(0);
  while (!stack_.empty()) {
    const Node n = stack_.back();
    stack_.pop_back();
    const LevelEntry& le = store_.level(n.level);
    const BrickId id =
        BrickId(le.first_brick + n.x + uint64_t(le.grid[0]) * (n.y + uint64_t(le.grid[1]) * n.z));
    if (!tf_visible_[id]) continue;
    double err = 0;
    if (!Error(views, n.level, n.x, n.y, n.z, /*cull=*/true, &err)) continue;
    const BrickEntry& e = store_.entry(id);
    const bool no_voxels = (e.flags & (kBrickBlack | kBrickWhite)) != 0;
    if (n.level == 0 || no_voxels || err <= threshold) {
      // A leaf.
      if (count_only) {
        leaves += HasPayload(id) ? 1 : 0;
        continue;
      }
      if (visible_pass) {
        const int s = 1 << n.level;  // level-0 bricks per axis under it
        for (int z = n.z * s; z < std::min((n.z + 1) * s, l0.grid[2]); ++z)
          for (int y = n.y * s; y < std::min((n.y + 1) * s, l0.grid[1]); ++y)
            for (int x = n.x * s; x < std::min((n.x + 1) * s, l0.grid[0]); ++x)
              wanted_level_[size_t(x) + size_t(l0.grid[0]) * (y + size_t(l0.grid[1]) * z)] =
                  int8_t(n.level);
      }
      if (HasPayload(id)) {
        ++leaves;
        Emit(id, tier, float(err), out);
        if (visible_pass && n.level > 0) leaves_.push_back({id, float(err)});
      }
      continue;
    }
    const LevelEntry& fine = store_.level(n.level - 1);
    for (int k = 0; k < 8; ++k) {
      const int cx = 2 * n.x + (k & 1), cy = 2 * n.y + (k >> 1 & 1), cz = 2 * n.z + (k >> 2);
      if (cx < fine.grid[0] && cy < fine.grid[1] && cz < fine.grid[2])
        stack_.push_back({n.level - 1, cx, cy, cz});
    }
  }
  return leaves;
}

void BrickScheduler::Plan(const StereoFrame& frame, const VolumeInfo& info,
                          const VolumePlacement& placement, int pixel_stride,
                          std::span<const BrickId> misses, std::vector<BrickRequest>* out) {
  out->clear();
  ++frame_counter_;
  std::fill(wanted_level_.begin(), wanted_level_.end(), int8_t(-1));
  leaves_.clear();

  world_from_texture_ = WorldFromTexture(info, placement);
  const Eigen::Matrix3d m = world_from_texture_.block<3, 3>(0, 0);
  texture_from_world_ = m.inverse();
  const std::array<int, 3> dims = store_.dims();
  voxel_m_ = 0;
  for (int a = 0; a < 3; ++a) voxel_m_ = std::max(voxel_m_, m.col(a).norm() / dims[a]);

  const int stride = std::max(pixel_stride, 1);
  views_.clear();
  for (const Viewport& vp : frame.viewports) {
    const double pixel_m =
        std::max(vp.canvas.width() / vp.width_px, vp.canvas.height() / vp.height_px) * stride;
    views_.push_back({vp.frustum.clip_from_world(), vp.frustum.eye_in_world,
                      pixel_m / std::max(vp.frustum.eye_distance, 1e-9)});
  }

  // kVisible: the walk's leaves (at a larger error when they would not fit
  // the budget), then the rays' misses.
  double threshold = options_.pixel_error;
  if (options_.max_visible_bricks > 0) {
    for (int i = 0; i < 24 && Walk(views_, BrickPriority::kVisible, threshold, nullptr) >
                                  options_.max_visible_bricks;
         ++i)
      threshold *= 1.25;
  }
  effective_pixel_error_ = threshold;
  Walk(views_, BrickPriority::kVisible, threshold, out);
  for (BrickId id : misses) {
    if (id >= store_.brick_count() || !tf_visible_[id] || !HasPayload(id)) continue;
    const BrickEntry& e = store_.entry(id);
    double err = 0;
    Error(views_, e.level, int(e.x), int(e.y), int(e.z), /*cull=*/false, &err);
    Emit(id, BrickPriority::kVisible, float(err), out);
  }

  // kPrefetch: the next finer level of each leaf (its error halves)...
  for (const auto& [id, err] : leaves_) {
    const BrickEntry& e = store_.entry(id);
    const LevelEntry& fine = store_.level(e.level - 1);
    for (int k = 0; k < 8; ++k) {
      const uint64_t cx = 2 * e.x + (k & 1), cy = 2 * e.y + (k >> 1 & 1), cz = 2 * e.z + (k >> 2);
      if (cx >= uint64_t(fine.grid[0]) || cy >= uint64_t(fine.grid[1]) ||
          cz >= uint64_t(fine.grid[2]))
        continue;
      const BrickId c = BrickId(fine.first_brick + cx + fine.grid[0] * (cy + fine.grid[1] * cz));
      if (tf_visible_[c] && HasPayload(c)) Emit(c, BrickPriority::kPrefetch, err / 2, out);
    }
  }
  // ...and the leaves for the head predicted predict_s ahead.
  if (have_last_head_ && frame.t_pose_ns > last_t_ns_ && options_.predict_s > 0) {
    const double dt = 1e-9 * double(frame.t_pose_ns - last_t_ns_);
    const Eigen::Vector3d shift = (frame.head_in_world - last_head_) / dt * options_.predict_s;
    if (shift.norm() > 1e-6) {
      predicted_views_.clear();
      for (size_t i = 0; i < frame.viewports.size(); ++i) {
        const Viewport& vp = frame.viewports[i];
        Result<Frustum> f = OffAxisFrustum(vp.canvas, vp.frustum.eye_in_world + shift,
                                           vp.frustum.near, vp.frustum.far);
        if (!f.ok()) continue;  // the predicted eye leaves the canvas's front
        predicted_views_.push_back(
            {f->clip_from_world(), f->eye_in_world,
             views_[i].rad_per_px * vp.frustum.eye_distance / std::max(f->eye_distance, 1e-9)});
      }
      Walk(predicted_views_, BrickPriority::kPrefetch, threshold, out);
    }
  }
  if (frame.t_pose_ns != 0) {
    have_last_head_ = true;
    last_head_ = frame.head_in_world;
    last_t_ns_ = frame.t_pose_ns;
  }

  // kRecent: wanted (kVisible) in the last recent_frames frames, not now;
  // the more recent first.
  recent_next_.clear();
  for (BrickId id : recent_) {
    const uint32_t age = frame_counter_ - last_wanted_frame_[id];
    if (age == 0 || age > uint32_t(options_.recent_frames)) continue;  // visible now: below
    // (A brick prefetched now is not emitted again but stays recent.)
    Emit(id, BrickPriority::kRecent, float(options_.recent_frames - int(age)), out);
    recent_next_.push_back(id);
  }
  for (const BrickRequest& r : *out) {
    if (r.tier == BrickPriority::kVisible) recent_next_.push_back(r.id);
  }
  recent_.swap(recent_next_);
}

}  // namespace cvbar
