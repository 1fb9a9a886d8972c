// The one test camera of the board, calibration and ChArUco tests
// (header-only): 640x480, f 600 px, principal point at the centre, barrel
// distortion k1 -0.2, k2 0.05, p1 0.001, p2 -0.001, k3 0; camera_from_world
// is the identity.
#pragma once

#include "server/vision/camera.h"

namespace cvbar::testing_util {

inline CameraModel TestCamera() {
  CameraModel c;
  c.width = 640;
  c.height = 480;
  c.K << 600, 0, 320, 0, 600, 240, 0, 0, 1;
  c.distortion << -0.2, 0.05, 0.001, -0.001, 0;
  return c;
}

}  // namespace cvbar::testing_util
