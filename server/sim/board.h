// Synthetic chessboard views with exact ground truth, for calibration tests.
//
// A board is a BoardSpec (server/sim/board_spec.h: its frame, corners and
// margin); the renderer draws chessboards (cols x rows inner corners; the
// checker area spans (-s, -s)..(cols * s, rows * s) with a white margin of
// margin_squares squares around it; outside the board is mid grey).
//
// BoardRenderer draws the board at camera_from_board (x_in_camera =
// camera_from_board * x_in_board) through a CameraModel (its K and 5
// distortion coefficients; its own pose is ignored): each pixel is the mean
// of supersample x supersample samples, each sample's ray found by inverting
// the distortion once per renderer (cached), then Gaussian blur (sigma in
// pixels) and sensor noise (sigma in grey levels), seeded, so a view is a
// pure function of (camera, board, options, pose, seed). The truth is the
// exact distorted projection of every inner corner.
//
//   BoardRenderer r(camera, BoardSpec{}, BoardRenderOptions{});  // 9x6, 25 mm
//   BoardView v = r.Render(camera_from_board, /*seed=*/7);
//   // v.image: CV_8UC1; v.corners[j * 9 + i]: pixel of corner (i, j)
//
// Any other planar board (a ChArUco board from CharucoBoard::draw, a
// printed pattern) renders the same way from a TexturedBoard: its picture
// with its metric size and the board points whose truth is wanted.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "server/base/rigid3.h"
#include "server/base/status.h"
#include "server/sim/board_spec.h"
#include "server/vision/camera.h"

namespace cvbar {

// A board given as a picture. Texel (x, y) (x right, y down) covers
// [x, x + 1) x [y, y + 1) in texture coordinates; texture coordinate t shows
// board point ((t - origin_texel) * metres_per_texel, 0): board x right, y
// down the picture. Outside the picture is the background. Grey 0 renders
// as options.black, 255 as options.white (linear between); lookups are
// nearest-texel, so an edge on a texel boundary stays exact.
struct TexturedBoard {
  cv::Mat texture;              // CV_8UC1
  double metres_per_texel = 0;  // > 0
  Eigen::Vector2d origin_texel{0, 0};
  std::vector<Eigen::Vector3d> corners;  // the board points with truth, board frame, metres
  Status Check() const;                  // kInvalidArgument naming the field
};

struct BoardRenderOptions {
  int supersample = 4;                            // samples per pixel along each axis, [1, 8]
  double blur_sigma_px = 0.7;                     // optics; 0: none
  double noise_sigma = 2.0;                       // grey levels; 0: none
  bool colour = false;                            // CV_8UC3 BGR (grey) instead of CV_8UC1
  int black = 30, white = 220, background = 128;  // grey levels
  Status Check() const;
};

struct BoardView {
  cv::Mat image;                         // CV_8UC1 or CV_8UC3
  std::vector<Eigen::Vector2d> corners;  // exact distorted pixel of each inner corner
  std::vector<bool> corner_in_image;     // inside [0, width) x [0, height), in front
  bool AllCornersInImage() const;
};

class BoardRenderer {
 public:
  // camera and board must pass their Check()s, and board be a chessboard
  // (asserted).
  BoardRenderer(const CameraModel& camera, const BoardSpec& board,
                const BoardRenderOptions& options = {});
  // A textured board (must pass its Check(), asserted); board() is then the
  // default BoardSpec and unused.
  BoardRenderer(const CameraModel& camera, TexturedBoard board,
                const BoardRenderOptions& options = {});

  BoardView Render(const Rigid3d& camera_from_board, uint64_t seed) const;
  // Exact distorted pixels of the inner corners (or the textured board's
  // corners); *in_image false when behind the camera or outside the image.
  std::vector<Eigen::Vector2d> ProjectCorners(const Rigid3d& camera_from_board,
                                              std::vector<bool>* in_image) const;

  const CameraModel& camera() const { return camera_; }
  const BoardSpec& board() const { return board_; }

 private:
  void PrecomputeRays();

  CameraModel camera_;
  BoardSpec board_;
  BoardRenderOptions options_;
  std::vector<Eigen::Vector3d> corners_;  // board frame, the truth's points
  bool textured_ = false;
  TexturedBoard texture_;
  // Ideal normalised ray (x/z, y/z) of every sample, row-major over the
  // supersampled image: the distortion is inverted once, not per view.
  std::vector<cv::Point2d> sample_rays_;
};

// n varied poses of the board in front of `camera`: distance 0.5-1.5 m (of
// the board centre), tilts up to max_tilt_deg about x and y, in-plane turns
// up to 30 degrees, the whole board (margin included) inside the image at
// least 4 px from its edge. Deterministic in seed. A ChArUco board gets the
// poses of the chessboard of its inner corners, moved by (-s, -s) (its first
// corner is at (s, s)). kInvalidArgument when the board fails Check() or
// cannot fit (too big for the view at these distances).
Result<std::vector<Rigid3d>> VariedBoardPoses(const CameraModel& camera, const BoardSpec& board,
                                              int n, uint64_t seed, double max_tilt_deg = 40.0);

}  // namespace cvbar
