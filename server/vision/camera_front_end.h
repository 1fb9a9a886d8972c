// The per-camera image front end of the tracker: motion filter -> colour
// filter -> blob filter, from a BGR frame to marker blobs.
//
// Where the colour filter looks (regions of interest, ROIs):
//   - the moving regions of the motion filter (when enabled), and
//   - a square window of +-window_px around each hint: the last known or
//     predicted pixel position of a marker in this camera, which keeps a
//     marker that stopped moving (and so joined the background) tracked;
//   - the whole image when there is neither motion nor a hint (first frames,
//     all markers lost), and every full_scan_every-th frame when set, so that
//     a marker that appears without moving is found.
// The ROIs are clipped and merged until pairwise separated, so no pixel is
// classified twice and no blob is counted twice. A blob cut by an ROI edge
// (a hint that was off) makes that ROI grow once around it and the frame be
// classified again (regrow_cut_blobs).
// The grey-world estimate is updated from every frame (sparse grid).
//
// One instance per camera; an instance is not thread-safe, instances for
// different cameras may run on different threads.
// Budget: ~0.35 ms per 640x480 image on one core for all three stages;
// tests/vision/front_end_bench.cc measures it. Process allocates nothing once
// its buffers have grown (the by-value overload allocates the returned vector).
//
//   CameraFrontEnd fe(FrontEndOptions{}, markers, 640, 480);
//   std::vector<Blob> blobs;
//   fe.Process(frame.image, predicted_px, &blobs);
//   Log(fe.timings().colour_ms);
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/status.h"
#include "server/vision/blob_filter.h"
#include "server/vision/colour_filter.h"
#include "server/vision/motion_filter.h"

namespace cvbar {

struct FrontEndOptions {
  MotionFilterOptions motion;
  ColourFilterOptions colour;
  BlobFilterOptions blobs;
  // Run the motion filter; off: only hints (or the whole image) are searched.
  bool use_motion_filter = true;
  // Half-size of the search window around each hint, full-resolution pixels; [1, 4096].
  int window_px = 40;
  // Also search the whole image every n-th frame; 0 = only when nothing is known; [0, 1e6].
  int full_scan_every = 0;
  // Grow an ROI around a blob it cut and classify again, once per frame.
  bool regrow_cut_blobs = true;

  // Checks the stage options too; names the field ("front_end.window_px: ...",
  // "motion.still_y: ...").
  Status Check() const;
};

// Milliseconds spent in each stage by the last Process call (colour includes
// the grey-world update and any reclassification of regrown ROIs).
struct FrontEndTimings {
  double motion_ms = 0.0;
  double colour_ms = 0.0;
  double blob_ms = 0.0;
  double total_ms() const { return motion_ms + colour_ms + blob_ms; }
};

class CameraFrontEnd {
 public:
  // width x height: the camera's image size. Options and markers must pass
  // Check() (CVBAR_CHECK); at most 254 markers.
  CameraFrontEnd(const FrontEndOptions& options, std::vector<MarkerColour> markers, int width,
                 int height);
  // Movable, not copyable: a copy would share the cv::Mat buffers.
  CameraFrontEnd(const CameraFrontEnd&) = delete;
  CameraFrontEnd& operator=(const CameraFrontEnd&) = delete;
  CameraFrontEnd(CameraFrontEnd&&) = default;
  CameraFrontEnd& operator=(CameraFrontEnd&&) = default;

  // Processes one frame (CV_8UC3 BGR, width x height). hint_px: last known or
  // predicted pixel positions of markers in this camera, may be empty.
  // Returns the gated blobs, grouped by marker, largest first. A frame the
  // front end does not Accept() yields no blobs and changes no state (warned
  // about once per instance; the Tracker checks first and names the camera).
  void Process(const cv::Mat& bgr, const std::vector<Eigen::Vector2d>& hint_px,
               std::vector<Blob>* blobs);
  std::vector<Blob> Process(const cv::Mat& bgr, const std::vector<Eigen::Vector2d>& hint_px);

  // Fits a marker colour to the pixels in rect (see FitMarkerColour), under the
  // grey-world gains of this very frame when grey world is on. A marker of that
  // name is replaced in place; otherwise the colour is appended as a new marker.
  Result<MarkerColour> Teach(const cv::Mat& bgr, cv::Rect rect, const std::string& name);
  // Replaces the marker list (CVBAR_CHECK as in the constructor).
  void SetMarkers(std::vector<MarkerColour> markers);
  // Forgets background and illumination (e.g. after the camera was moved).
  void Reset();

  // True when bgr is CV_8UC3 of width() x height(): what Process() handles.
  bool Accepts(const cv::Mat& bgr) const {
    return bgr.type() == CV_8UC3 && bgr.cols == width_ && bgr.rows == height_;
  }
  const FrontEndTimings& timings() const { return timings_; }
  // Current grey-world gains.
  const IlluminationGains& gains() const { return colour_.gains(); }
  // The ROIs searched by the last call (merged, full-resolution pixels).
  const std::vector<cv::Rect>& rois() const { return rois_; }
  // Label image of the last call; valid inside rois() only.
  const cv::Mat& labels() const { return labels_; }
  const MotionFilter& motion() const { return motion_; }
  const ColourFilter& colour() const { return colour_; }
  const std::vector<MarkerColour>& markers() const { return colour_.markers(); }
  const FrontEndOptions& options() const { return options_; }
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  FrontEndOptions options_;
  int width_, height_;
  MotionFilter motion_;
  ColourFilter colour_;
  BlobFilter blobs_;
  cv::Mat labels_;
  std::vector<cv::Rect> rois_;
  std::vector<cv::Rect> cut_;
  FrontEndTimings timings_;
  uint64_t frame_count_ = 0;
  bool warned_bad_frame_ = false;
};

}  // namespace cvbar
