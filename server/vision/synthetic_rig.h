// The synthetic stereo rig: exact cameras, a scene of moving props carrying
// coloured ball markers, a renderer that turns both into camera images, and
// the ground truth every accuracy test of the tracker compares against.
//
// Geometry (defaults, SyntheticRigOptions):
//   world = canvas frame (origin canvas centre, x right, y up, z towards the
//   viewer). N cameras (default 2) of 640x480 px, focal 600 px, principal
//   point at the image centre ((w-1)/2, (h-1)/2), no distortion, spread along
//   x over the baseline (0.30 m) at the canvas' top edge: centres
//   (-0.15, 0.25, 0.05) and (0.15, 0.25, 0.05), all looking at (0, 0, 1.5),
//   where the viewer's head is. rig() is the exact calibration.
//
// Pixel convention: integer pixel coordinates are pixel centres; pixel (u, v)
// covers [u-0.5, u+0.5] x [v-0.5, v+0.5]. This is the convention of
// CameraModel::Project and of LookAtCamera's principal point.
//
// Scene (SyntheticScene): props, each a rigid thing with a trajectory
// world_from_prop(t), ball markers (position in the prop frame, radius, BGR
// albedo) and ellipsoidal bodies (a head, a torso, a stick) that are rendered
// shaded and hide what is behind them. Per-camera occluder cards, a
// time-varying illumination (global gain and per-channel colour cast).
//
// The head frame (a prop with is_head = true) follows the OpenXR view
// convention: origin at the midpoint between the eyes, x to the viewer's
// right, y up, z out of the back of the head, so the viewer looks along -z.
// The identity orientation therefore means "facing the canvas squarely", and
// the eyes are at (-ipd/2, 0, 0) (left) and (+ipd/2, 0, 0) (right).
//
// Rendering, per camera, into CV_8UC3 BGR:
//   1. a static textured room (back wall with a door and a picture, side
//      walls, tiled floor, ceiling), ray-cast once per camera at construction
//      from a fixed seed and cached;
//   2. bodies: per-pixel ray-ellipsoid intersection (body_supersampling^2
//      samples on edge pixels, default 3x3), Lambertian + ambient shading with a light from above
//      the canvas; the head is skin-coloured with hair and dark glasses (a realistic hue distractor
//      for the colour filter);
//   3. markers: per-pixel ray-sphere intersection in each sphere's bounding
//      box with marker_supersampling^2 samples (default 4x4), depth-tested
//      against every sphere and body, shaded like the bodies;
//   4. occluder cards (image-space rectangles in front of everything);
//   5. Gaussian blur (sigma 0.7 px), illumination gains, Gaussian sensor
//      noise (sigma 2 grey levels; each row reads a fixed table of Gaussian
//      samples at an offset drawn from (options.seed, frame index, camera,
//      row)), 8-bit rounding.
//
// Ground truth of a marker is the centre of its sphere (MarkerTruth::
// centre_in_world). Its image is the projection of a sphere, an ellipse
// whose centre lies slightly outward of the projected sphere centre:
// |offset| ~ f * tan(theta) * (R/D)^2 / cos^2(theta) px for a sphere of
// radius R at distance D seen theta off the optical axis: 0 at the image
// centre, ~0.06 px in the corners for a 1.5 cm ball at 1.5 m (0.13 px at
// 1 m). SphereOutlineCentre() gives
// the exact outline centre so tests can tell renderer bias from tracker
// error. Shading moves centroids towards the light: with the default light
// a saturation-mask centroid (what a hue filter keeps) sits ~0.08 px above
// the projected centre on average, intensity-weighted centroids more; with
// ambient = 1 (flat shading) the coverage centroid is the outline centre to
// < 0.01 px (tests/vision/synthetic_rig_test.cc measures both).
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
#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/status.h"
#include "server/vision/camera.h"

