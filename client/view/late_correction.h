// Late pose correction: re-aim an eye image rendered for one eye position at
// a newer one, just before the warp pass, by a 2D similarity on the canvas.
//
// A frame is rendered for eye E0 (the pose predicted when rendering
// started); by the time it is shown the newest pose says the eye will be at
// E1. For the points of one plane parallel to the canvas at depth d (signed
// distance from the canvas plane along its normal, > 0 towards the viewer),
// where a point appears on the canvas seen from E1 (c1) and seen from E0
// (c0) are related by a uniform scale and a translation, exactly:
//
//   h0, h1 = the eyes' distances to the canvas plane, a0, a1 = their feet
//   on it (canvas coordinates);  P = the point at depth d on the ray E1 -> c1
//   c0 = s c1 + o,   s = h0 (h1 - d) / (h1 (h0 - d)),
//                    o = d / (h0 - d) (a1 h0 / h1 - a0)
//
// so a warp that, for the output pixel on canvas point c1, samples the
// rendered image at c0 shows the depth plane as E1 sees it. Points off the
// plane keep a parallax error that grows with their distance to it (and
// with |E1 - E0|); points on the canvas (d = 0) need no correction (s = 1,
// o = 0), so d = 0 is the identity for any eye motion. A planar correction
// without per-pixel depth cannot do better: DVR images have no one depth.
//
// Canvas coordinates are frustum.h's: metres in the canvas plane, x along
// right_axis(), y along up_axis(), origin at canvas.center(). A warp that
// works in other in-plane coordinates u = c + shift (WarpStage's CanvasRect
// frame, whose origin is not the rectangle's centre) uses InShiftedFrame.
//
//   const CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
//   CanvasSimilarity m = LateCorrection(canvas, {0.00, 0, 0.6},   // rendered for
//                                       {0.01, 0, 0.6}, 0.0);     // eye now, d
//   m.IsIdentity();                                                // true: d = 0
//   m = LateCorrection(canvas, {0.00, 0, 0.6}, {0.01, 0, 0.6}, -0.1);
//   Eigen::Vector2d c0 = m.Apply(c1);  // where to sample the rendered image
#pragma once

#include <Eigen/Core>

#include "client/view/frustum.h"

namespace cvbar {

// c -> scale * c + offset, canvas coordinates (metres). Default: identity.
struct CanvasSimilarity {
  double scale = 1.0;
  Eigen::Vector2d offset = Eigen::Vector2d::Zero();

  Eigen::Vector2d Apply(const Eigen::Vector2d& c) const { return scale * c + offset; }
  // The map back (c0 -> c1); scale must be non-zero (LateCorrection's is > 0).
  CanvasSimilarity Inverse() const;
  // The same map in coordinates u = c + shift: u -> scale * u + offset',
  // offset' = offset + (1 - scale) * shift.
  CanvasSimilarity InShiftedFrame(const Eigen::Vector2d& shift) const;
  // |scale - 1| and both |offset| components within tolerance (metres).
  bool IsIdentity(double tolerance = 0.0) const;
};

// An eye closer than this to the canvas plane or to the depth plane is
// degenerate (the frustum's own limit, OffAxisFrustum).
inline constexpr double kLateCorrectionMinDistanceM = 1e-4;

// A world point in the canvas frame: (x, y) in canvas coordinates as above,
// z its signed distance from the canvas plane (> 0 towards the viewer).
Eigen::Vector3d PointInCanvas(const CanvasGeometry& canvas, const Eigen::Vector3d& point_in_world);

// Where the line from the eye through the point meets the canvas plane, in
// canvas coordinates (metres); the same as ProjectToCanvas(frustum, ...) for
// that eye's frustum, without building one. NaNs when the line is parallel
// to the plane (eye and point at the same distance from it).
Eigen::Vector2d ProjectToCanvas(const CanvasGeometry& canvas, const Eigen::Vector3d& eye_in_world,
                                const Eigen::Vector3d& point_in_world);

// The map c1 -> c0 above for an image rendered for eye_rendered_in_world
// (E0) and shown to eye_now_in_world (E1), exact for points at depth_m.
// Returns the identity (shows the image uncorrected) when an input is not
// finite or either eye is not at least kLateCorrectionMinDistanceM in front
// of both the canvas plane and the depth plane (h <= max(0, d) + 1e-4).
CanvasSimilarity LateCorrection(const CanvasGeometry& canvas,
                                const Eigen::Vector3d& eye_rendered_in_world,
                                const Eigen::Vector3d& eye_now_in_world, double depth_m);

}  // namespace cvbar
