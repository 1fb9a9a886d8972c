// The canvas calibration file `cvbar.canvas.v1` and its in-memory form.
//
// Written by `cvbar-calib canvas` (calib/canvas_calibration.h), read by it
// and by cvbar-render's warp pass; a library of its own (OpenCV core only)
// so that the renderer does not link the calibration (Ceres, sources).
//
// Maps, per projector:
//   canvas_to_projector  grid over the usable rectangle at pixels_per_metre;
//                        cell (r, c) centre at x = x0 + (c + 0.5) / ppm,
//                        y = y1 - (r + 0.5) / ppm (row 0 at the top); value:
//                        the projector pixel (u, v) that lands there (pixel
//                        centres at integers). Found by a robust local affine
//                        fit of the decoded (u, v) over the camera pixels
//                        around the cell's camera pixel (the inversion by
//                        interpolation of the seed); small holes filled by a
//                        wider fit; cells the projector does not reach are 0
//                        in canvas_valid.
//   projector_to_canvas  per projector pixel, the canvas point (x, y) in
//                        metres (what the renderer's warp pass samples);
//                        the piecewise-linear inverse of the full-footprint
//                        grid; NaN and 0 in projector_valid where it does not
//                        land on the seen canvas.
// The usable area is the largest axis-aligned rectangle of the plane covered
// by every projector (maximal rectangle on the coverage grid).
//
// File (OpenCV FileStorage YAML; the maps are !!opencv-matrix stored
// base64, so 2 x 1024x768 projectors make ~40 MB, not ~150 MB of text;
// OpenCV's own FileStorage reads it):
//   format             "cvbar.canvas.v1"
//   corners_in_world   4 x [x, y, z] (a YAML sequence of 4 points), metres:
//                      the usable rectangle's corners, top-left, top-right,
//                      bottom-right, bottom-left (z = 0)
//   size_m             [width, height] of the usable rectangle, metres
//   pixels_per_metre   double: grid resolution of canvas_to_projector
//   grid_cols, grid_rows  int: its size
//   projector_count    int
//   projectors         sequence of maps, one per projector:
//     name, width, height            string, int px, int px
//     canvas_to_projector            grid_rows x grid_cols CV_32FC2 (u, v)
//     canvas_valid                   grid_rows x grid_cols CV_8U (0 | 1)
//     projector_to_canvas            height x width CV_32FC2 (x, y) metres
//     projector_valid                height x width CV_8U (0 | 1)
// written atomically and read back with LoadCanvasCalibration before the
// rename.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

struct ProjectorCalibration {
  std::string name;
  int width = 0, height = 0;
  cv::Mat canvas_to_projector, canvas_valid;  // grid (header)
  cv::Mat projector_to_canvas, projector_valid;
};

struct CanvasCalibration {
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // usable rectangle, metres, x0 < x1, y0 < y1
  double pixels_per_metre = 0;
  std::vector<ProjectorCalibration> projectors;
  double width_m() const { return x1 - x0; }
  double height_m() const { return y1 - y0; }
  double area_m2() const { return width_m() * height_m(); }
  cv::Mat CornersInWorld() const;  // 4x3 CV_64F, order in the header
  // Centre of grid cell (r, c), metres.
  cv::Point2d CellCentre(int r, int c) const {
    return {x0 + (c + 0.5) / pixels_per_metre, y1 - (r + 0.5) / pixels_per_metre};
  }
};

Status WriteCanvasCalibration(const CanvasCalibration& c, const std::string& path);
// Rejects a missing, truncated, wrong-typed or wrong-sized key with one line
// "<path>: <key>: <why>".
Result<CanvasCalibration> LoadCanvasCalibration(const std::string& path);

}  // namespace cvbar