namespace cvbar {

// world_from_prop as a function of scene time in seconds. Must be
// deterministic and cheap (it is called several times per frame).
using Trajectory = std::function<Eigen::Isometry3d(double t_s)>;

struct SyntheticMarker {
  std::string name;                   // unique in the scene, by convention "<prop>.<colour>"
  cv::Vec3b colour_bgr{40, 40, 210};  // albedo under full light (n.l = 1)
  Eigen::Vector3d position_in_prop = Eigen::Vector3d::Zero();  // sphere centre, m
  double radius_m = 0.015;
};

// An ellipsoid rigidly attached to a prop.
struct SyntheticBody {
  enum class Style { kPlain, kHead };  // kHead: skin, hair, glasses
  Style style = Style::kPlain;
  cv::Vec3b colour_bgr{110, 95, 85};
  Eigen::Vector3d centre_in_prop = Eigen::Vector3d::Zero();
  Eigen::Vector3d radii_m{0.1, 0.1, 0.1};  // semi-axes along the prop's x, y, z
};

struct SyntheticProp {
  std::string name;  // unique in the scene: "head", "wand", "bar", ...
  Trajectory world_from_prop;
  std::vector<SyntheticMarker> markers;
  std::vector<SyntheticBody> bodies;
  bool is_head = false;  // its frame is the head frame (see top); at most one
};

// A card right in front of one camera's lens during [t_begin_s, t_end_s):
// an image-space rectangle drawn over everything in that camera only.
struct SyntheticOccluder {
  int camera = 0;
  double t_begin_s = 0.0;
  double t_end_s = 1e30;
  // When set, the card is centred on this marker's projected centre and
  // rect_px gives only its size; otherwise rect_px is the card in pixels.
  std::string follow_marker;
  cv::Rect2d rect_px{0, 0, 50, 50};
  cv::Vec3b colour_bgr{45, 50, 60};
};

// From t_from_s on (until the next change), every pixel is multiplied by
// gain * channel_gain_bgr[c] before noise.
struct IlluminationChange {
  double t_from_s = 0.0;
  double gain = 1.0;
  cv::Vec3d channel_gain_bgr{1.0, 1.0, 1.0};
};

struct SyntheticScene {
  std::string name = "custom";
  std::vector<SyntheticProp> props;
  std::vector<SyntheticOccluder> occluders;
  std::vector<IlluminationChange> illumination;  // any order; latest t_from <= t applies
  double ipd_m = 0.064;                          // eye distance of the head prop

  // Names the first bad field: "scene.props[1].markers[0].radius_m: must be > 0".
  // camera_count: occluder cameras must be below it.
  Status Check(int camera_count) const;
};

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
  Eigen::Isometry3d world_from_prop = Eigen::Isometry3d::Identity();
};

struct GroundTruth {
  double t_s = 0.0;
  std::vector<MarkerTruth> markers;
  std::vector<PropTruth> props;
  bool has_head = false;
  Eigen::Isometry3d world_from_head = Eigen::Isometry3d::Identity();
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
  const cv::Mat& Background(int camera) const { return backgrounds_[camera]; }

