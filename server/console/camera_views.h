// The console's camera views: what an operator sees of one camera, drawn
// from a sampled frame on the console's worker thread (never the tracking
// thread) and encoded as JPEG.
//
//   image    the camera image as captured
//   motion   the image dimmed, with the motion filter's moving pixels in
//            white (the tracker's own mask, at its subsampled resolution)
//   colour   the image dimmed, with each pixel that passes a marker colour
//            (one colour class, or all) in that marker's colour: the
//            tracker's colour filter under the frame's grey-world gains
//   preview  the same for a colour box being taught, before it is saved
// Each may carry the blobs the tracker found (circle, id and colour class).
//
//   CVBAR_ASSIGN_OR_RETURN(ViewSpec spec, ParseViewSpec(json_item, colours, cameras));
//   cv::Mat bgr = DrawCameraView(sample, spec, colours);
//   std::string jpeg = EncodeJpeg(bgr, 80);
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/status.h"
#include "server/console/json_reader.h"
#include "server/vision/blob_filter.h"
#include "server/vision/colour_filter.h"

namespace cvbar {

// One camera of one sampled frame set, as the console keeps it.
struct CameraSample {
  cv::Mat image;        // BGR, a copy the console owns; empty: not sampled
  cv::Mat motion_mask;  // the motion filter's mask (subsampled; 255 moving); may be empty
  IlluminationGains gains;
  std::vector<Blob> blobs;  // raw (distorted) centroids; Blob::marker: colour class
  uint64_t seq = 0;
  int64_t t_capture_ns = 0;
};

struct ViewSpec {
  enum class Kind { kImage, kMotion, kColour, kPreview };
  int camera = 0;
  Kind kind = Kind::kImage;
  int colour = -1;  // kColour: the colour class shown; -1: all
  bool blobs = false;
  MarkerColour box;  // kPreview: the box being taught
  // "0/colour:red/b": one key per distinct view, so clients asking for the
  // same view share one encoding.
  std::string Key(const std::vector<MarkerColour>& colours) const;
};
const char* ViewKindName(ViewSpec::Kind kind);  // "image", "motion", "colour", "preview"

// From a watch item {"camera","view","colour","blobs","box"}; errors name the
// field ("views[1].colour: no colour class 'pink' (red, green, blue)").
Result<ViewSpec> ParseViewSpec(const JsonValue& item, const std::string& where,
                               const std::vector<MarkerColour>& colours, int cameras);

// A colour box {"hue_min","hue_max","sat_min","val_min"} in OpenCV's ranges
// (hue 0..180, the others 0..255); errors name where.field.
Result<MarkerColour> ParseColourBox(const JsonValue& box, const std::string& where);

// Draws the view (sample.image must be non-empty). Colour class c is drawn
// in a saturated colour of its own hue range's middle.
cv::Mat DrawCameraView(const CameraSample& sample, const ViewSpec& spec,
                       const std::vector<MarkerColour>& colours);
// Pixels of sample.image that pass `colour` under the sample's gains (CV_8UC1, 255: passes).
cv::Mat ColourMask(const CameraSample& sample, const MarkerColour& colour);

// JPEG bytes (quality 1..100); empty for an empty image.
std::string EncodeJpeg(const cv::Mat& bgr, int quality);

}  // namespace cvbar
