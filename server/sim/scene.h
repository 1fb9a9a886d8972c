// A synthetic scene: what the simulated cameras look at, as plain data plus
// functions of time.
//
// A scene is a list of props. A prop is one rigid thing moving along its
// trajectory world_from_prop(t) (world = canvas frame: origin at the canvas
// centre, x right, y up, z towards the viewer; metres, seconds). It carries
//   - markers: coloured balls, a sphere centre in the prop frame, a radius and
//     a BGR albedo (the colour under full light);
//   - bodies: ellipsoids (a head, a torso, a stick) with semi-axes along the
//     prop's axes; they are rendered shaded and hide what is behind them;
//   - at most one board: a flat printed chessboard whose board frame is the
//     prop frame (a calibration board a person waves, scenario "board").
// Besides the props: occluder cards, each covering part of one camera's image
// for a while, and a time-varying illumination (a global gain and a
// per-channel colour cast).
//
// The head frame (the prop with is_head = true) follows the OpenXR view
// convention: origin at the midpoint between the eyes, x to the viewer's
// right, y up, z out of the back of the head, so the viewer looks along -z.
// The identity orientation therefore means "facing the canvas squarely", and
// the eyes are at (-ipd/2, 0, 0) (left) and (+ipd/2, 0, 0) (right).
//
// A scene is immutable once handed to a SyntheticRig; trajectories must be
// deterministic (the same t, the same pose) so that rendering is.
//
//   SyntheticProp ball;
//   ball.name = "ball";
//   ball.world_from_prop = StaticTrajectory(Rigid3d::Translation({0, 0, 1.5}));
//   ball.markers = {{"ball.red", {40, 40, 215}, {0, 0, 0}, 0.015}};
//   SyntheticScene scene;
//   scene.props = {ball};
//   CVBAR_CHECK(scene.Check(/*camera_count=*/2).ok());
#pragma once

#include <Eigen/Core>
#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/rigid3.h"
#include "server/base/status.h"
#include "server/sim/board_spec.h"

namespace cvbar {

// world_from_prop as a function of scene time in seconds. Must be
// deterministic and cheap (it is called several times per frame).
using Trajectory = std::function<Rigid3d(double t_s)>;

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

// A printed chessboard rigidly attached to a prop: the board frame of
// BoardSpec (board_spec.h: origin at the first inner corner, x along a row,
// y along a column, z = 0 the printed plane) is the prop frame. The printed
// side faces the prop's -z (a camera looking along the board's +z sees it,
// as BoardRenderer and VariedBoardPoses pose boards); its squares, white
// margin and plain back are grey albedos, shaded like the bodies. It hides
// what is behind it and is hidden by what is in front of it.
struct SyntheticBoard {
  BoardSpec spec;  // a chessboard (kind kChessboard); the detector fields are unused
  int black = 30, white = 220, back = 110;  // grey levels under full light, [0, 255]
};

struct SyntheticProp {
  std::string name;  // unique in the scene: "head", "wand", "bar", ...
  Trajectory world_from_prop;
  std::vector<SyntheticMarker> markers;
  std::vector<SyntheticBody> bodies;
  std::vector<SyntheticBoard> boards;  // at most one
  bool is_head = false;                // its frame is the head frame (see top); at most one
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

  // world_from_prop of every prop at scene time t_s, in props order.
  std::vector<Rigid3d> PosesAt(double t_s) const;
  // The illumination in force at t_s: the change with the latest t_from_s <= t_s
  // (the last listed of equal times); gain 1, no cast when none has begun.
  IlluminationChange IlluminationAt(double t_s) const;
};

// ---------------------------------------------------------------------------
// Trajectories. Times in seconds, angles in radians.

// A prop that never moves.
Trajectory StaticTrajectory(const Rigid3d& world_from_prop);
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
// Constant velocity, no turn: the origin moves by velocity_in_world_mps * t
// from world_from_prop_at_0; the orientation is kept.
Trajectory LinearTrajectory(const Rigid3d& world_from_prop_at_0,
                            const Eigen::Vector3d& velocity_in_world_mps);
// A turn at a constant rate about a world axis through the prop origin:
// rotation AngleAxis(rate_rad_s * t, axis) * world_from_prop_at_0.rotation,
// origin fixed. axis_in_world is normalised here (a zero axis aborts).
Trajectory TurningTrajectory(const Rigid3d& world_from_prop_at_0,
                             const Eigen::Vector3d& axis_in_world, double rate_rad_s);
// The pass trajectory(t) for t in [0, pass_s), repeated every pass_s + gap_s
// seconds (each pass starts over at trajectory(0)); between passes the prop
// waits at `parked` (typically outside every view). pass_s > 0, gap_s >= 0.
Trajectory RepeatedPasses(Trajectory pass, double pass_s, double gap_s, const Rigid3d& parked);
// The trajectory up to t_turn_s, then retraced backwards at the same speed:
// pose(t) = trajectory(2 t_turn_s - t) for t > t_turn_s (a sudden reversal).
Trajectory ReverseAfter(Trajectory trajectory, double t_turn_s);

}  // namespace cvbar
