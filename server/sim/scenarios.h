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

// The scenario of that name (see above) with its default parameters; the rig
// is needed by "distractor" (INVALID_ARGUMENT with fewer than 2 cameras).
// NOT_FOUND lists the known names.
Result<SyntheticScene> SceneByName(const std::string& name, const Rig& rig);
// Every name SceneByName knows, "default" first.
std::vector<std::string> SceneNames();

}  // namespace cvbar
