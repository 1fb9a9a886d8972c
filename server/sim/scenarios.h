// The named scenarios of the synthetic rig: ready-made scenes, each a test
// case for one behaviour of the tracker (accuracy, occlusion, distractors,
// illumination, markers leaving and stopping). The config picks one by name
// (`source.synthetic.scenario`); tests build them with parameters.
//
// Every builder documents what happens when; times in seconds, positions in
// the world (canvas) frame, metres. All of them are deterministic.
//
//   SyntheticScene scene = OcclusionScene(/*camera=*/1, 1.0, 2.0);
//   Result<SyntheticScene> same = SceneByName("occlusion", rig);  // the defaults
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/base/status.h"
#include "server/sim/scene.h"
#include "server/vision/camera.h"

namespace cvbar {

// Standard props. The head carries "head.red" (-0.07, 0.05, -0.02),
// "head.green" (0.07, 0.05, -0.02) and "head.blue" (0, 0.09, -0.02) in the
// head frame (glasses corners and a headband stalk), radius 1.5 cm, on a
// skin-coloured skull with hair and dark glasses (a realistic hue distractor
// for the colour filter) and a neck.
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
// 0.7 m from the cameras). Needs the rig's cameras to place it; aborts when
// no place of the camera's view is outside all the others.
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
// "board": a calibration board waved in front of the rig, as a person does
// for `cvbar-calib camera --device` or the console's calibration desk: the
// prop "board" carries a SyntheticBoard of `board` (default the 9x6
// chessboard of 25 mm squares, cvbar-calib's default) and goes through
// `poses` varied poses (VariedBoardPoses of camera 0, seeded, kept where the
// whole board, margin included, is inside every camera's image by >= 4 px;
// 0.5-1.5 m from camera 0, tilted up to 40 deg), cycling: pose k is held still
// during [k T + move_s, (k + 1) T), T = move_s + hold_s, and reached from
// pose k - 1 (the last one for k = 0) during [k T, k T + move_s) (smooth
// step of the board centre, slerp of its orientation); the cycle repeats
// every poses * T seconds. No markers: the tracker finds nothing. Fails
// (INVALID_ARGUMENT "scenario board: ...") with no camera, a bad board or
// timing, or when the board fits no view of every camera.
Result<SyntheticScene> BoardScene(const Rig& rig, const BoardSpec& board = {}, int poses = 24,
                                  double move_s = 0.6, double hold_s = 0.8, uint64_t seed = 20);

// ---------------------------------------------------------------------------
// Filter lag and jitter scenes (tests/vision/filter_lag.h measures them): one
// object moving at a constant velocity or rate, still, or stopping dead, so
// that a filter's lag, jitter and transients show against the exact truth.
// Not in SceneByName: they take parameters.

// The measuring line: from kLagLineFrom to kLagLineTo, 1.215 m mostly along
// world x (a little up and away), in both views of the default rig with a
// margin of >= 20 px all along.
inline const Eigen::Vector3d kLagLineFrom{-0.6, -0.08, 1.45};
inline const Eigen::Vector3d kLagLineTo{0.6, 0.08, 1.55};
// One red marker "ball.red" (prop "ball", the marker at the prop origin)
// crossing the measuring line at a constant speed_mps (> 0): each pass lasts
// length / speed (6.1 s at 0.2 m/s, 1.2 s at 1 m/s) and starts over at
// kLagLineFrom after gap_s (>= 0) parked out of every view, longer than a
// filter's reset gap (0.5 s by default) so that each pass starts afresh.
SyntheticScene LinearMarkerScene(double speed_mps, double gap_s = 1.0);
// The marker of LinearMarkerScene leaving kLagLineFrom at speed_mps (> 0)
// along the measuring line, then at t_stop_s stopping dead (still ever
// after) or, when reverse, going back at the same speed (reaching
// kLagLineFrom at 2 t_stop_s, still after that). speed_mps * t_stop_s must
// not exceed the line's length (aborts otherwise).
SyntheticScene StoppingMarkerScene(double speed_mps = 0.5, double t_stop_s = 1.5,
                                   bool reverse = false);
// A rigid body of four markers at the corners of a regular tetrahedron of
// edge 0.16 m, one of each colour: "body.red" (0.08, h, 0), "body.green"
// (0, -h, 0.08), "body.blue" (-0.08, h, 0), "body.yellow" (0, -h, -0.08),
// h = 0.08 / sqrt(2), radius 1.5 cm, in the frame of prop "body", whose
// origin is their centroid. No ellipsoid.
SyntheticProp TetraBodyProp(Trajectory world_from_body);
// The axis the tetrahedron turns about: world y tilted 15 deg towards the
// cameras, (0, cos 15, -sin 15). About it no marker comes within ~22 px of
// another in either view of the default rig, at any angle.
inline const Eigen::Vector3d kLagTurnAxis{0.0, 0.96592582628906831, -0.25881904510252074};
// The tetrahedron centred at (0, 0, 1.5), its prop y axis along
// kLagTurnAxis, turning about that axis through its centroid at a constant
// rate_deg_s (any sign; 0: still).
SyntheticScene TurningBodyScene(double rate_deg_s);
// TurningBodyScene(0): the tetrahedron held still.
SyntheticScene StillBodyScene();

// The scenario of that name (see above) with its default parameters; the rig
// is needed by "distractor" (INVALID_ARGUMENT with fewer than 2 cameras)
// and "board" (its errors above).
// NOT_FOUND lists the known names.
Result<SyntheticScene> SceneByName(const std::string& name, const Rig& rig);
// Every name SceneByName knows, "default" first.
std::vector<std::string> SceneNames();

}  // namespace cvbar
