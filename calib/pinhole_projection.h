// OpenCV's 5-coefficient pinhole camera as a templated function, so Ceres
// can differentiate it (bundle_adjustment.cc, rig_uncertainty.cc).
//
// The 9 intrinsic parameters, in this order: fx fy cx cy (px) k1 k2 p1 p2 k3
// (OpenCV's distortion_coefficients). A pose is 6 parameters: an angle-axis
// rotation (radians) then a translation (metres), a_from_b as everywhere in
// cvbar: x_in_a = R(angle_axis) * x_in_b + t.
#pragma once

#include <ceres/rotation.h>

#include <Eigen/Core>

#include "server/base/rigid3.h"
#include "server/vision/camera.h"

namespace cvbar {

inline constexpr int kIntrinsicCount = 9;
inline constexpr int kPoseCount = 6;
using Intrinsics9 = Eigen::Matrix<double, kIntrinsicCount, 1>;
using Pose6 = Eigen::Matrix<double, kPoseCount, 1>;

// Pixel of a point in the camera frame; false when it is not in front.
template <typename T>
bool ProjectPinhole9(const T* intrinsics, const T* point_in_camera, T* pixel) {
  if (!(point_in_camera[2] > T(1e-9))) return false;
  const T x = point_in_camera[0] / point_in_camera[2];
  const T y = point_in_camera[1] / point_in_camera[2];
  const T k1 = intrinsics[4], k2 = intrinsics[5], p1 = intrinsics[6], p2 = intrinsics[7],
          k3 = intrinsics[8];
  const T r2 = x * x + y * y;
  const T radial = T(1) + r2 * (k1 + r2 * (k2 + r2 * k3));
  const T xd = x * radial + T(2) * p1 * x * y + p2 * (r2 + T(2) * x * x);
  const T yd = y * radial + p1 * (r2 + T(2) * y * y) + T(2) * p2 * x * y;
  pixel[0] = intrinsics[0] * xd + intrinsics[2];
  pixel[1] = intrinsics[1] * yd + intrinsics[3];
  return true;
}

// x_in_a = a_from_b * x_in_b for a 6-parameter pose.
template <typename T>
void TransformPose6(const T* a_from_b, const T* x_in_b, T* x_in_a) {
  ceres::AngleAxisRotatePoint(a_from_b, x_in_b, x_in_a);
  for (int i = 0; i < 3; ++i) x_in_a[i] += a_from_b[3 + i];
}

// Conversions between cvbar's types and the parameter vectors.
Pose6 ToPose6(const Rigid3d& a_from_b);
Rigid3d FromPose6(const Pose6& a_from_b);
Intrinsics9 ToIntrinsics9(const Eigen::Matrix3d& K, const Vector5d& distortion);
Eigen::Matrix3d CameraMatrixOf(const Intrinsics9& p);
Vector5d DistortionOf(const Intrinsics9& p);

}  // namespace cvbar
