// `cvbar-calib stereo`: a calibrated camera pair from chessboard image pairs.
//
// Left and right images are paired in sorted order (equal counts required),
// or a recording's sets give the pairs; a pair is used only when the board
// is found in both (others are skipped by name), with the corners both views
// hold (ChArUco: at least the board's min_corners). Each camera's intrinsics come from its own
// views by Zhang's method (camera_calibration.h; a view it rejects drops its pair), then
// cv::stereoCalibrate finds camera 2's pose in camera 1's frame with the
// intrinsics fixed, and, with refine, once more jointly refining everything
// from there (CALIB_USE_INTRINSIC_GUESS); the lower RMS wins. Pairs whose
// RMS exceeds max(max_view_error_px, 3 x the median pair RMS) are rejected by
// name and the rest recalibrated, for at most 3 rounds, never below
// min_views.
//
// The output is OpenCV FileStorage YAML (what OpenCV's stereo samples read):
//   K1, K2       3x3 double, intrinsics of camera 1 (left) and 2 (right), px
//   D1, D2       1x5 (k1 k2 p1 p2 k3) or 1x8 (rational) double
//   R, T         3x3, 3x1 double: x_in_camera2 = R * x_in_camera1 + T, metres
//   E, F         3x3 double: essential and fundamental matrix (x2^T F x1 = 0)
//   image_width, image_height  int, px
//   rms          double, px: the stereo RMS reprojection error of kept pairs
// written atomically and read back before the rename (file_util.h).
//
// StereoRig() turns it into a cvbar rig (camera.h) with camera 1's frame as
// the world; the tracker's world is the canvas frame, which a later step
// (cvbar-calib extrinsics) moves the rig into.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/camera_calibration.h"
#include "server/base/status.h"
#include "server/vision/camera.h"

namespace cvbar {

struct StereoCalibrationOptions {
  // The pairs: left and right, or recording (board_views.h).
  std::string left, right;  // glob(3) patterns, matches sorted
  std::string recording;    // a cvbar-trackd --record file: its synchronised sets
  std::string cameras;      // "A,B" of the recording (empty: its only two)
  BoardSpec board;
  DistortionModel model = DistortionModel::kFive;
  double max_view_error_px = 1.0;  // pairs above max(this, 3 x median) are outliers
  int min_views = 5;
  bool refine = true;   // try the joint refinement after CALIB_FIX_INTRINSIC
  std::string out;      // stereo.yml
  std::string rig_out;  // optional cvbar rig file (5-coefficient model only)
  std::string report;   // optional PNG: both cameras' coverage and per-pair errors
  Status Check() const;
  // --left and --right, or --recording [--cameras]: kInvalidArgument naming
  // the flag.
  Status CheckInput() const;
};

// One pair's detected corners (either may be empty: no board found).
struct StereoObservation {
  BoardObservation left, right;
};

struct StereoCalibration {
  cv::Size image_size;
  cv::Mat K1, D1, K2, D2;                            // CV_64F, as in the file
  cv::Mat R, T, E, F;                                // CV_64F 3x3, 3x1, 3x3, 3x3
  double rms = 0;                                    // px, the kept solution's
  double rms_fixed = 0;                              // px, with the intrinsics fixed
  double rms_joint = -1;                             // px, after the joint refinement; -1: not run
  bool refined = false;                              // the joint refinement was kept
  std::vector<std::string> left_views, right_views;  // kept pairs, in input order
  std::vector<double> per_pair_rms;                  // px, sqrt of the mean of both cameras'
  std::vector<std::vector<cv::Point2f>> left_corners, right_corners;  // kept pairs'
  std::vector<RejectedView> rejected;                                 // named "left + right"
};

// Calibrates from observations (all of image_size). kFailedPrecondition "too
// few pairs: N with a board in both, need M".
Result<StereoCalibration> CalibrateStereoPairs(const std::vector<StereoObservation>& pairs,
                                               cv::Size image_size,
                                               const StereoCalibrationOptions& options);

// The whole command: glob both (or read the recording), pair, detect,
// calibrate, write options.out
// (and options.rig_out). One line naming the file on failure; writes nothing.
Result<StereoCalibration> RunStereoCalibration(const StereoCalibrationOptions& options);

// A PNG a person looks at: each camera's corner coverage over its image
// (one hue per pair), per-pair error bars, and the pair's figures
// (baseline, RMS fixed / joint, rejected pairs).
Status WriteStereoReport(const StereoCalibration& c, const std::string& path);

// Writes the YAML above atomically, validated by reading it back.
Status WriteStereoCalibration(const StereoCalibration& c, const std::string& path);

// Cameras "left" and "right", camera 1 (left) at the world origin. Only the
// 5-coefficient model fits a rig file: kFailedPrecondition otherwise.
Result<Rig> StereoRig(const StereoCalibration& c);

}  // namespace cvbar
