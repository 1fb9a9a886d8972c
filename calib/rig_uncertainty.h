// What accuracy a calibrated rig can give, from the bundle adjustment's
// covariance (bundle_adjustment.h), before it tracks anything.
//
// Triangulation uncertainty: a point X in the rig frame is seen by every
// camera that has it in its image; its pixels are held at their projections
// and the cameras are perturbed within their covariance Sigma. Linearised,
// the re-triangulated point moves by dX = A dtheta with
//   A = -(Jx^T Jx)^-1 Jx^T Jtheta
// (Jx, Jtheta: the projections' derivatives by the point and by the camera
// parameters), so Cov(X) = A Sigma A^T. This is the calibration's share of
// the tracking error; the detector's pixel noise adds on top.
//
// Projection uncertainty (per camera), as mrcal defines it: a point at
// distance d along a pixel's ray is fixed relative to the observed boards
// (its coordinates in every board frame), so a perturbed solution that
// moves a camera and the boards together does not count as error. Its
// projection, averaged over the boards, has covariance Jbar Sigma Jbar^T
// (Jbar: the mean derivative by the camera's intrinsics and pose and the
// boards' poses); the map holds its worst-direction 1-sigma in pixels.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "calib/bundle_adjustment.h"
#include "server/base/status.h"

namespace cvbar {

struct PointUncertainty {
  Eigen::Vector3d point_in_rig = Eigen::Vector3d::Zero();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // m^2
  int cameras = 0;                                       // that see the point
  // sqrt(trace): the RMS length of the error vector, mm.
  double RadiusMm() const;
  // 1-sigma along the worst direction, mm.
  double WorstAxisMm() const;
};

// kFailedPrecondition when fewer than 2 cameras see the point or the result
// has no covariance.
Result<PointUncertainty> TriangulationUncertainty(const BaResult& ba,
                                                  const Eigen::Vector3d& point_in_rig);

// The point distance_m along the cameras' mean optical axis from their
// centroid, in the rig frame: where a rig looking at its working volume
// measures.
Eigen::Vector3d WorkingPoint(const std::vector<BaCamera>& cameras, double distance_m);

// CV_32F, one cell per step_px x step_px block of camera's image (its centre
// pixel): worst-direction 1-sigma projection uncertainty, px, of a point
// distance_m along that pixel's ray.
cv::Mat ProjectionUncertaintyMap(const BaResult& ba, int camera, double distance_m, int step_px);

// Least-squares triangulation (reprojection error over distorted pixels,
// started from the linear solution) of one point seen by cameras[cams[i]]
// at pixels[i]; rig frame. kFailedPrecondition for fewer than 2 views.
Result<Eigen::Vector3d> TriangulatePixels(const std::vector<BaCamera>& cameras,
                                          const std::vector<int>& cams,
                                          const std::vector<Eigen::Vector2d>& pixels);

}  // namespace cvbar
