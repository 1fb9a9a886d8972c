#include "client/view/viewport.h"

#include <string>

namespace cvbar {

const char* EyeName(Eye eye) {
  switch (eye) {
    case Eye::kLeft:
      return "left";
    case Eye::kRight:
      return "right";
    case Eye::kCenter:
      return "center";
  }
  return "?";
}

Status StereoRigOptions::Check() const {
  CVBAR_RETURN_IF_ERROR(canvas.Check());
  if (width_px < 1 || width_px > 16384)
    return InvalidArgument("rig.width_px: must be in [1, 16384]");
  if (height_px < 1 || height_px > 16384) {
    return InvalidArgument("rig.height_px: must be in [1, 16384]");
  }
  if (!(ipd_m >= 0 && ipd_m <= 0.5)) return InvalidArgument("rig.ipd_m: must be in [0, 0.5] m");
  if (!(near_m > 0 && far_m > near_m))
    return InvalidArgument("rig.near_m/far_m: need 0 < near < far");
  return OkStatus();
}

Status UpdateStereoFrame(const StereoRigOptions& rig, const Eigen::Vector3d& head_in_world,
                         const Eigen::Quaterniond& world_from_head, StereoFrame* frame) {
  auto [left, right] = EyePositions(head_in_world, world_from_head, rig.ipd_m);
  return UpdateStereoFrameForEyes(rig, left, right, head_in_world, frame);
}

Status UpdateStereoFrameForEyes(const StereoRigOptions& rig, const Eigen::Vector3d& left_eye,
                                const Eigen::Vector3d& right_eye,
                                const Eigen::Vector3d& head_in_world, StereoFrame* frame) {
  Result<Frustum> fl = OffAxisFrustum(rig.canvas, left_eye, rig.near_m, rig.far_m);
  if (!fl.ok()) return fl.status();
  Result<Frustum> fr = OffAxisFrustum(rig.canvas, right_eye, rig.near_m, rig.far_m);
  if (!fr.ok()) return fr.status();
  frame->head_in_world = head_in_world;
  frame->viewports.resize(2);
  for (int v = 0; v < 2; ++v) {
    Viewport& vp = frame->viewports[v];
    vp.projector = 0;
    vp.eye = v == 0 ? Eye::kLeft : Eye::kRight;
    vp.width_px = rig.width_px;
    vp.height_px = rig.height_px;
    vp.canvas = rig.canvas;
    vp.frustum = v == 0 ? *fl : *fr;
  }
  return OkStatus();
}

}  // namespace cvbar
