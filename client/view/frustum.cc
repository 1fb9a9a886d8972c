#include "client/view/frustum.h"

#include <cmath>
#include <limits>
#include <string>

namespace cvbar {

CanvasGeometry CanvasGeometry::Centered(double width_m, double height_m) {
  CanvasGeometry c;
  c.lower_left = {-width_m / 2, -height_m / 2, 0};
  c.lower_right = {width_m / 2, -height_m / 2, 0};
  c.upper_left = {-width_m / 2, height_m / 2, 0};
  return c;
}

Status CanvasGeometry::Check() const {
  if (!(width() > 0)) return InvalidArgument("canvas.lower_right: must differ from lower_left");
  if (!(height() > 0)) return InvalidArgument("canvas.upper_left: must differ from lower_left");
  if (std::abs(right_axis().dot(up_axis())) > 1e-6) {
    return InvalidArgument("canvas.upper_left: canvas edges must be orthogonal");
  }
  return OkStatus();
}

Result<Frustum> OffAxisFrustum(const CanvasGeometry& canvas, const Eigen::Vector3d& eye,
                               double near_m, double far_m) {
  if (!(near_m > 0 && far_m > near_m)) {
    return InvalidArgument("frustum: need 0 < near < far, got near " + std::to_string(near_m) +
                           " far " + std::to_string(far_m));
  }
  const Eigen::Vector3d vr = canvas.right_axis();
  const Eigen::Vector3d vu = canvas.up_axis();
  const Eigen::Vector3d vn = canvas.normal();
  const Eigen::Vector3d pa = canvas.lower_left;
  const Eigen::Vector3d pb = canvas.lower_right;
  const Eigen::Vector3d pc = canvas.upper_left;
  const Eigen::Vector3d va = pa - eye, vb = pb - eye, vc = pc - eye;
  const double d = -va.dot(vn);  // eye distance to the canvas plane
  if (!(d > 1e-4)) {
    return InvalidArgument("frustum: eye (" + std::to_string(eye.x()) + ", " +
                           std::to_string(eye.y()) + ", " + std::to_string(eye.z()) +
                           ") is not in front of the canvas (distance " + std::to_string(d) +
                           " m)");
  }
  Frustum f;
  f.near = near_m;
  f.far = far_m;
  f.eye_in_world = eye;
  f.eye_distance = d;
  const double s = near_m / d;
  f.left = vr.dot(va) * s;
  f.right = vr.dot(vb) * s;
  f.bottom = vu.dot(va) * s;
  f.top = vu.dot(vc) * s;

  // View: rotate the world into the canvas basis, then move the eye to the origin.
  Eigen::Matrix4d rot = Eigen::Matrix4d::Identity();
  rot.block<1, 3>(0, 0) = vr.transpose();
  rot.block<1, 3>(1, 0) = vu.transpose();
  rot.block<1, 3>(2, 0) = vn.transpose();
  Eigen::Matrix4d trans = Eigen::Matrix4d::Identity();
  trans.block<3, 1>(0, 3) = -eye;
  f.eye_from_world = rot * trans;

  // glFrustum with y flipped (Vulkan NDC y down) and depth mapped to [0, 1].
  const double l = f.left, r = f.right, b = f.bottom, t = f.top, n = near_m, fa = far_m;
  Eigen::Matrix4d p = Eigen::Matrix4d::Zero();
  p(0, 0) = 2 * n / (r - l);
  p(0, 2) = (r + l) / (r - l);
  p(1, 1) = -2 * n / (t - b);
  p(1, 2) = -(t + b) / (t - b);
  p(2, 2) = fa / (n - fa);
  p(2, 3) = n * fa / (n - fa);
  p(3, 2) = -1;
  f.clip_from_eye = p;
  return f;
}

Eigen::Vector3d ProjectToNdc(const Frustum& frustum, const Eigen::Vector3d& point_in_world) {
  Eigen::Vector4d clip = frustum.clip_from_world() * point_in_world.homogeneous();
  if (!(clip.w() > 0)) return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  return clip.head<3>() / clip.w();
}

Eigen::Vector2d ProjectToCanvas(const Frustum& frustum, const CanvasGeometry& canvas,
                                const Eigen::Vector3d& point_in_world) {
  const Eigen::Vector3d ndc = ProjectToNdc(frustum, point_in_world);
  // NDC x in [-1, 1] spans the canvas width left to right; NDC y in [-1, 1]
  // spans it top to bottom.
  return {0.5 * ndc.x() * canvas.width(), -0.5 * ndc.y() * canvas.height()};
}

Eigen::Vector2d NdcToPixel(const Eigen::Vector3d& ndc, int width, int height) {
  return {(ndc.x() + 1.0) * 0.5 * width, (ndc.y() + 1.0) * 0.5 * height};
}

Eigen::Vector3d PixelToCanvasPoint(const CanvasGeometry& canvas, double px, double py, int width,
                                   int height) {
  const Eigen::Vector3d upper_right = canvas.upper_left + (canvas.lower_right - canvas.lower_left);
  const Eigen::Vector3d dx = (upper_right - canvas.upper_left) / width;
  const Eigen::Vector3d dy = (canvas.lower_left - canvas.upper_left) / height;
  return canvas.upper_left + (px + 0.5) * dx + (py + 0.5) * dy;
}

Eigen::Vector2d PaafppProjectLeft(const Eigen::Vector3d& p, double d, double c) {
  return {(p.x() + c / 2) * d / (d - p.z()) - c / 2, p.y() * d / (d - p.z())};
}

Eigen::Vector2d PaafppProjectRight(const Eigen::Vector3d& p, double d, double c) {
  return {(p.x() - c / 2) * d / (d - p.z()) + c / 2, p.y() * d / (d - p.z())};
}

std::pair<Eigen::Vector3d, Eigen::Vector3d> EyePositions(const Eigen::Vector3d& head_in_world,
                                                         const Eigen::Quaterniond& world_from_head,
                                                         double ipd_m) {
  const Eigen::Vector3d half = world_from_head * Eigen::Vector3d(ipd_m / 2, 0, 0);
  return {head_in_world - half, head_in_world + half};
}

}  // namespace cvbar
