// One-line OpenCV error messages, for the canvas file and the canvas
// calibration (header only; in cvbar_canvas_file's surface, which
// cvbar_calib links).
#pragma once

#include <algorithm>
#include <opencv2/core.hpp>
#include <string>

namespace cvbar {

// OpenCV's message without the "OpenCV(4.x) file:line: error:" prefix and
// newlines: one line.
inline std::string OpenCvErrorLine(const cv::Exception& e) {
  std::string m = e.msg.empty() ? e.what() : e.msg;
  std::replace(m.begin(), m.end(), '\n', ' ');
  return m;
}

}  // namespace cvbar
