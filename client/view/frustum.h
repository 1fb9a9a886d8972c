// Off-axis (asymmetric) perspective frustum for a tracked eye and a canvas.
//
// The canvas is a planar rectangle given by three corners in the world frame
// (= canvas frame: origin at the canvas centre, x right, y up, z towards the
// viewer, metres). The eye looks through the canvas as through a window, so
// the frustum's side planes pass through the canvas edges: Kooima's
// generalised perspective projection. For a fronto-parallel canvas centred on
// the origin and eyes at (+-c/2, 0, d) it reduces to the seed paper's
// "parallel axis asymmetric frustum perspective projection" (PAAFPP), whose
// projection equations (1)-(4) are PaafppProjectLeft/Right below; the tests
// check that the matrices reproduce them.
//
// Conventions (Vulkan): eye space is right-handed, looking down -z, y up in
// the canvas's up direction; clip_from_eye maps to NDC with x right, y DOWN
// (NDC y = -1 is the canvas's top edge) and depth in [0, 1] (near -> 0).
// Pixel (0,0) is the top-left pixel; its centre is at NDC
// (-1 + 1/W, -1 + 1/H).
//
//   CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
//   Result<Frustum> f = OffAxisFrustum(canvas, {0.032, 0, 0.6}, 0.01, 100);
//   Eigen::Vector2d p = ProjectToCanvas(*f, canvas, point_in_world);  // metres
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <utility>

#include "server/base/status.h"

namespace cvbar {

// A planar rectangular canvas by three of its corners, world frame, metres.
struct CanvasGeometry {
  Eigen::Vector3d lower_left = {-0.2, -0.15, 0.0};
  Eigen::Vector3d lower_right = {0.2, -0.15, 0.0};
  Eigen::Vector3d upper_left = {-0.2, 0.15, 0.0};

  // Fronto-parallel canvas in the z = 0 plane centred on the origin.
  static CanvasGeometry Centered(double width_m, double height_m);
  double width() const { return (lower_right - lower_left).norm(); }
  double height() const { return (upper_left - lower_left).norm(); }
  Eigen::Vector3d right_axis() const { return (lower_right - lower_left).normalized(); }
  Eigen::Vector3d up_axis() const { return (upper_left - lower_left).normalized(); }
  // Unit normal pointing towards the viewer side (right x up).
  Eigen::Vector3d normal() const { return right_axis().cross(up_axis()).normalized(); }
  Eigen::Vector3d center() const { return 0.5 * (lower_right + upper_left); }
  // Width and height > 0, edges orthogonal within 1e-6 rad (names the field).
  Status Check() const;
};

struct Frustum {
  Eigen::Matrix4d eye_from_world = Eigen::Matrix4d::Identity();  // view matrix
  Eigen::Matrix4d clip_from_eye = Eigen::Matrix4d::Identity();   // projection (Vulkan)
  // glFrustum-style extents on the near plane, eye space, metres.
  double left = 0, right = 0, bottom = 0, top = 0, near = 0, far = 0;
  Eigen::Vector3d eye_in_world = Eigen::Vector3d::Zero();
  // Distance of the eye from the canvas plane (> 0: on the viewer side).
  double eye_distance = 0;

  Eigen::Matrix4d clip_from_world() const { return clip_from_eye * eye_from_world; }
};

// Kooima's generalised perspective projection. kInvalidArgument when the eye
// is not strictly in front of the canvas plane (distance <= 1e-4 m) or when
// near/far are not 0 < near < far.
Result<Frustum> OffAxisFrustum(const CanvasGeometry& canvas, const Eigen::Vector3d& eye_in_world,
                               double near_m, double far_m);

// Normalised device coordinates (x right, y down, depth 0..1) of a world
// point; w <= 0 (point at or behind the eye plane) gives NaNs.
Eigen::Vector3d ProjectToNdc(const Frustum& frustum, const Eigen::Vector3d& point_in_world);

// Where the ray from the eye through the point meets the canvas, in canvas
// metres (x right, y up, origin at the canvas centre), computed through the
// frustum's matrices.
Eigen::Vector2d ProjectToCanvas(const Frustum& frustum, const CanvasGeometry& canvas,
                                const Eigen::Vector3d& point_in_world);

// Pixel coordinates (continuous; pixel centres at +0.5) of NDC x,y in a
// width x height image.
Eigen::Vector2d NdcToPixel(const Eigen::Vector3d& ndc, int width, int height);

// The world point on the canvas at the centre of pixel (px, py) of a
// width x height image covering the whole canvas (row 0 at the top edge).
Eigen::Vector3d PixelToCanvasPoint(const CanvasGeometry& canvas, double px, double py, int width,
                                   int height);

// The seed's PAAFPP equations for a canvas in z = 0, eyes at (-c/2, 0, d)
// (left) and (+c/2, 0, d) (right); returns (X, Y) on the canvas, metres.
//   left:  X = (x + c/2) d / (d - z) - c/2,  Y = y d / (d - z)   (1), (2)
//   right: X = (x - c/2) d / (d - z) + c/2,  Y = y d / (d - z)   (3), (4)
Eigen::Vector2d PaafppProjectLeft(const Eigen::Vector3d& point, double d, double c);
Eigen::Vector2d PaafppProjectRight(const Eigen::Vector3d& point, double d, double c);

// Eye positions for a head pose: head +- ipd/2 along the head's x axis
// (world_from_head * unit x). Pass the identity for a 3-dof head.
// Returns {left, right}.
std::pair<Eigen::Vector3d, Eigen::Vector3d> EyePositions(const Eigen::Vector3d& head_in_world,
                                                         const Eigen::Quaterniond& world_from_head,
                                                         double ipd_m);

}  // namespace cvbar