 private:
  struct PropState;
  std::vector<PropState> Evaluate(double t_s) const;
  IlluminationChange IlluminationAt(double t_s) const;
  cv::Mat RenderWith(int camera, const std::vector<PropState>& props, double t_s,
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
  std::vector<cv::Mat> backgrounds_;  // per camera, shared via the process-wide cache
  std::shared_ptr<OutputPool> pool_;
};

// ---------------------------------------------------------------------------
// Trajectories and scenario builders. Every builder documents what happens
// when; times in seconds.

// A prop that never moves.
Trajectory StaticTrajectory(const Eigen::Isometry3d& world_from_prop);
// Lissajous motion: position centre + amplitude .* sin(2 pi freq t + phase);
// orientation Ry(yaw) Rx(pitch) Rz(roll) with each angle (radians) amp *
// sin(2 pi freq t + phase), applied after base_rotation.
struct LissajousMotion {
  Eigen::Vector3d centre_in_world = Eigen::Vector3d(0, 0, 1.5);
  Eigen::Vector3d amplitude_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d frequency_hz = Eigen::Vector3d::Zero();
  Eigen::Vector3d phase_rad = Eigen::Vector3d::Zero();
  Eigen::Vector3d angle_amplitude_rad = Eigen::Vector3d::Zero();  // yaw, pitch, roll
  Eigen::Vector3d angle_frequency_hz = Eigen::Vector3d::Zero();
  Eigen::Vector3d angle_phase_rad = Eigen::Vector3d::Zero();
  Eigen::Matrix3d base_rotation = Eigen::Matrix3d::Identity();
};
Trajectory LissajousTrajectory(const LissajousMotion& motion);
// The trajectory, frozen at its pose of t_stop_s for all later times.
Trajectory FreezeAfter(Trajectory trajectory, double t_stop_s);

// Standard props. The head carries "head.red" (-0.07, 0.05, -0.02),
// "head.green" (0.07, 0.05, -0.02) and "head.blue" (0, 0.09, -0.02) in the
// head frame (glasses corners and a headband stalk), radius 1.5 cm.
SyntheticProp HeadProp(Trajectory world_from_head);
// A torso-sized plain body (no markers), typically following the head.
SyntheticProp TorsoProp(Trajectory world_from_torso);
// A stick with one yellow marker "wand.yellow" at the prop origin.
SyntheticProp WandProp(Trajectory world_from_wand);

// "default": the head moving around (0, 0, 1.5) (+-0.15 m in x, +-0.06 m in
// y, +-0.10 m in z, yaw +-8 deg, pitch +-5 deg, roll +-3 deg; periods 4.8 to
// 14 s), a torso below it, and the wand moving in front at the right.
SyntheticScene DefaultScene();
// "static": one red marker "ball.red" at position_in_world, never moving.
SyntheticScene StaticMarkerScene(const Eigen::Vector3d& position_in_world = {0, 0, 1.5});
// "bar_same" / "bar_different": the paper's Table-3 accuracy test, a rod
// carrying two markers 0.30 m apart ("bar.a" at (-0.15, 0, 0), "bar.b" at
// (0.15, 0, 0) in the bar frame), both red or red and green, moving +-0.15 m
// around (0, 0, 1.5) and rotating (yaw +-35 deg, roll +-25 deg, pitch
// +-10 deg).
SyntheticScene BarScene(bool same_colour);
// "leave_reenter": a green marker "ball.green" swinging along x as
// x = 1.2 sin(2 pi t / 8) at y = 0, z = 1.5: in view near x = 0, out of view
// of both cameras for |x| > ~0.8 m (about t in [1.0, 3.0] and [5.0, 7.0]).
SyntheticScene LeaveReenterScene();
// "occlusion": the default scene plus a 40x40 px card over "head.red" in
// camera `camera` during [t_begin_s, t_end_s).
SyntheticScene OcclusionScene(int camera = 1, double t_begin_s = 1.0, double t_end_s = 2.0);
// "distractor": the default scene plus a static red ball "distractor.red"
// that only camera `camera` sees (outside the other cameras' views, about
// 0.7 m from the cameras). Needs the rig's cameras to place it.
SyntheticScene DistractorScene(const Rig& rig, int camera = 0);
// "illumination": the default scene with a global gain from t_gain_s and a
// colour cast (per-channel gains, BGR) added from t_cast_s on.
SyntheticScene IlluminationScene(double t_gain_s = 1.0, double gain = 0.7, double t_cast_s = 2.0,
                                 cv::Vec3d cast_bgr = {0.8, 1.0, 1.25});
// "stop": a blue marker "ball.blue" moving (Lissajous, +-0.15 m) until
// t_stop_s, then still.
SyntheticScene StopScene(double t_stop_s = 1.0);
// "empty": the room only.
SyntheticScene EmptyScene();

// The scenario of that name (see above) with its default parameters; the rig
// is needed by "distractor". NOT_FOUND lists the known names.
Result<SyntheticScene> SceneByName(const std::string& name, const Rig& rig);
std::vector<std::string> SceneNames();

}  // namespace cvbar
