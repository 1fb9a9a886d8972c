// N-camera bundle adjustment of chessboard corners with Ceres.
//
// Unknowns: every camera's 9 intrinsics (pinhole_projection.h), every camera's
// pose camera_from_rig (camera 0's held at identity: it fixes the gauge, so
// the rig frame is camera 0's frame), every board placement's rig_from_board,
// and the board's own flatness error. Residual: corner pixel minus projection
// (px), 2 per corner. The board square fixes the scale.
//
// Board warp (mrcal's model of a printed board that is not flat): a corner
// sits at z = warp.x (1 - u^2) + warp.y (1 - v^2) in the board frame, u and v
// its x and y scaled to [-1, 1] across the corners (BaBoard::Normalised): a
// bend along each axis, zero at the edges, warp.x + warp.y at the centre.
//
// The solve, in rounds (at most max_rounds):
//   1. a robust solve (Cauchy loss of scale loss_scale_px), so a bad corner
//      cannot drag the cameras;
//   2. corners whose residual exceeds max(outlier_floor_px, outlier_sigmas x
//      the robust residual sigma) become outliers; an observation with more
//      than a quarter of its corners out, or an RMS over 3 x the median
//      observation RMS (and the floor), is rejected whole, by name;
//   3. repeat until nothing new is rejected.
// Then a final plain least-squares solve on the inliers: its RMS is what is
// reported and its Jacobian gives the covariance. Because that model contains
// OpenCV's (warp 0), its optimum on the same corners is never worse than
// cv::stereoCalibrate's.
//
// Covariance: sigma^2 (J^T J)^-1 over the camera parameters and the board
// poses, the warp marginalised (Ceres Covariance), sigma^2 = SSE / (m - n)
// the residual variance per coordinate. Laid out as CameraParameterCount()
// rows per camera: 9 intrinsics then 6 pose parameters (angle-axis,
// translation of camera_from_rig), then 6 per view (rig_from_board) from
// BoardOffset(); camera 0's pose and unused views' rows and columns are
// zero. The board poses let a projection's uncertainty be taken relative
// to the observed boards, as mrcal does (rig_uncertainty.h).
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/pinhole_projection.h"
#include "server/base/rigid3.h"
#include "server/base/status.h"
#include "server/vision/camera.h"

namespace cvbar {

// The board's corners by id, in its frame (z = 0), metres: a chessboard's
// or a ChArUco board's inner corners (board_detector.h's ObjectPointsOf).
struct BaBoard {
  std::vector<Eigen::Vector3d> corners;
  // u, v in [-1, 1] across the corners' extent (the warp's coordinates).
  Eigen::Vector2d Normalised(int id) const;
  // A cols x rows grid of square_m, row by row.
  static BaBoard Grid(int cols, int rows, double square_m);
};

struct BoardWarp {
  double x = 0, y = 0;  // metres, see above
  double PeakM() const { return x + y; }
};

struct BaCamera {
  std::string name;
  cv::Size image_size;
  Intrinsics9 intrinsics = Intrinsics9::Zero();
  Rigid3d camera_from_rig;  // camera 0: identity
};

// The camera as cvbar's model (world = the rig frame).
CameraModel CameraModelOf(const BaCamera& c);

// One camera's corners of one board placement (view).
struct BaObservation {
  std::string name;  // "left/view_03.png", for messages
  int camera = 0;
  int view = 0;
  std::vector<int> ids;  // board corner j * cols + i of each pixel
  std::vector<Eigen::Vector2d> pixels;
};

struct BaOptions {
  double loss_scale_px = 1.0;  // Cauchy loss scale of the robust rounds
  bool estimate_warp = true;
  double outlier_sigmas = 4.0;
  double outlier_floor_px = 0.5;
  int max_rounds = 4;
  int max_iterations = 200;  // per solve
  bool covariance = true;
  Status Check() const;
};

struct BaResult {
  std::vector<BaCamera> cameras;
  std::vector<Rigid3d> rig_from_board;  // per view (views no one kept: unchanged)
  BoardWarp warp;
  double rms_before_px = 0;  // the initial guess, over the final inlier corners
  double rms_after_px = 0;   // the solution, over the final inlier corners
  double sigma_px = 0;       // residual std per coordinate, sqrt(SSE / (m - n))
  int corners_used = 0;
  int corners_rejected = 0;  // outlier corners in kept observations
  std::vector<bool> observation_kept;
  std::vector<bool> view_used;            // some kept observation sees the view
  std::vector<std::string> rejected;      // "name: reason", for every dropped observation
  std::vector<double> observation_rms;    // px, after; 0 for rejected
  std::vector<std::vector<bool>> inlier;  // per observation, per corner
  std::vector<std::vector<Eigen::Vector2d>> residual;  // px, observed - projected
  Eigen::MatrixXd covariance;                          // see above; empty when not computed
  int rounds = 0;
  int iterations = 0;
  double solve_seconds = 0;

  static constexpr int CameraParameterCount() { return kIntrinsicCount + kPoseCount; }
  int BoardOffset(int view) const {
    return static_cast<int>(cameras.size()) * CameraParameterCount() + kPoseCount * view;
  }
};

// Refines the initial cameras and board poses. cameras[0].camera_from_rig
// should be identity (it is held). kFailedPrecondition when a camera keeps
// fewer than 3 observations or the covariance is rank deficient (names the
// cause), kInvalidArgument for an observation naming a camera, view or
// corner id out of range.
Result<BaResult> BundleAdjust(const BaBoard& board, std::vector<BaCamera> cameras,
                              std::vector<Rigid3d> rig_from_board,
                              const std::vector<BaObservation>& observations,
                              const BaOptions& options);

// The RMS reprojection error (px) of fixed cameras on these observations,
// with only the board poses (from rig_from_board) refined by least squares
// and a flat board: how well another solution (OpenCV's) explains the same
// corners. `use[k][i]` selects corner i of observation k (empty: all).
double RmsWithCamerasFixed(const BaBoard& board, const std::vector<BaCamera>& cameras,
                           std::vector<Rigid3d> rig_from_board,
                           const std::vector<BaObservation>& observations,
                           const std::vector<std::vector<bool>>& use);

}  // namespace cvbar
