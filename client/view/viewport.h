// Viewport and StereoFrame: what one frame renders, per projector and eye.
//
// A Viewport is one image to render: which projector and eye it is for, its
// pixel size, the part of the canvas it covers and the off-axis frustum from
// that eye through that canvas rectangle. A StereoFrame is the list of
// viewports of one frame (today: one projector, left and right eye) plus the
// head pose that produced them. Every viewport's pixel (0,0) is the top-left
// corner of its canvas rectangle; a projector's geometric warp (canvas
// calibration) is a later RenderStage and does not change these viewports.
//
//   StereoRigOptions rig;  // 0.4 x 0.3 m canvas, 640 x 480 per eye, ipd 64 mm
//   StereoFrame frame;
//   Status s = UpdateStereoFrame(rig, {0, 0, 0.6}, Eigen::Quaterniond::Identity(), &frame);
//   frame.viewports[0].frustum.eye_in_world;  // (-0.032, 0, 0.6)
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "client/view/frustum.h"
#include "server/base/status.h"

namespace cvbar {

enum class Eye { kLeft = 0, kRight = 1, kCenter = 2 };
// "left", "right", "center".
const char* EyeName(Eye eye);

struct Viewport {
  int projector = 0;
  Eye eye = Eye::kLeft;
  int width_px = 640;
  int height_px = 480;
  CanvasGeometry canvas;  // the canvas rectangle this viewport shows
  Frustum frustum;        // eye_in_world and the matrices
  const char* name() const { return EyeName(eye); }
};

struct StereoFrame {
  uint64_t index = 0;     // frame counter, names the output files
  int64_t t_pose_ns = 0;  // capture time of the pose used (0: fixed pose)
  Eigen::Vector3d head_in_world = Eigen::Vector3d::Zero();
  std::vector<Viewport> viewports;
};

struct StereoRigOptions {
  CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
  int width_px = 640;   // per eye
  int height_px = 480;  // per eye
  double ipd_m = 0.064;
  double near_m = 0.01;
  double far_m = 100.0;
  // Sizes in [1, 16384], 0 <= ipd <= 0.5 m, 0 < near < far, a valid canvas.
  Status Check() const;
};

// Fills frame->viewports with {left, right} for the head pose (eyes at
// head +- ipd/2 along world_from_head's x axis), reusing the vector's
// storage. kInvalidArgument (frame unchanged) when an eye is not in front of
// the canvas.
Status UpdateStereoFrame(const StereoRigOptions& rig, const Eigen::Vector3d& head_in_world,
                         const Eigen::Quaterniond& world_from_head, StereoFrame* frame);
// The same for eyes given directly (the tracker's eye objects); head_in_world
// is recorded in the frame.
Status UpdateStereoFrameForEyes(const StereoRigOptions& rig, const Eigen::Vector3d& left_eye,
                                const Eigen::Vector3d& right_eye,
                                const Eigen::Vector3d& head_in_world, StereoFrame* frame);

}  // namespace cvbar
