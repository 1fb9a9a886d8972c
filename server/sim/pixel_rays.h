// Rays through the pixels of an ideal (undistorted) pinhole camera, in the
// camera frame (OpenCV: x right, y down, z forward), scaled to z = 1 so that
// the ray parameter of a hit is its depth. Integer pixel coordinates are pixel
// centres. Internal to server/sim.
#pragma once

#include <Eigen/Core>

namespace cvbar {

// Ray direction for ideal pixel (u, v) of intrinsics K, with z = 1.
inline Eigen::Vector3d RayInCamera(const Eigen::Matrix3d& K, double u, double v) {
  const double y = (v - K(1, 2)) / K(1, 1);
  const double x = (u - K(0, 2) - K(0, 1) * y) / K(0, 0);
  return Eigen::Vector3d(x, y, 1.0);
}

// The same with the divisions done once per camera (the renderer's hot
// loops). Not bit-identical to RayInCamera: each user keeps to one of them.
struct PixelRays {
  explicit PixelRays(const Eigen::Matrix3d& K)
      : fx_inv(1.0 / K(0, 0)), fy_inv(1.0 / K(1, 1)), cx(K(0, 2)), cy(K(1, 2)), skew(K(0, 1)) {}
  Eigen::Vector3d operator()(double u, double v) const {
    const double y = (v - cy) * fy_inv;
    return Eigen::Vector3d((u - cx - skew * y) * fx_inv, y, 1.0);
  }
  double fx_inv, fy_inv, cx, cy, skew;
};

}  // namespace cvbar
