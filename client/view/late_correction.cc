// Late pose correction (late_correction.h): the canvas frame, projection
// onto the canvas from an eye, and the depth plane's similarity.
#include "client/view/late_correction.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace cvbar {

CanvasSimilarity CanvasSimilarity::Inverse() const {
  CanvasSimilarity inv;
  inv.scale = 1.0 / scale;
  inv.offset = -offset / scale;
  return inv;
}

CanvasSimilarity CanvasSimilarity::InShiftedFrame(const Eigen::Vector2d& shift) const {
  CanvasSimilarity m = *this;
  m.offset = offset + (1.0 - scale) * shift;
  return m;
}

bool CanvasSimilarity::IsIdentity(double tolerance) const {
  return std::abs(scale - 1.0) <= tolerance && offset.cwiseAbs().maxCoeff() <= tolerance;
}

Eigen::Vector3d PointInCanvas(const CanvasGeometry& canvas, const Eigen::Vector3d& point_in_world) {
  const Eigen::Vector3d v = point_in_world - canvas.center();
  return {v.dot(canvas.right_axis()), v.dot(canvas.up_axis()), v.dot(canvas.normal())};
}

Eigen::Vector2d ProjectToCanvas(const CanvasGeometry& canvas, const Eigen::Vector3d& eye_in_world,
                                const Eigen::Vector3d& point_in_world) {
  const Eigen::Vector3d e = PointInCanvas(canvas, eye_in_world);
  const Eigen::Vector3d p = PointInCanvas(canvas, point_in_world);
  if (e.z() == p.z()) return Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  // e + t (p - e) has z = 0 at t = e_z / (e_z - p_z).
  const double t = e.z() / (e.z() - p.z());
  return e.head<2>() + t * (p.head<2>() - e.head<2>());
}

CanvasSimilarity LateCorrection(const CanvasGeometry& canvas,
                                const Eigen::Vector3d& eye_rendered_in_world,
                                const Eigen::Vector3d& eye_now_in_world, double depth_m) {
  if (!eye_rendered_in_world.allFinite() || !eye_now_in_world.allFinite() ||
      !std::isfinite(depth_m) || !canvas.Check().ok()) {
    return {};
  }
  const Eigen::Vector3d e0 = PointInCanvas(canvas, eye_rendered_in_world);
  const Eigen::Vector3d e1 = PointInCanvas(canvas, eye_now_in_world);
  const double h0 = e0.z(), h1 = e1.z(), d = depth_m;
  const double min_h = std::max(0.0, d) + kLateCorrectionMinDistanceM;
  if (!(h0 > min_h && h1 > min_h)) return {};
  // P = e1 + (h1 - d) / h1 (c1 - e1) lies at depth d on the ray E1 -> c1:
  //   P_xy = (d / h1) a1 + ((h1 - d) / h1) c1.
  // Seen from E0, P meets the canvas at
  //   c0 = a0 + h0 / (h0 - d) (P_xy - a0) = h0 / (h0 - d) P_xy - d / (h0 - d) a0.
  CanvasSimilarity m;
  m.scale = h0 * (h1 - d) / (h1 * (h0 - d));
  m.offset = d / (h0 - d) * (h0 / h1 * e1.head<2>() - e0.head<2>());
  if (!std::isfinite(m.scale) || !m.offset.allFinite()) return {};
  return m;
}

}  // namespace cvbar
