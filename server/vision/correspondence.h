// Correspondence: which blobs in different cameras are images of the same
// physical marker.
//
// Concept. Markers are told apart only by colour class, so blobs of one
// class are matched across cameras by geometry. Two blobs x_a (camera a) and
// x_b (camera b) can be one marker only if each lies near the epipolar line
// of the other; their cost is the symmetric epipolar distance
//   d(x_a, x_b) = (dist(x_b, F_ab x_a) + dist(x_a, F_ab^T x_b)) / 2   [pixels]
// and pairs above max_epipolar_px are never matched. Matching works per
// colour class:
//   1. With 3 or more cameras, every gated pair not already part of a track
//      is triangulated (the point nearest both rays) and projected into the
//      other cameras; the nearest blob within max_reprojection_px in each
//      joins the track, which is re-triangulated from all its rays and loses
//      its worst view while one is off by more than the gate. Tracks seen by
//      >= 3 cameras are taken first, most views and lowest RMS reprojection
//      error first, without reusing a blob. A ghost (a wrong pair) rarely
//      survives a third camera.
//   2. The remaining blobs are matched pairwise, camera pairs in index order,
//      by a global minimum-cost assignment (Kuhn-Munkres): the most pairs
//      within the gate, then the least total epipolar distance. Greedy
//      nearest-line matching would take a blob that a later marker needs.
// Both stages stop at the expected number of markers of that colour (how
// many configured markers share it), so distractor blobs of the same colour
// are left out once the markers are found. Blobs seen by one camera only are
// never matched.
//
// Ambiguity. Two markers on one epipolar plane have the same epipolar
// distance for both pairings, and two cameras cannot tell them apart. Such a
// match (an alternative assignment within ambiguity_margin_px of the chosen
// one) is flagged `ambiguous`; the choice is still deterministic: blobs are
// ordered by pixel position before matching, so the same blobs give the same
// answer in any input order. The tracker may resolve it over time; a third
// camera usually resolves it here.
//
// Input pixels are undistorted (CameraModel::UndistortPixel), pixel centres
// at integer coordinates.
//
// Example:
//   CVBAR_ASSIGN_OR_RETURN(CorrespondenceMatcher matcher,
//                          CorrespondenceMatcher::Create(rig, {1, 1, 2}, {}));
//   for (const MatchedMarker& m : matcher.Match(blobs)) { ... m.views ... }
#pragma once

#include <Eigen/Core>
#include <utility>
#include <vector>

#include "server/base/status.h"
#include "server/vision/camera.h"

namespace cvbar {

// One blob from the image front end.
struct BlobObservation {
  int camera = 0;  // rig camera index
  int marker = 0;  // colour class (index into the configured marker colours)
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // undistorted centroid, pixels
  double area = 0.0;                                // pixels^2 (informative only)
};

struct CorrespondenceOptions {
  // Gate on the symmetric epipolar distance of a pair. Pixels, > 0.
  double max_epipolar_px = 3.0;
  // Gate on the distance of a blob to a track's reprojection when a third or
  // further camera joins it. Pixels, > 0.
  double max_reprojection_px = 3.0;
  // An alternative assignment costing at most this much more flags the
  // match ambiguous. Pixels, >= 0.
  double ambiguity_margin_px = 0.5;
  // Names the first wrong field, e.g. "correspondence.max_epipolar_px: must be > 0".
  Status Check() const;
};

struct MatchedMarker {
  int marker = 0;  // colour class
  // (camera, undistorted pixel), cameras ascending; at least 2 entries.
  std::vector<std::pair<int, Eigen::Vector2d>> views;
  // Index into Match()'s input of each view's blob, parallel to views.
  std::vector<int> observations;
  // 2 views: symmetric epipolar distance; 3 or more: RMS reprojection error
  // of the linear triangulation over the views. Pixels.
  double cost_px = 0.0;
  // Another assignment was within ambiguity_margin_px (see above).
  bool ambiguous = false;
};

// Symmetric epipolar distance in pixels; F_ab maps pixels of a to lines in b
// (FundamentalMatrix(a, b)).
double SymmetricEpipolarDistance(const Eigen::Matrix3d& F_ab, const Eigen::Vector2d& x_a,
                                 const Eigen::Vector2d& x_b);

class CorrespondenceMatcher {
 public:
  static constexpr int kMaxCameras = 16;

  // expected_per_marker[c] is the number of physical markers of colour class
  // c; 0, or a class beyond the vector, means no limit. Fails on bad options,
  // fewer than 2 or more than kMaxCameras cameras, or a negative count
  // ("correspondence.expected_per_marker[2]: must be >= 0").
  static Result<CorrespondenceMatcher> Create(const Rig& rig, std::vector<int> expected_per_marker,
                                              const CorrespondenceOptions& options = {});

  // Matches one synchronised frame set's blobs. Output ordered by colour
  // class, then by stage (multi-view tracks first). Blobs with a negative
  // marker or a non-finite pixel are ignored; a camera index outside the rig
  // is a bug (CVBAR_CHECK).
  // Thread-safe (const, no shared scratch).
  std::vector<MatchedMarker> Match(const std::vector<BlobObservation>& blobs) const;

  int num_cameras() const { return static_cast<int>(P_.size()); }
  const CorrespondenceOptions& options() const { return options_; }

 private:
  CorrespondenceMatcher() = default;
  struct ColourRun;
  void MatchColour(const std::vector<BlobObservation>& blobs, const ColourRun& run,
                   std::vector<char>* used, std::vector<Eigen::Vector3d>* rays,
                   std::vector<MatchedMarker>* out) const;
  const Eigen::Matrix3d& F(int a, int b) const { return F_[a * P_.size() + b]; }

  CorrespondenceOptions options_;
  std::vector<int> expected_;
  std::vector<Matrix34d> P_;
  std::vector<Eigen::Matrix3d> ray_from_pixel_;  // (K R)^-1: pixel to world ray direction
  std::vector<Eigen::Vector3d> centre_;          // camera centres in the world
  std::vector<Eigen::Matrix3d> F_;               // F_[a * n + b], a < b: pixels of a to lines in b
};

}  // namespace cvbar
