// The projector patterns of `cvbar-calib canvas` (calib/canvas_calibration.h)
// and the names of their capture files.
//
// Patterns (PatternSet), per axis (col: u, row: v):
//   white, black                 validity (shadow, contrast) per camera pixel
//   gray_{col,row}_BB, _BB_inv   Gray code of floor(u / quantum), bit BB
//                                (00 = most significant) and its inverse: the
//                                coarse position, quantum = period / 4 px
//   phase_{col,row}_K            sinusoid 0.5 + 0.5 cos(2 pi u / period -
//                                2 pi K / steps): the sub-pixel position
//                                within one period
// The phase gives u modulo the period to a few hundredths of a pixel; the
// Gray code picks the period (robust to a Gray error below period / 2). Why
// not OpenCV's structured_light GrayCodePattern: it decodes whole projector
// pixels only, and the 0.3 px target needs the phase anyway.
//
// Capture files (--captures DIR): "p<I>_<pattern>.png" for projector I, e.g.
// p0_white.png, p0_gray_col_03_inv.png, p1_phase_row_2.png; 8-bit grey (or
// colour, converted), all of the camera's size. --patterns-out writes the
// projector images as "<pattern>.png" (the same set for every projector).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

struct PatternSet {
  int width = 1024, height = 768;  // projector px
  int period_px = 32;              // phase period
  int phase_steps = 4;             // >= 3
  int quantum_px() const { return period_px / 4; }
  int Bits(int extent) const;  // Gray bits to cover extent / quantum stripes
  // Pattern names in capture order (header); the images in the same order.
  std::vector<std::string> Names() const;
  std::vector<cv::Mat> Images() const;  // CV_8UC1 width x height
  Status Check() const;
};

// Capture file name of a pattern: "p0_gray_col_03.png".
std::string CaptureName(int projector, const std::string& pattern);
// Writes the pattern images as DIR/<pattern>.png (created if missing);
// kUnavailable naming the folder or file that cannot be written.
Status WritePatterns(const PatternSet& set, const std::string& dir);

}  // namespace cvbar
