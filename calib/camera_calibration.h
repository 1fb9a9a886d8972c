// `cvbar-calib camera`: one camera's intrinsics by Zhang's method.
//
// Views of a flat board (board_detector.h; ChArUco views may be partial,
// their object points from ObjectPointsOf) are calibrated with
// cv::calibrateCamera; each view's reprojection RMS (px) is then compared to
// max(max_view_error_px, 3 x the median view RMS), and views above it are
// rejected by name and the rest recalibrated, for at most 3 rounds and never
// below min_views. Views without a detected board are skipped by name.
//
// The output is OpenCV FileStorage YAML, readable by OpenCV's own tools:
//   camera_matrix            3x3 double, K (px)
//   distortion_coefficients  1x5 (k1 k2 p1 p2 k3) or 1x8 (+ k4 k5 k6, rational)
//   image_width, image_height  int, px
//   rms                      double, px: RMS reprojection error of kept views
//   per_view_rms             1xN double, px, in the order of `views`
//   views                    sequence of the kept image file names
// written atomically and read back before the rename (file_util.h).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/board_detector.h"
#include "calib/board_views.h"
#include "server/base/status.h"

namespace cvbar {

enum class DistortionModel { kFive, kRational8 };
Status ParseDistortionModel(const std::string& text, DistortionModel* out);  // "5" | "rational8"

struct CameraCalibrationOptions {
  // The views: exactly one of images, video, device, recording
  // (board_views.h).
  std::string images;  // glob(3) pattern, matches sorted
  std::string video;   // a video file, every `every`-th frame
  int every = 1;
  std::string device;  // a live V4L2 camera, until `views` views are kept
  int views = 20;
  std::string recording;  // a cvbar-trackd --record file ...
  std::string camera;     // ... and its camera (empty: its only one)
  BoardSpec board;
  DistortionModel model = DistortionModel::kFive;
  double max_view_error_px = 1.0;  // views above max(this, 3 x median) are outliers
  int min_views = 5;
  std::string out;     // camera.yml
  std::string report;  // optional PNG
  Status Check() const;
  // Exactly one input, and --camera only with --recording: kInvalidArgument
  // "give exactly one of --images, --video, --device, --recording".
  Status CheckInput() const;
};

struct RejectedView {
  std::string name, reason;  // reason: "no board found", "view RMS 4.1 px > 1.0 px"
};

struct CameraCalibration {
  cv::Size image_size;
  cv::Mat camera_matrix;            // 3x3 CV_64F
  cv::Mat distortion_coefficients;  // 1x5 or 1x8 CV_64F
  double rms = 0;                   // px, over kept views
  std::vector<std::string> views;   // kept, in input order
  std::vector<double> per_view_rms;
  std::vector<std::vector<cv::Point2f>> corners;  // kept views' corners
  std::vector<RejectedView> rejected;
};

// Calibrates from observations (all of image_size) with outlier rejection.
// kFailedPrecondition "too few views: N with a board, need M" when fewer
// than options.min_views remain.
Result<CameraCalibration> CalibrateCameraViews(const std::vector<BoardObservation>& views,
                                               cv::Size image_size,
                                               const CameraCalibrationOptions& options);

// The whole command: load the views of the input, detect, calibrate, write
// options.out (and the report). Fails with one line naming the file; writes
// nothing then.
Result<CameraCalibration> RunCameraCalibration(const CameraCalibrationOptions& options);

// Shared by the camera and stereo commands.
double Median(std::vector<double> v);  // of a non-empty vector

// One round of outlier rejection over views (or pairs) with these RMS
// errors: the indices above max(floor_px, 3 x median), worst first, no more
// than would leave min_views. *limit: the threshold used.
std::vector<size_t> OutlierViews(const std::vector<double>& rms, double floor_px, int min_views,
                                 double* limit);
// Rounds of rejection at most, in the camera and the stereo calibration.
inline constexpr int kMaxRejectionRounds = 3;

// v without the elements at `drop` (indices into v).
template <typename T>
std::vector<T> WithoutIndices(const std::vector<T>& v, const std::vector<size_t>& drop) {
  std::vector<bool> dropped(v.size(), false);
  for (size_t i : drop) dropped[i] = true;
  std::vector<T> out;
  for (size_t i = 0; i < v.size(); ++i)
    if (!dropped[i]) out.push_back(v[i]);
  return out;
}

// Writes the YAML above atomically, validated by reading it back.
Status WriteCameraCalibration(const CameraCalibration& c, const std::string& path);

// A PNG a person looks at: the image area with every kept corner (coverage,
// one colour per view), rejected views' names, and per-view error bars.
Status WriteCalibrationReport(const CameraCalibration& c, const std::string& path);
// The same picture, for a report that puts several side by side.
cv::Mat DrawCalibrationReport(const CameraCalibration& c);

// Encodes a PNG and writes it atomically (every calibration report).
Status WritePngAtomic(const cv::Mat& image, const std::string& path);

}  // namespace cvbar
