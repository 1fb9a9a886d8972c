// The synthetic rig: a simulated camera rig with ground truth. Exact cameras
// looking at a scene of moving props that carry coloured ball markers, an
// image of every camera at any instant, and the ground truth every accuracy
// test of the tracker compares against.
//
// The parts, one concept each:
//   server/sim/scene.h       props, markers, bodies, cards, illumination, trajectories
//   server/sim/scenarios.h   the named scenes ("default", "occlusion", ...)
//   server/sim/room.h        the procedural room behind everything
//   server/sim/ray_caster.h  one camera's rendering passes, blur and noise
// This header includes scene.h and scenarios.h: one include gives the rig.
//
// Geometry (defaults, SyntheticRigOptions):
//   world = canvas frame (origin canvas centre, x right, y up, z towards the
//   viewer). N cameras (default 2) of 640x480 px, focal 600 px, principal
//   point at the image centre ((w-1)/2, (h-1)/2), no distortion, spread along
//   x over the baseline (0.30 m) at the canvas' top edge: centres
//   (-0.15, 0.25, 0.05) and (0.15, 0.25, 0.05), all looking at (0, 0, 1.5),
//   where the viewer's head is. rig() is the exact calibration. Integer pixel
//   coordinates are pixel centres (CameraModel::Project, LookAtCamera).
//
// Ground truth of a marker is the centre of its sphere (MarkerTruth::
// centre_in_world). Its image is the projection of a sphere, an ellipse
// whose centre lies slightly outward of the projected sphere centre:
// |offset| ~ f * tan(theta) * (R/D)^2 / cos^2(theta) px for a sphere of
// radius R at distance D seen theta off the optical axis: 0 at the image
// centre, ~0.06 px in the corners for a 1.5 cm ball at 1.5 m (0.13 px at
// 1 m). SphereOutlineCentre() gives the exact outline centre so tests can
// tell renderer bias from tracker error (shading adds its own, see
// ray_caster.h). Poses are Rigid3d (server/base/rigid3.h), named by frames.
//
// Determinism: the bytes of an image depend only on (options, scene, t,
// frame index). Everything is const and thread-safe after construction.
//
// Cost: ~5 ms per pair of 640x480 views of the default scene on one core of
// the 2-core build machine (~4 ms of it the head, torso and markers; see
// tests/sources/sources_bench.cc); construction ~0.1 s the first time a
// camera geometry is seen (the room is cached process-wide).
//
//   SyntheticRigOptions opt;                       // the default rig
//   SyntheticRig rig(opt, DefaultScene());
//   std::vector<cv::Mat> views = rig.Render(/*t_s=*/0.5, /*frame_index=*/30);
//   GroundTruth truth = rig.Truth(0.5);
//   const MarkerTruth* red = truth.FindMarker("head.red");
//   // red->views[0].pixel is where camera 0 sees the red ball's centre.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/rigid3.h"
#include "server/base/status.h"
#include "server/sim/ray_caster.h"
#include "server/sim/scenarios.h"
#include "server/sim/scene.h"
#include "server/vision/camera.h"

namespace cvbar {

// The rig's geometry and how it renders (the rendering fields are
// RayCastOptions, the background ones RoomOptions).
struct SyntheticRigOptions {
  int camera_count = 2;
  int width = 640;
  int height = 480;
  double focal_px = 600.0;
  double baseline_m = 0.30;  // first to last camera centre, along world x
  Eigen::Vector3d rig_centre_in_world{0.0, 0.25, 0.05};
  Eigen::Vector3d look_at_in_world{0.0, 0.0, 1.5};
  // When non-empty, overrides the placement above (size must equal camera_count).
  std::vector<Eigen::Vector3d> camera_centres_in_world;

  double blur_sigma_px = 0.7;    // optics; 0: none
  double noise_sigma = 2.0;      // grey levels; 0: none
  int marker_supersampling = 4;  // samples per pixel axis for markers, 1..16
  int body_supersampling = 3;    // same for bodies' edge pixels, 1..8
  double ambient = 0.45;         // shading: ambient + (1 - ambient) * max(0, n.l); 1: flat
  Eigen::Vector3d light_towards_in_world{0.0, 0.45, -0.9};  // direction to the light
  bool textured_background = true;                          // false: flat_background_bgr everywhere
  cv::Vec3b flat_background_bgr{0, 0, 0};
  uint64_t background_seed = 2006;  // the room texture
  uint64_t seed = 1;                // sensor noise

