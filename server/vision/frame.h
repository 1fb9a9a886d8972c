// Camera frames as they travel from a FrameSource into the tracker.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace cvbar {

struct CameraFrame {
  cv::Mat image;             // CV_8UC3, BGR; empty when the camera delivered nothing
  int64_t t_capture_ns = 0;  // mid-exposure, CLOCK_MONOTONIC (or the recording's clock)
  uint64_t seq = 0;          // the camera's own frame counter
  // Where the frame came from, for messages: a file path; empty for cameras.
  std::string origin;
  bool ok() const { return !image.empty(); }
};

// One synchronised set: frames[i] comes from rig camera i.
struct FrameSet {
  uint64_t seq = 0;
  int64_t t_capture_ns = 0;  // mean of the frames' capture times
  // When the daemon had the whole set (the source returned it),
  // CLOCK_MONOTONIC; 0 until the daemon takes it.
  int64_t t_receive_ns = 0;
  std::vector<CameraFrame> frames;
};

}  // namespace cvbar
