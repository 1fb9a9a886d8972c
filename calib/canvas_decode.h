// Decoding the captures of `cvbar-calib canvas` (calib/canvas_calibration.h):
// per camera pixel, the projector pixel that lit it. The Gray code of the
// white/black-thresholded stripe pairs gives the period, the phase steps'
// arctangent the position within it (calib/canvas_patterns.h); a pixel is
// valid when white - black reaches min_contrast, the phase's amplitude
// min_modulation of it, and the position lies in the projector's image.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/canvas_patterns.h"
#include "server/base/status.h"

namespace cvbar {

struct DecodeOptions {
  double min_contrast = 25;     // grey levels, white - black
  double min_modulation = 0.2;  // phase amplitude / (white - black)
};

// Per camera pixel: projector pixel (CV_32FC2) and valid mask (CV_8U 0|1).
struct DecodedProjector {
  cv::Mat uv, valid;
};

// captures in PatternSet::Names() order, all CV_8UC1 of one size (asserted
// by the caller: LoadCaptures checks files).
DecodedProjector DecodePatterns(const std::vector<cv::Mat>& captures, const PatternSet& set,
                                const DecodeOptions& options = {});

// Loads p<projector>_<name>.png for every pattern; fails naming the file
// when it is missing, unreadable, or not camera_size.
Result<std::vector<cv::Mat>> LoadCaptures(const std::string& dir, int projector,
                                          const PatternSet& set, cv::Size camera_size);

}  // namespace cvbar
