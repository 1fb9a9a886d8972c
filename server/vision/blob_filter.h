// Blob filter: connected sets of marker-labelled pixels and their centroids.
//
// Input is the colour filter's label image (0 = none, k + 1 = marker k) and
// the regions of interest it was written in. Runs of equal non-zero labels
// along each row are joined across rows (4- or 8-connected, union-find over
// runs), so the cost follows the number of runs, not the pixels.
//
// Centroid, two levels:
//   - area centroid of the labelled pixels, each row filled between its first
//     and last pixel (fill_rows) so highlights and noise holes do not pull it;
//   - sub-pixel refinement (subpixel, needs the BGR image). Labels only say
//     inside/outside: on anti-aliased balls that costs ~0.05 px, on shaded
//     ones ~0.2 px (the dark limb drops out and drags the centroid to the lit
//     side). Weighting does not help: on the shaded balls below a
//     value-weighted centroid is off by 1.6 px, a saturation-weighted one by
//     0.23 px (area centroid 0.25 px).
//     Instead every chord of the blob, along rows for x and along columns for
//     y, gets sub-pixel ends: a pixel across an end mixes the ball's colour,
//     shaded by an unknown factor, with the background,
//       p = beta * inside + gamma * outside   (least squares over B, G, R),
//     so its coverage 1 - gamma does not depend on the shading; `inside` is
//     read 3 px inside the end, `outside` 4-5 px outside (extrapolated
//     towards the ball). The end lies at the inner full pixel minus the summed
//     coverage, and each centroid coordinate is the length-weighted mean of
//     the chord centres (every chord of a disc or ellipse is centred on its
//     centre line). Chords shorter than 7 px, near the image edge, or whose
//     colours are too alike are skipped; with none left the area centroid
//     stays. Measured over 60 random sub-pixel positions, radius 8-15 px
//     (blob_filter_test prints them): flat anti-aliased disc, mean / max error
//     0.001 / 0.002 px (area centroid 0.056 / 0.17 px); shaded, blurred
//     (sigma 0.8), noisy (sigma 2) ball on a textured background 0.042 /
//     0.11 px (area centroid 0.23 / 0.41 px).
// Pixel convention as CameraModel: integer (u, v) are pixel centres, so a
// blob covering pixels 10..12 of a row has centroid x = 11.
// Roundness: lambda_min / lambda_max of the second-moment matrix (with the
// 1/12 pixel term), 1 for a disc, towards 0 for a line.
//
// Invariant expected of the rois: pairwise separated by at least one pixel
// (MergeTouchingRects in motion_filter.h makes them so); otherwise a blob
// across two rois is reported twice.
//
//   BlobFilter blobs(BlobFilterOptions{});
//   blobs.Find(labels, bgr, rois, markers, &found);
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "server/base/status.h"
#include "server/vision/colour_filter.h"

namespace cvbar {

struct Blob {
  int marker = -1;                                     // index into the marker list
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();  // pixels, centres at integers
  double area = 0.0;                                   // pixels (rows filled)
  cv::Rect bbox;                                       // pixels
  double roundness = 0.0;                              // [0, 1], 1 = disc
};

struct BlobFilterOptions {
  // 8-connected (true) or 4-connected pixels.
  bool eight_connected = true;
  // Fill each row of a blob between its first and last pixel before measuring.
  bool fill_rows = true;
  // Refine centroids to sub-pixel chord ends in the BGR image (see above).
  bool subpixel = true;
  // Area gates, pixels; 1 <= min_area <= max_area.
  double min_area = 12.0;
  double max_area = 40000.0;
  // Roundness gate; [0, 1].
  double min_roundness = 0.4;
  // Largest blobs kept per marker; [1, 1000].
  int max_blobs_per_marker = 4;

  // Names the first wrong field, e.g. "blobs.min_area: must be >= 1".
  Status Check() const;
};

class BlobFilter {
 public:
  // Options must pass Check() (CVBAR_CHECK).
  explicit BlobFilter(const BlobFilterOptions& options);

  // Finds the blobs of labels (CV_8UC1) inside rois (clipped to the image) for
  // the markers (label k + 1 = markers[k]; higher labels are ignored), gated
  // and at most max_blobs_per_marker per marker, largest first, grouped by
  // marker. bgr: the classified image (CV_8UC3, labels' size) for the
  // sub-pixel refinement, or empty for area centroids. `blobs` is cleared
  // first. When cut is not null it receives the bounding boxes of blobs (before
  // gating, area >= 1/4 min_area) that touch a roi edge lying inside the
  // image: blobs the roi may have cut.
  void Find(const cv::Mat& labels, const cv::Mat& bgr, const std::vector<cv::Rect>& rois,
            const std::vector<MarkerColour>& markers, std::vector<Blob>* blobs,
            std::vector<cv::Rect>* cut = nullptr);

  const BlobFilterOptions& options() const { return options_; }

 private:
  struct Run {
    int y, x0, x1;  // inclusive
    int label;
    int parent;
  };
  struct Acc {
    int label;
    double n, sx, sy, sxx, syy, sxy;
    int x0, y0, x1, y1;
    int span_y, span_x0, span_x1;  // the row span being built (fill_rows)
  };
  void ScanRoi(const cv::Mat& labels, const cv::Rect& roi, int num_markers);
  void Measure(const cv::Rect& roi, const cv::Size& image, std::vector<Blob>* out,
               std::vector<cv::Rect>* cut);
  int FindRoot(int i);
  void Refine(const cv::Mat& labels, const cv::Mat& bgr, Blob* blob);

  BlobFilterOptions options_;
  std::vector<Run> runs_;
  std::vector<int> row_first_run_;
  std::vector<int> slot_;
  std::vector<Acc> accs_;
  std::vector<Blob> candidates_;
};

}  // namespace cvbar
