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
//   - sub-pixel refinement (subpixel, needs the BGR image): a disc edge fit.
//     Labels only say inside/outside: on shaded balls the dark limb drops out
//     and drags the area centroid 0.1-0.4 px towards the light. The fit instead
//     models every pixel of a band around the edge (from 2.5 px inside to
//     1.5 px outside) as a mix of the ball's colour, shaded by an unknown
//     factor, and the background right behind it:
//       p = beta * ball + gamma * background     (least squares over B, G, R)
//     so that the pixel's coverage 1 - gamma does not depend on the shading.
//     `ball` is the mean colour of the blob's labelled core (more than 2.5 px
//     inside the edge); `background` is read (bilinearly) 1.5 px outside the
//     current edge estimate along the pixel's own ray from the centre, so a
//     background that changes around the ball (a head silhouette, a hairline,
//     a door frame) is taken where it is. The coverages are then fitted with
//     a blurred disc, coverage(rho) = Phi((r - rho) / sigma), over centre,
//     radius and edge width sigma (the lens blur and the pixel), by robust
//     Gauss-Newton (Tukey weights, cut-off 0.5 then 0.2 in coverage units,
//     the background re-read around the refined disc in between). Pixels
//     whose background does not match (another object touching or covering
//     the ball: a rod, a stick, the hair) get large residuals and drop out.
//     Blobs below ~3.5 px radius, fits that fail or wander more than
//     max(1.5 px, 0.3 r) from the area centroid keep the area centroid. Bands
//     of more than 256 pixels are subsampled (cost ~20 us a blob).
//     Why not the chord ends of rows and columns (the previous method): each
//     end needs a background colour read 4-5 px out along the row, which is
//     wrong whenever the background changes within those pixels (on the
//     synthetic rig's head markers that biased centroids by 0.1-0.6 px), and
//     its extrapolation amplified the noise ~3x.
//     Measured over 60 random sub-pixel positions each (blob_filter_test
//     prints them), mean / max error in px, edge fit vs chord ends vs area
//     centroid: flat anti-aliased disc, r 8-15, no blur: 0.006 / 0.013 (the
//     unblurred edge is a box, not the model's Phi) vs 0.001 / 0.002 vs
//     0.056 / 0.17; shaded, blurred (0.8), noisy (2) ball on texture:
//     0.027 / 0.066 vs 0.042 / 0.11 vs 0.23 / 0.41; r 5.5-8, blur 0.7, noise 2,
//     over a two-tone boundary: 0.011 / 0.023 vs 0.025 / 0.052 vs 0.22 / 0.31;
//     0.3-2 px from a background edge: 0.027 / 0.058 vs 0.10 / 0.15 vs
//     0.22 / 0.31; outer 20 % covered by a dark rod: 0.024 / 0.040 vs
//     0.11 / 0.19 vs 0.21 / 0.33.
//     A sphere off the optical axis images to a slightly elongated ellipse
//     (axis ratio 1/cos(theta), 5 % at 18 degrees); the circle fit stays
//     centred on it by symmetry as long as most of the edge is used. (An
//     ellipse fit was tried: its two extra degrees of freedom absorb a
//     corrupted arc, e.g. a hairline, as a shifted, stretched ellipse.)
// Fill: labelled pixels / area. A marker is solid (fill > 0.9 even with noise
// holes); speckle of a weakly coloured surface that happens to cross a colour
// threshold (a bluish shirt) forms large, round but sparse blobs, which the
// min_fill gate drops.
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
  double fill = 0.0;                                   // labelled pixels / area, (0, 1]
  // Sub-pixel edge fit (subpixel): edge radius and width (sigma), pixels;
  // 0 when the area centroid was kept.
  double edge_radius = 0.0;
  double edge_sigma = 0.0;
};

struct BlobFilterOptions {
  // 8-connected (true) or 4-connected pixels.
  bool eight_connected = true;
  // Fill each row of a blob between its first and last pixel before measuring.
  bool fill_rows = true;
  // Refine centroids by the disc edge fit in the BGR image (see above).
  bool subpixel = true;
  // Area gates, pixels; 1 <= min_area <= max_area.
  double min_area = 12.0;
  double max_area = 40000.0;
  // Roundness gate; [0, 1].
  double min_roundness = 0.4;
  // Fill gate (labelled pixels / area); [0, 1].
  double min_fill = 0.6;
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
    double labelled;
    int x0, y0, x1, y1;
    int span_y, span_x0, span_x1;  // the row span being built (fill_rows)
  };
  void ScanRoi(const cv::Mat& labels, const cv::Rect& roi, int num_markers);
  void Measure(const cv::Rect& roi, const cv::Size& image, std::vector<Blob>* out,
               std::vector<cv::Rect>* cut);
  int FindRoot(int i);
  void Refine(const cv::Mat& labels, const cv::Mat& bgr, Blob* blob);

  // Scratch of the edge fit, structure of arrays (SIMD): pixel centres
  // relative to the fit's origin and their coverages.
  std::vector<float> edge_x_, edge_y_, edge_cover_;

  BlobFilterOptions options_;
  std::vector<Run> runs_;
  std::vector<int> row_first_run_;
  std::vector<int> slot_;
  std::vector<Acc> accs_;
  std::vector<Blob> candidates_;
};

}  // namespace cvbar
