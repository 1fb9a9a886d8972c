// Synthetic chessboard views for the calibration tests (header-only): board
// pairs seen whole by both cameras of a rig, as a user would record them,
// and one view per camera of a board at a known place in the canvas frame.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "server/sim/board.h"
#include "server/vision/camera.h"
#include "tests/calib/board_fits.h"

namespace cvbar::testing_util {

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
