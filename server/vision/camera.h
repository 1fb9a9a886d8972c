// Calibrated pinhole cameras and camera rigs.
//
// A CameraModel maps a point in the world (canvas) frame to pixels:
//   point_in_camera = camera_from_world * point_in_world   (OpenCV frame:
//   x right, y down, z forward), then pixel = K * distort(point_in_camera / z).
// Distortion uses OpenCV's 5-coefficient model (k1 k2 p1 p2 k3). Tracking
// undistorts blob centroids once (UndistortPixel) and triangulates with the
// ideal projection matrix P = K [R | t].
//
// A rig file is YAML:
//   cameras:
//     - name: left
//       width: 640
//       height: 480
//       K: [fx, 0, cx, 0, fy, cy, 0, 0, 1]
//       distortion: [k1, k2, p1, p2, k3]
//       camera_from_world:            # rotation as a row-major 3x3, t in metres
//         R: [1, 0, 0, 0, -1, 0, 0, 0, -1]
//         t: [0.15, 0, 1.5]
//         q: [0, 1, 0, 0]             # optional: the same rotation as (w, x, y, z);
//                                     # SaveRig writes it so a rig reloads bit for bit
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <string>
#include <vector>

#include "server/base/rigid3.h"
#include "server/base/status.h"

namespace cvbar {

using Matrix34d = Eigen::Matrix<double, 3, 4>;
using Vector5d = Eigen::Matrix<double, 5, 1>;

struct CameraModel {
  std::string name;
  int width = 640;
  int height = 480;
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Vector5d distortion = Vector5d::Zero();
  Rigid3d camera_from_world;

  // P = K [R | t], for ideal (undistorted) pixels.
  Matrix34d ProjectionMatrix() const;
  Eigen::Vector3d CentreInWorld() const { return camera_from_world.Inverse().translation; }
  // Projects to distorted pixels, as the physical camera sees. Returns false
  // when the point is behind the camera.
  bool Project(const Eigen::Vector3d& point_in_world, Eigen::Vector2d* pixel) const;
  // Ideal (undistorted) pixel for a distorted one; identity when no distortion.
  Eigen::Vector2d UndistortPixel(const Eigen::Vector2d& distorted) const;
  bool HasDistortion() const { return distortion.cwiseAbs().maxCoeff() > 0.0; }
};

struct Rig {
  std::vector<CameraModel> cameras;
};

// Fundamental matrix mapping a pixel of camera a to its epipolar line in b
// (ideal pixels): line_in_b = F * [x_a; 1].
Eigen::Matrix3d FundamentalMatrix(const CameraModel& a, const CameraModel& b);

// Loads a rig from YAML; errors name the file and the field.
Result<Rig> LoadRig(const std::string& path);
// Writes a rig atomically (temp file + rename), read back with LoadRig first.
Status SaveRig(const Rig& rig, const std::string& path);

// ---- OpenCV FileStorage calibration files (cvbar-calib camera / stereo,
// readable by OpenCV's own tools; calib/camera_calibration.h and
// calib/stereo_calibration.h document every key). Matrices are
// !!opencv-matrix nodes of doubles (floats accepted); a distortion vector
// is 1xN or Nx1 with N = 5 (k1 k2 p1 p2 k3) or 8 (rational: + k4 k5 k6).
// Image sizes must lie in [1, 32768] px. Every error is one line naming the
// file and the key, e.g. "stereo.yml: K1: expected a 3x3 matrix, got 3x2";
// a matrix's rows and cols are checked before anything is allocated.

// camera.yml: camera_matrix, distortion_coefficients, image_width,
// image_height, rms; per_view_rms and views are optional (checked when there).
struct OpenCvCameraFile {
  int width = 0, height = 0;  // px
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::VectorXd distortion;  // 5 or 8 coefficients
  double rms = 0;              // px
};
Result<OpenCvCameraFile> LoadOpenCvCamera(const std::string& path);

// stereo.yml: K1 D1 K2 D2 R T E F image_width image_height rms, with
// x_in_camera2 = R * x_in_camera1 + T (metres).
struct OpenCvStereoFile {
  int width = 0, height = 0;  // px, both cameras
  Eigen::Matrix3d K1 = Eigen::Matrix3d::Identity(), K2 = Eigen::Matrix3d::Identity();
  Eigen::VectorXd D1, D2;  // 5 or 8 coefficients each
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d T = Eigen::Vector3d::Zero();
  Eigen::Matrix3d E = Eigen::Matrix3d::Zero(), F = Eigen::Matrix3d::Zero();
  double rms = 0;  // px
};
Result<OpenCvStereoFile> LoadOpenCvStereo(const std::string& path);

// True when the file begins with OpenCV FileStorage's YAML header
// ("%YAML:1.0" or "%YAML 1.0"), which a cvbar rig file never has.
bool IsOpenCvFileStorage(const std::string& path);

// How a stereo file becomes a rig: the two cameras' names and where camera
// 1 is in the world (identity: camera 1's frame is the world).
struct StereoRigOptions {
  std::array<std::string, 2> names{"left", "right"};
  Rigid3d world_from_camera1;
};
// The two-camera rig of a stereo file. kFailedPrecondition "D1: 8
// distortion coefficients (rational model): ..." for a rational file: the
// rig holds the 5-coefficient model only.
Result<Rig> RigFromStereoFile(const OpenCvStereoFile& stereo, const StereoRigOptions& options = {});

// A camera looking from centre_in_world at target_in_world, with the image's
// up direction along up_in_world. Used by the synthetic rig and tests.
CameraModel LookAtCamera(std::string name, int width, int height, double focal_px,
                         const Eigen::Vector3d& centre_in_world,
                         const Eigen::Vector3d& target_in_world,
                         const Eigen::Vector3d& up_in_world = Eigen::Vector3d::UnitY());

}  // namespace cvbar
