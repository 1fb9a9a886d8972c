// Calibration scenes with exact truth: board placements that every camera of
// a rig sees whole, and their corner pixels with Gaussian noise, optionally
// on a warped board (bundle_adjustment.h's warp model).
#pragma once

#include <Eigen/Core>
#include <random>
#include <string>
#include <vector>

#include "calib/rig_calibration.h"
#include "server/sim/board.h"
#include "server/vision/camera.h"
#include "tests/calib/board_fits.h"

namespace cvbar {

// n world_from_board placements that every camera sees whole (fewer if the
// candidates run out).
inline std::vector<Rigid3d> PosesSeenByAll(const Rig& rig, const BoardSpec& board, int n,
                                           uint64_t seed) {
  std::vector<Rigid3d> out;
  Result<std::vector<Rigid3d>> poses = VariedBoardPoses(rig.cameras[0], board, 40 * n, seed);
  if (!poses.ok()) return out;
  const Rigid3d world_from_camera0 = rig.cameras[0].camera_from_world.Inverse();
  for (const Rigid3d& c0_from_board : *poses) {
    if (static_cast<int>(out.size()) == n) break;
    const Rigid3d world_from_board = world_from_camera0 * c0_from_board;
    bool all = true;
    for (const CameraModel& c : rig.cameras)
      all = all && BoardFits(c, board, c.camera_from_world * world_from_board);
    if (all) out.push_back(world_from_board);
  }
  return out;
}

// Every camera's corners of every placement: exact projections of the
// (warped) corners plus N(0, noise_px) per coordinate. Sets are named
// "<camera>/view_NN".
inline RigViews CornerViews(const Rig& rig, const BoardSpec& board,
                            const std::vector<Rigid3d>& world_from_board, double noise_px,
                            uint64_t seed, double warp_x_m = 0, double warp_y_m = 0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_px);
  RigViews v;
  for (const CameraModel& c : rig.cameras) {
    v.cameras.push_back(c.name);
    v.sizes.emplace_back(c.width, c.height);
  }
  for (size_t k = 0; k < world_from_board.size(); ++k) {
    std::vector<BoardObservation> set;
    for (const CameraModel& c : rig.cameras) {
      BoardObservation o;
      o.name = c.name + "/view_" + std::to_string(k);
      for (int j = 0; j < board.rows; ++j) {
        for (int i = 0; i < board.cols; ++i) {
          const double u = 2.0 * i / (board.cols - 1) - 1, w = 2.0 * j / (board.rows - 1) - 1;
          Eigen::Vector3d p = board.Corner(i, j);
          p.z() = warp_x_m * (1 - u * u) + warp_y_m * (1 - w * w);
          Eigen::Vector2d px;
          c.Project(world_from_board[k] * p, &px);
          o.corners.emplace_back(static_cast<float>(px.x() + noise(rng)),
                                 static_cast<float>(px.y() + noise(rng)));
        }
      }
      set.push_back(std::move(o));
    }
    v.sets.push_back(std::move(set));
  }
  return v;
}

}  // namespace cvbar
