// Rigid bodies: the 6-DoF pose of a target carrying three or more markers.
//
// Concept. A body is defined by its markers' colour classes and positions in
// the body frame (metres). Given this frame's triangulated marker candidates
// (colour class + point in the world frame), Fit finds which candidate is
// which body marker and the pose world_from_body that maps the body
// positions onto them in the least-squares sense (Kabsch / Umeyama without
// scale: rotation from the SVD of the cross-covariance, det forced to +1).
//
// Identity. A candidate can be body marker m only if it has m's colour.
// When colours repeat (on the body, or because several candidates of one
// colour were seen), every assignment is tried, pruned by the distance
// signature: for each pair of assigned markers the measured distance must
// match the body's within distance_tolerance_m. A body marker may be missing
// (occluded) up to max_missing times as long as >= 3 remain. Among the
// consistent assignments the one using most markers wins, then the lowest
// RMS. If another assignment of as many markers also fits within max_rms_m
// but gives a different pose (a symmetric body), the fit is flagged
// ambiguous.
//
// Failure. Fewer than 3 consistent markers: NOT_FOUND; the markers used are
// (nearly) collinear, so the rotation about their line is undetermined:
// FAILED_PRECONDITION; the best fit's RMS above max_rms_m: OUT_OF_RANGE.
// A model whose markers are collinear fails at Create.
//
// Example:
//   RigidBodyModel wand{"wand", {{0, {0, 0, 0}}, {1, {0.08, 0, 0}}, {2, {0, 0.05, 0}}}};
//   CVBAR_ASSIGN_OR_RETURN(RigidBodyFitter fitter, RigidBodyFitter::Create(wand));
//   Result<RigidBodyFit> fit = fitter.Fit(candidates);
//   if (fit.ok()) Publish(fit->world_from_body);
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "server/base/rigid3.h"
#include "server/base/status.h"

namespace cvbar {

struct RigidBodyModel {
  struct Marker {
    int colour = 0;                                              // colour class, >= 0
    Eigen::Vector3d position_in_body = Eigen::Vector3d::Zero();  // metres
  };
  std::string name;
  std::vector<Marker> markers;  // >= 3, not collinear
};

// A triangulated marker of this frame.
struct MarkerCandidate {
  int marker = 0;  // colour class
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
};

struct RigidBodyOptions {
  // Fits with a larger RMS of (world_from_body * body - measured) fail. Metres, > 0.
  double max_rms_m = 0.004;
  // Tolerance of the inter-marker distance check. Metres, > 0.
  double distance_tolerance_m = 0.008;
  // Body markers that may be missing (never below 3 used). >= 0.
  int max_missing = 1;
  // The markers used must lie at least this far (RMS) from their common
  // line, or the fit is degenerate. Metres, > 0.
  double min_off_axis_m = 0.005;
  // Names the first wrong field, e.g. "rigid_body.max_rms_m: must be > 0".
  Status Check() const;
};

struct RigidBodyFit {
  Rigid3d world_from_body;
  double rms_m = 0.0;    // RMS residual over the markers used, metres
  int markers_used = 0;  // >= 3
  // For each body marker, the index of the candidate used, or -1 (missing).
  std::vector<int> candidate_of_marker;
  bool ambiguous = false;  // another assignment fits as well with another pose
};

// Least-squares rigid transform (no scale) with world ~ T * body for
// corresponding points. Sizes equal and >= 3 (CVBAR_CHECK). Collinear input
// gives an arbitrary rotation about the line; callers check first.
Rigid3d KabschFit(const std::vector<Eigen::Vector3d>& body,
                  const std::vector<Eigen::Vector3d>& world);

class RigidBodyFitter {
 public:
  static constexpr int kMaxMarkers = 32;

  // Fails on bad options or a bad model: fewer than 3 markers, a negative
  // colour, two markers closer than distance_tolerance_m, collinear markers
  // ("rigid body 'wand': markers are collinear ..."), or more than 32 markers.
  static Result<RigidBodyFitter> Create(RigidBodyModel model, const RigidBodyOptions& options = {});

  // Pose from this frame's candidates (any colours; others are ignored).
  // Errors as described above, naming the body. Thread-safe (const).
  Result<RigidBodyFit> Fit(const std::vector<MarkerCandidate>& candidates) const;

  const RigidBodyModel& model() const { return model_; }
  const RigidBodyOptions& options() const { return options_; }

 private:
  RigidBodyFitter() = default;
  // True when the body markers in mask are (nearly) collinear.
  bool Degenerate(uint32_t mask) const;

  RigidBodyModel model_;
  RigidBodyOptions options_;
  std::vector<double> distance_;  // distance_[a * n + b] between body markers, metres
  std::vector<char> spread_ok_;   // per marker subset (bit mask), when n <= 12
};

// RMS distance of points from their best-fit line (0 for collinear points), metres.
double OffAxisSpread(const std::vector<Eigen::Vector3d>& points);

}  // namespace cvbar
