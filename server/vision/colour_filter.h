// Colour filter: labels marker-coloured pixels, corrected for the colour of
// the illumination by a grey-world estimate.
//
// Marker colours are boxes in OpenCV's 8-bit HSV space: hue in [0, 180)
// (degrees / 2; a range wraps through 0 when hue_min > hue_max, e.g. red
// 170..7), saturation and value in [0, 255] with lower bounds only. Where
// boxes overlap, the first marker of the list wins.
//
// Grey world: the scene is assumed grey on average. Per-channel means are
// taken over a sparse grid of the frame (as many samples as one every
// grey_world_step_px pixels in x and y, laid out as denser, fewer rows) and
// smoothed over time (an exponential moving average); the gains
//   gain_c = mean_grey / mean_c,  mean_grey = (mean_b + mean_g + mean_r) / 3
// turn a colour cast into grey while keeping the overall brightness, and the
// corrected colour is pixel_c * gain_c (clamped to 255). A global brightness
// change leaves the gains alone: hue and saturation do not depend on it.
//
// Speed: the gains are folded into a 32x32x32 look-up table from the raw
// (uncorrected) colour, quantised to 5 bits per channel, to the marker label;
// the table is rebuilt (~0.3 ms) only when a gain has moved by more than
// lut_rebuild_change since the last build. Classification runs only inside the
// given regions of interest; 16-pixel blocks whose chroma (max - min) is below
// the smallest chroma of any labelled table cell are written as 0 without
// touching the table (same labels, fewer look-ups).
//
//   ColourFilter filter(ColourFilterOptions{}, {*NamedMarkerColour("red")});
//   filter.UpdateIllumination(bgr);
//   filter.Classify(bgr, rois, &labels);  // labels(y, x) == 1: red
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

struct MarkerColour {
  std::string name;
  double hue_min = 0.0;  // [0, 180]; the range wraps through 0 when hue_min > hue_max
  double hue_max = 180.0;
  double sat_min = 100.0;  // [0, 255]
  double val_min = 40.0;   // [0, 255]

  // True when (h, s, v) (OpenCV 8-bit HSV units) lies inside the colour box.
  bool Contains(double h, double s, double v) const;
  // Names the wrong field: "marker 'red'.hue_min: must be in [0, 180]".
  Status Check() const;
  // Same name and range: markers whose colours compare equal form one class.
  bool operator==(const MarkerColour&) const = default;
};

// Presets for markers of plain, saturated colours: red, orange, yellow, green,
// cyan, blue, magenta (disjoint hue ranges; saturation floors of 100-150 keep
// skin, wood and blue-grey cloth out). NotFound for other names.
Result<MarkerColour> NamedMarkerColour(const std::string& name);
// The preset names, in hue order.
const std::vector<std::string>& MarkerColourNames();

// Per-channel multipliers applied to a raw BGR pixel.
struct IlluminationGains {
  double b = 1.0, g = 1.0, r = 1.0;
};

// HSV of the corrected colour of a raw BGR pixel, in OpenCV 8-bit units
// (h in [0, 180), s and v in [0, 255]), computed in floating point.
void CorrectedHsv(double b, double g, double r, const IlluminationGains& gains, double* h,
                  double* s, double* v);

struct ColourFilterOptions {
  // Estimate and correct the illumination colour (grey world); off: gains 1.
  bool grey_world = true;
  // Grid step of the grey-world sample, pixels; [1, 256].
  int grey_world_step_px = 8;
  // Weight of the newest frame in the moving average of the means; (0, 1].
  double grey_world_smoothing = 0.2;
  // Gains are clamped to [1 / max_gain, max_gain]; [1, 8].
  double max_gain = 2.0;
  // Rebuild the look-up table when a gain moved by more than this fraction; [0, 1].
  double lut_rebuild_change = 0.01;

  // Names the first wrong field, e.g. "colour.max_gain: must be in [1, 8]".
  Status Check() const;
};

class ColourFilter {
 public:
  // Options must pass Check(), every marker must pass Check() and there may be
  // at most 254 markers (CVBAR_CHECK).
  ColourFilter(const ColourFilterOptions& options, std::vector<MarkerColour> markers);

  // Replaces the marker list (same preconditions); the table is rebuilt lazily.
  void SetMarkers(std::vector<MarkerColour> markers);
  // Folds a new frame (CV_8UC3 BGR, any size) into the grey-world estimate.
  // Does nothing when options.grey_world is false.
  void UpdateIllumination(const cv::Mat& bgr);
  // Forgets the illumination estimate (gains back to 1 until the next update).
  void ResetIllumination();
  // Uses these gains instead of an estimate of its own (a viewer classifying
  // another filter's frames under that filter's gains; they hold until the
  // next UpdateIllumination or ResetIllumination).
  void SetGains(const IlluminationGains& gains) { gains_ = gains; }
  // Writes labels (CV_8UC1, bgr's size, allocated by the caller) inside each
  // roi: 0 = no marker, k + 1 = markers()[k]; pixels outside the rois are left
  // as they were. Rois are clipped to the image; overlapping rois are merely
  // classified twice.
  void Classify(const cv::Mat& bgr, const std::vector<cv::Rect>& rois, cv::Mat* labels);
  // Label of one raw BGR pixel through the table (same result as Classify).
  int Label(uint8_t b, uint8_t g, uint8_t r);

  // Gains of the current estimate (1, 1, 1 before the first update).
  const IlluminationGains& gains() const { return gains_; }
  const std::vector<MarkerColour>& markers() const { return markers_; }
  // Times the table was built (for tests and statistics).
  int lut_builds() const { return lut_builds_; }

  // The instantaneous grey-world gains of one frame (no smoothing), clamped
  // like the filter's; (1, 1, 1) for an empty or black frame.
  static IlluminationGains EstimateGains(const cv::Mat& bgr, int step_px, double max_gain);

 private:
  void EnsureLut();
  void BuildLut();
  void GainsFromMeans();

  ColourFilterOptions options_;
  std::vector<MarkerColour> markers_;
  IlluminationGains gains_;
  IlluminationGains lut_gains_;
  bool lut_valid_ = false;
  bool have_means_ = false;
  double mean_b_ = 0.0, mean_g_ = 0.0, mean_r_ = 0.0;
  int lut_builds_ = 0;
  // Smallest raw chroma (max - min channel) that may belong to a marker under
  // the table's gains; blocks below it skip the table.
  uint8_t chroma_floor_ = 0;
  std::vector<uint8_t> lut_;  // 1 << 15 entries, index (b>>3)<<10 | (g>>3)<<5 | r>>3
};

// Fits a marker colour to the pixels of bgr (CV_8UC3) inside rect, corrected by
// gains: the dominant hue of the saturated pixels (S >= 60, V >= 30) and its
// robust spread (2nd..98th percentile plus a margin of 4, wrap-around
// handled), sat_min and val_min from the 5th percentiles with a margin.
// InvalidArgument when rect is empty or not inside the image; FailedPrecondition
// when fewer than 20 saturated pixels are found.
Result<MarkerColour> FitMarkerColour(const cv::Mat& bgr, cv::Rect rect, const std::string& name,
                                     const IlluminationGains& gains = {});

}  // namespace cvbar
