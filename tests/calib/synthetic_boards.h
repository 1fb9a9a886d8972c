// Synthetic chessboard views for the calibration tests (header-only): board
// pairs seen whole by both cameras of a rig, as a user would record them,
// and one view per camera of a board at a known place in the canvas frame.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "server/sim/board.h"
#include "server/vision/camera.h"

namespace cvbar::testing_util {

// The whole board (margin included) inside camera's image, 4 px from the edge.
inline bool BoardFits(CameraModel camera, const BoardSpec& b, const Rigid3d& camera_from_board) {
  camera.camera_from_world = camera_from_board;
  const double s = b.square_m, m = b.margin_squares * s;
  const double x0 = -s - m, y0 = -s - m, x1 = b.cols * s + m, y1 = b.rows * s + m;
  for (int k = 0; k <= 16; ++k) {
    const double f = k / 16.0;
    for (const Eigen::Vector3d& p :
         {Eigen::Vector3d(x0 + f * (x1 - x0), y0, 0), Eigen::Vector3d(x0 + f * (x1 - x0), y1, 0),
          Eigen::Vector3d(x0, y0 + f * (y1 - y0), 0), Eigen::Vector3d(x1, y0 + f * (y1 - y0), 0)}) {
      Eigen::Vector2d px;
      if (!camera.Project(p, &px) || px.x() < 4 || px.y() < 4 || px.x() > camera.width - 5 ||
          px.y() > camera.height - 5)
        return false;
    }
  }
  return true;
}

struct BoardPair {
  cv::Mat left, right;  // CV_8UC1
};

// n pairs of varied board poses that cameras 0 and 1 of `truth` both see
// whole (noise 2 grey levels, blur 0.7 px, the cameras' own distortion).
inline std::vector<BoardPair> RenderBoardPairs(const Rig& truth, const BoardSpec& spec, int n,
                                               uint64_t seed) {
  BoardRenderOptions o;
  o.noise_sigma = 2;
  o.blur_sigma_px = 0.7;
  const BoardRenderer left(truth.cameras[0], spec, o), right(truth.cameras[1], spec, o);
  const Rigid3d c2_from_c1 =
      truth.cameras[1].camera_from_world * truth.cameras[0].camera_from_world.Inverse();
  std::vector<BoardPair> pairs;
  Result<std::vector<Rigid3d>> poses = VariedBoardPoses(truth.cameras[0], spec, 600, seed);
  if (!poses.ok()) return pairs;
  for (const Rigid3d& c1_from_board : *poses) {
    if (static_cast<int>(pairs.size()) == n) break;
    const Rigid3d c2_from_board = c2_from_c1 * c1_from_board;
    if (!BoardFits(truth.cameras[1], spec, c2_from_board)) continue;
    const uint64_t v = pairs.size();
    pairs.push_back({left.Render(c1_from_board, seed * 1000 + 2 * v).image,
                     right.Render(c2_from_board, seed * 1000 + 2 * v + 1).image});
  }
  return pairs;
}

// What `camera` (at its true pose in the canvas frame) sees of a board at
// canvas_from_board, with the same noise and blur.
inline BoardView RenderBoardInCanvas(const CameraModel& camera, const BoardSpec& spec,
                                     const Rigid3d& canvas_from_board, uint64_t seed) {
  BoardRenderOptions o;
  o.noise_sigma = 2;
  o.blur_sigma_px = 0.7;
  return BoardRenderer(camera, spec, o).Render(camera.camera_from_world * canvas_from_board, seed);
}

}  // namespace cvbar::testing_util
