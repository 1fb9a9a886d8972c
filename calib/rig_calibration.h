// `cvbar-calib rig`: N >= 2 cameras calibrated together.
//
// Input: board views in sets (one instant, every camera), from a folder with
// one subfolder per camera (the camera's name), whose images are matched
// across cameras by file name:  views/left/0001.png, views/right/0001.png,
// views/top/0001.png, ... or from a `cvbar-trackd --record` recording (its
// synchronised sets; board_views.h). A camera that lacks a file, or did not
// see the board in it, simply has no view of that set. Chessboards and
// ChArUco boards (partial views count) alike.
//
// The calibration:
//   1. each camera's intrinsics by Zhang's method on its own views
//      (camera_calibration.h: outlier views rejected there drop out);
//   2. every view's board pose by solvePnP; camera poses chained from camera
//      0 over the cameras that share the most sets (the median of the
//      relative poses over shared sets);
//   3. the Ceres bundle adjustment (bundle_adjustment.h): all intrinsics,
//      poses, board poses and the board's warp, robust loss, outlier
//      corners and views rejected by name;
//   4. for two cameras, cv::stereoCalibrate on the same sets from the same
//      start, its RMS measured on the same corners (board poses refit with
//      its cameras fixed): the comparison the bundle adjustment must win;
//   5. the uncertainty (rig_uncertainty.h): triangulation at 1.0, 1.5 and
//      2.0 m along the rig's mean optical axis, projection maps per camera.
// The rig frame is camera 0's (the first subfolder in sorted order); a
// later `cvbar-calib extrinsics` moves it into the canvas frame.
//
// Writes the cvbar rig file (camera.h) atomically, read back by LoadRig
// before the rename, and an optional PNG report.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/board_views.h"
#include "calib/bundle_adjustment.h"
#include "calib/camera_calibration.h"
#include "calib/rig_uncertainty.h"
#include "server/base/status.h"
#include "server/vision/camera.h"

namespace cvbar {

struct RigCalibrationOptions {
  std::string images;                // folder of per-camera subfolders, or
  std::string recording;             // a .cvbrec recording
  std::vector<std::string> cameras;  // of the recording (empty: all)
  BoardSpec board;
  double max_view_error_px = 1.0;  // the per-camera Zhang step's outlier floor
  int min_views = 5;               // per camera
  BaOptions ba;
  std::string out;     // rig.yaml
  std::string report;  // optional PNG
  Status Check() const;
};

// Board views of N cameras: sets[k][c] is camera c's view of set k (no
// corners: not seen). All of one camera's images have sizes[c].
using RigViews = BoardViewSets;

struct RigCalibration {
  BaResult ba;                              // cameras in the rig frame (camera 0)
  std::vector<BaObservation> observations;  // what the bundle adjustment used
  // Every dropped view, "name: reason": by the per-camera Zhang step
  // ("intrinsics: ...") and by the bundle adjustment.
  std::vector<std::string> rejected;
  double opencv_rms_px = -1;  // two cameras: cv::stereoCalibrate on the same corners; else -1
  double ba_rms_on_opencv_views_px = -1;         // the bundle adjustment on those corners
  std::vector<PointUncertainty> working_points;  // at kWorkingDistances
  std::vector<double> seconds;                   // zhang, bundle adjustment, total
};

inline constexpr double kWorkingDistancesM[] = {1.0, 1.5, 2.0};

// Loads views from options.images: subfolders sorted by name, each
// subfolder's .png/.jpg/.bmp/.tif files; kNotFound naming the folder when it
// has fewer than 2 camera subfolders; image size mismatches name the file.
Result<RigViews> LoadRigViews(const std::string& folder, const BoardSpec& board);

// Calibrates from views. kFailedPrecondition naming the camera when one has
// too few views or shares no set with the others.
Result<RigCalibration> CalibrateRig(const RigViews& views, const RigCalibrationOptions& options);

// The whole command: load, calibrate, write options.out (and the report).
Result<RigCalibration> RunRigCalibration(const RigCalibrationOptions& options);

// The cvbar rig (world = rig frame = camera 0).
Rig RigOf(const BaResult& ba);

// A PNG a person looks at: per camera the corner coverage with residual
// vectors (scaled to ~10 px at the RMS), the projection uncertainty map at 1.5 m, and a text panel
// with RMS before/after, OpenCV's RMS, the warp and the working-point
// uncertainties.
Status WriteRigReport(const RigCalibration& c, const std::string& path);

}  // namespace cvbar