  // Names the first bad field: "synthetic.width: must be > 0".
  Status Check() const;
};

// Where one camera sees a marker.
struct MarkerView {
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // projected sphere centre (ideal)
  bool in_front = false;                            // the centre is in front of the camera
  bool in_image = false;                            // ... and projects inside the image
  // ... and the line of sight to the sphere's nearest point is not blocked
  // by a body, another sphere or an occluder card.
  bool visible = false;
};

struct MarkerTruth {
  std::string name;  // the marker's name
  std::string prop;  // the prop carrying it
  Eigen::Vector3d centre_in_world = Eigen::Vector3d::Zero();
  double radius_m = 0.0;
  cv::Vec3b colour_bgr;
  std::vector<MarkerView> views;  // one per camera
};

struct PropTruth {
  std::string name;
  Rigid3d world_from_prop;
};

struct GroundTruth {
  double t_s = 0.0;
  std::vector<MarkerTruth> markers;
  std::vector<PropTruth> props;
  bool has_head = false;
  Rigid3d world_from_head;  // meaningful when has_head
  Eigen::Vector3d left_eye_in_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d right_eye_in_world = Eigen::Vector3d::Zero();

  const MarkerTruth* FindMarker(const std::string& name) const;  // nullptr if absent
  const PropTruth* FindProp(const std::string& name) const;      // nullptr if absent
};

// The cameras of a rig built from options (no rendering state).
Rig MakeSyntheticCameras(const SyntheticRigOptions& options);

// Exact pixel centre of the ellipse a sphere projects to (ideal camera, no
// distortion). Differs from Project(centre) by the perspective bias above.
// Returns false when the camera is inside the sphere or the sphere is not
// entirely in front of the camera.
bool SphereOutlineCentre(const CameraModel& camera, const Eigen::Vector3d& centre_in_world,
                         double radius_m, Eigen::Vector2d* pixel);

class SyntheticRig {
 public:
  // Aborts (CVBAR_CHECK) on invalid options or scene; use Create() for
  // options that come from a user.
  SyntheticRig(SyntheticRigOptions options, SyntheticScene scene);
  // Fails with INVALID_ARGUMENT naming the field.
  static Result<SyntheticRig> Create(SyntheticRigOptions options, SyntheticScene scene);

  const Rig& rig() const { return rig_; }
  const SyntheticRigOptions& options() const { return options_; }
  const SyntheticScene& scene() const { return scene_; }
  int camera_count() const { return static_cast<int>(rig_.cameras.size()); }

  // Ground truth at scene time t_s (marker centres, prop and head poses, eyes,
  // per-camera projections and visibility).
  GroundTruth Truth(double t_s) const;

  // Renders every camera at scene time t_s; frame_index (with options.seed)
  // seeds the sensor noise. Each image is a CV_8UC3 BGR Mat no one else
  // holds (buffers are recycled once all their users have released them).
  std::vector<cv::Mat> Render(double t_s, uint64_t frame_index) const;
  // Renders one camera (0 <= camera < camera_count(), else aborts).
  cv::Mat RenderCamera(int camera, double t_s, uint64_t frame_index) const;
  // The static room as camera `camera` sees it before blur, gains and noise.
  const cv::Mat& Background(int camera) const {
    return cameras_[static_cast<size_t>(camera)].background();
  }

 private:
  cv::Mat RenderWith(int camera, const std::vector<Rigid3d>& world_from_props, double t_s,
                     uint64_t frame_index) const;
  cv::Mat AcquireOutput(int camera) const;

  // Output images recycled once their last user lets go (copies of a rig
  // share the pool; it is thread-safe).
  struct OutputPool {
    std::mutex mu;
    std::vector<std::vector<cv::Mat>> mats;  // per camera
  };

  SyntheticRigOptions options_;
  SyntheticScene scene_;
  Rig rig_;
  std::vector<RayCaster> cameras_;  // per camera, with its room from the process-wide cache
  std::shared_ptr<OutputPool> pool_;
};

}  // namespace cvbar
