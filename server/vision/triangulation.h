// Triangulation of one marker from its undistorted centroids in several
// calibrated cameras.
//
// Concept. Each view i gives an ideal projection matrix P_i = K_i [R_i | t_i]
// (CameraModel::ProjectionMatrix) and an undistorted pixel x_i
// (CameraModel::UndistortPixel; pixel centres at integer coordinates). The
// point X in the world frame (metres) is estimated in two steps:
//   1. TriangulateDlt: the linear (DLT) solution, the right singular vector
//      for the smallest singular value of the stacked equations
//      x_i * P_i.row(2) - P_i.row(0..1). Every row is scaled to unit norm
//      first, which conditions the system (pixel rows are ~f larger than
//      metre rows) and weights the views about equally. (The vector is found
//      by inverse iteration on the 4x4 normal matrix: the SVD's answer to
//      round-off, ten times faster than a general SVD routine.)
//   2. Triangulate: Levenberg-Marquardt on the summed squared reprojection
//      error, three unknowns, analytic Jacobian, started from the DLT point.
//      A hand-written 3-parameter solver is used instead of ceres::Problem:
//      it needs no allocation and converges in 2-3 iterations, well inside
//      the ~5 us a marker may take per frame.
// With >= 3 views, views whose reprojection error exceeds
// max_reprojection_px are rejected: if the all-view fit has such a view, every
// pair of views is triangulated, the pair that explains the most views within
// the threshold wins, and the point is refined on those inliers only. With 2
// views nothing can be rejected; the point fails instead when its error is
// above the threshold. A point behind (or closer than min_depth_m to) any
// camera it uses is not a point: that view is treated as an outlier, and with
// 2 views the triangulation fails.
//
// Example:
//   std::vector<Matrix34d> P = {rig.cameras[0].ProjectionMatrix(),
//                               rig.cameras[1].ProjectionMatrix()};
//   std::vector<Eigen::Vector2d> px = {left_px, right_px};
//   Triangulation t = Triangulate(P, px);
//   if (t.ok) Use(t.point_in_world);  // else TriangulationFailureName(t.failure)
#pragma once

#include <Eigen/Core>
#include <vector>

#include "server/base/status.h"
#include "server/vision/camera.h"

namespace cvbar {

struct TriangulationOptions {
  // A view whose reprojection error is above this is an outlier (>= 3
  // views); with 2 views a point above it fails. Pixels, > 0.
  double max_reprojection_px = 2.0;
  // Points must lie at least this far in front of each camera used. Metres, >= 0.
  double min_depth_m = 0.01;
  // Levenberg-Marquardt iterations after DLT; 0 returns the DLT point. >= 0.
  int max_iterations = 10;
  // Names the first wrong field, e.g. "triangulation.max_reprojection_px: must be > 0".
  Status Check() const;
};

enum class TriangulationFailure {
  kNone = 0,
  kTooFewViews,       // fewer than 2 views given, or fewer than 2 consistent
  kDegenerate,        // rays parallel (no baseline) or the solution at infinity
  kBehindCamera,      // 2 views and the point is behind one of them
  kReprojectionError  // 2 views and the error is above max_reprojection_px
};
// "too few views", "behind camera", ... (static strings).
const char* TriangulationFailureName(TriangulationFailure failure);

struct Triangulation {
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();  // metres
  // RMS over the views used of the pixel distance between x_i and the
  // projection of the point.
  double rms_reprojection_px = 0.0;
  // One entry per input view (outliers included), pixels; +inf where the
  // point is behind that camera.
  std::vector<double> per_view_error_px;
  // One entry per input view: true where the view was used for the point.
  std::vector<bool> view_used;
  int views_used = 0;
  bool ok = false;
  TriangulationFailure failure = TriangulationFailure::kNone;
};

// Linear triangulation (normalised DLT, SVD) from all views. P.size() ==
// px.size(), 2 to 64 views; anything else is a bug (CVBAR_CHECK). The result is meaningless
// (but finite where possible) for degenerate input; Triangulate reports it.
Eigen::Vector3d TriangulateDlt(const std::vector<Matrix34d>& P,
                               const std::vector<Eigen::Vector2d>& px);

// DLT + LM refinement + outlier rejection as described above. Never throws;
// P.size() != px.size() or more than 64 views is a bug (CVBAR_CHECK); fewer
// than 2 views returns ok = false, kTooFewViews. On failure point_in_world
// holds the best point found (if any) for diagnostics.
Triangulation Triangulate(const std::vector<Matrix34d>& P, const std::vector<Eigen::Vector2d>& px,
                          const TriangulationOptions& options = {});

}  // namespace cvbar
