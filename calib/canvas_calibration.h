// `cvbar-calib canvas`: projector-canvas calibration (seed section 2.4).
//
//   cvbar-calib canvas (--simulate | --camera rig.yaml [--camera-name NAME])
//       --captures DIR [--projectors N] [--projector-size 1024x768]
//       [--patterns-out DIR] [--pixels-per-metre PPM] --out canvas.yml [--report r.png]
//   cvbar-calib canvas --patterns-only --patterns-out DIR [--projector-size WxH]
//
// Each projector in turn shows full-screen patterns that a calibrated camera
// films; the others stay black. From the captures, per camera pixel, the
// projector pixel (u, v) that lit it is decoded; the camera's pose in the
// canvas frame (world) maps canvas points to camera pixels; so every canvas
// point gets its projector pixel, and the maps below follow.
//
// Patterns and capture files: calib/canvas_patterns.h; decoding:
// calib/canvas_decode.h (both included here). The steps' sources:
// canvas_patterns.cc, canvas_decode.cc, canvas_maps.cc (the maps),
// canvas_report.cc (the report) and canvas_calibration.cc (the command).
//
// Geometry. Canvas points are points of the plane z = 0 of the canvas frame
// (origin at the canvas centre, x right, y up, z towards the viewer,
// metres). A curved canvas is treated as seen from the camera: the point of
// the plane on the camera's line of sight stands for the surface point
// behind it (exact for a viewer at the camera, the usual single-camera
// assumption; the error elsewhere grows with the bulge and the parallax).
//
// Maps and file: calib/canvas_file.h (the renderer reads it too).
#pragma once

#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/canvas_decode.h"
#include "calib/canvas_file.h"
#include "calib/canvas_patterns.h"
#include "server/base/status.h"
#include "server/vision/camera.h"

namespace cvbar {

struct CanvasOptions {
  double pixels_per_metre = 0;  // 0: the projectors' median resolution on the canvas
  int fit_radius_px = 3;        // camera px around a cell's camera pixel
  int fill_radius_px = 8;       // wider fit for holes
  // kInvalidArgument naming the field: ppm 0 or in [10, 10000], radii in
  // [1, 16] with fill >= fit.
  Status Check() const;
};

// Progress in steps, for a progress bar: called after each finished step
// with step in [1, steps] and its stage, "patterns" (one simulated capture
// rendered), "decoding", "fitting" or "maps" (one projector each); returning
// false stops the run there with kCancelled. Empty: no calls, no change.
using CanvasStepFn = std::function<bool(int step, int steps, const char* stage)>;

// Largest axis-aligned all-nonzero rectangle of a CV_8U mask (histogram
// stack, O(rows x cols)); empty when none.
cv::Rect MaxRectangle(const cv::Mat& mask);

// The maps and usable area from the decoded captures of every projector.
// camera: world = canvas frame. sizes[i]: projector i's (width, height).
// kInvalidArgument when options fail Check(); kFailedPrecondition when no
// area is covered by all projectors. step counts 2 x projectors steps
// ("fitting", then "maps", per projector).
Result<CanvasCalibration> ComputeCanvasCalibration(
    const CameraModel& camera, const std::vector<DecodedProjector>& decoded,
    const std::vector<cv::Size>& sizes, const CanvasOptions& options,
    const std::function<void(const std::string&)>& progress = {}, const CanvasStepFn& step = {});

// The report PNG: the usable area over the camera image, each projector's
// canvas_to_projector field (u red, v green, invalid dark) and valid mask.
Status WriteCanvasReport(const CanvasCalibration& c, const CameraModel& camera,
                         const cv::Mat& camera_image, const std::string& path);
// The report's pieces (also the console's canvas desk images), CV_8UC3 BGR:
// the usable rectangle's outline and figures over camera_image (grey or BGR;
// empty: dark), camera-sized;
cv::Mat DrawCanvasUsable(const CanvasCalibration& c, const CameraModel& camera,
                         const cv::Mat& camera_image);
// one projector's canvas -> projector map minus the map's best-fit
// homography, grid-sized (hue: direction, brightness: length up to
// *max_px, the largest; black: invalid cells, or all when no fit).
cv::Mat DrawCanvasDisplacement(const ProjectorCalibration& p, double* max_px);

// The whole command.
struct CanvasCommandOptions {
  std::string captures;      // DIR of real captures, or with simulate: where to write them
  bool simulate = false;     // render the built-in rig's captures into `captures`
  std::string patterns_out;  // DIR: write the projector pattern images
  std::string camera;        // rig.yaml (world = canvas frame); simulate writes
                             // captures/camera_rig.yaml: its camera, then the
                             // projectors' pinholes p0, p1, ...
  std::string camera_name;   // camera in it (default: the first)
  int projectors = 2;        // real captures: count and size
  cv::Size projector_size{1024, 768};
  std::string out;     // canvas.yml
  std::string report;  // PNG
  CanvasOptions canvas;
  // Simulated rig sizes (tests use small ones).
  cv::Size sim_camera_size{1280, 960};
  Status Check() const;
};
// What a run computes before it writes anything: the calibration, the
// camera that filmed the captures, and its image of every projector's white
// (the per-pixel maximum: the report's background).
struct CanvasRun {
  CanvasCalibration calibration;
  CameraModel camera;
  cv::Mat camera_image;
};
// Patterns (if patterns_out), simulation (if simulate), decoding and maps:
// the run without the report and the file (out and report unused). step
// counts projectors x patterns "patterns" steps when simulating, then
// 3 x projectors ("decoding", "fitting", "maps"). Fails with one line naming
// the file or option.
Result<CanvasRun> CalibrateCanvas(const CanvasCommandOptions& options,
                                  const std::function<void(const std::string&)>& progress = {},
                                  const CanvasStepFn& step = {});
// CalibrateCanvas, the report, then the file; progress gets one line per
// long step. Fails with one line naming the file or option; writes no canvas
// file then.
Result<CanvasCalibration> RunCanvasCalibration(
    const CanvasCommandOptions& options,
    const std::function<void(const std::string&)>& progress = {}, const CanvasStepFn& step = {});

}  // namespace cvbar
