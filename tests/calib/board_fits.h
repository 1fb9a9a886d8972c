// Whether a synthetic board view is usable whole: shared by the calibration
// tests' scene helpers (rig_scenes.h, synthetic_boards.h).
#pragma once

#include <Eigen/Core>

#include "server/base/rigid3.h"
#include "server/sim/board.h"
#include "server/vision/camera.h"

namespace cvbar {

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

}  // namespace cvbar
