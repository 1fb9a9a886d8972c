#include "server/sim/scenarios.h"

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>

#include "server/sim/board.h"
#include "server/sim/pixel_rays.h"

namespace cvbar {

namespace {

using Vec3 = Eigen::Vector3d;

constexpr double Deg(double d) { return d * std::numbers::pi / 180.0; }

}  // namespace

SyntheticProp HeadProp(Trajectory world_from_head) {
  SyntheticProp p;
  p.name = "head";
  p.is_head = true;
  p.world_from_prop = std::move(world_from_head);
  p.markers = {{"head.red", {40, 40, 215}, {-0.07, 0.05, -0.02}, 0.015},
               {"head.green", {60, 190, 40}, {0.07, 0.05, -0.02}, 0.015},
               {"head.blue", {210, 90, 30}, {0.0, 0.09, -0.02}, 0.015}};
  SyntheticBody skull;
  skull.style = SyntheticBody::Style::kHead;
  skull.colour_bgr = {125, 155, 210};  // skin
  skull.centre_in_prop = {0.0, 0.015, 0.08};
  skull.radii_m = {0.078, 0.115, 0.100};
  SyntheticBody neck;
  neck.colour_bgr = {115, 145, 200};
  neck.centre_in_prop = {0.0, -0.11, 0.085};
  neck.radii_m = {0.052, 0.07, 0.052};
  p.bodies = {skull, neck};
  return p;
}

SyntheticProp TorsoProp(Trajectory world_from_torso) {
  SyntheticProp p;
  p.name = "torso";
  p.world_from_prop = std::move(world_from_torso);
  SyntheticBody b;
  b.colour_bgr = {120, 100, 88};  // a blue-grey shirt
  b.radii_m = {0.21, 0.22, 0.12};
  p.bodies = {b};
  return p;
}

SyntheticProp WandProp(Trajectory world_from_wand) {
  SyntheticProp p;
  p.name = "wand";
  p.world_from_prop = std::move(world_from_wand);
  p.markers = {{"wand.yellow", {30, 215, 225}, {0, 0, 0}, 0.015}};
  SyntheticBody stick;
  stick.colour_bgr = {50, 50, 52};
  stick.centre_in_prop = {0, -0.125, 0};
  stick.radii_m = {0.007, 0.11, 0.007};
  p.bodies = {stick};
  return p;
}

SyntheticScene DefaultScene() {
  LissajousMotion head;
  head.centre_in_world = {0.0, 0.0, 1.5};
  head.amplitude_m = {0.15, 0.06, 0.10};
  head.frequency_hz = {1 / 7.0, 1 / 4.8, 1 / 11.0};
  head.phase_rad = {0.0, 0.7, 1.3};
  head.angle_amplitude_rad = {Deg(8), Deg(5), Deg(3)};
  head.angle_frequency_hz = {1 / 9.0, 1 / 6.0, 1 / 14.0};
  head.angle_phase_rad = {0.0, 0.4, 1.1};
  const Trajectory head_traj = LissajousTrajectory(head);
  // The torso follows the head's position (not its rotation), below and behind.
  const Trajectory torso_traj = [head_traj](double t) {
    return Rigid3d::Translation(head_traj(t).translation + Vec3(0.0, -0.36, 0.12));
  };
  LissajousMotion wand;
  wand.centre_in_world = {0.25, -0.2, 1.2};
  wand.amplitude_m = {0.12, 0.10, 0.08};
  wand.frequency_hz = {1 / 3.1, 1 / 4.3, 1 / 5.7};
  wand.phase_rad = {0.5, 0.0, 2.0};
  wand.angle_amplitude_rad = {Deg(10), Deg(10), Deg(20)};
  wand.angle_frequency_hz = {1 / 3.7, 1 / 2.9, 1 / 4.1};
  SyntheticScene s;
  s.name = "default";
  s.props = {HeadProp(head_traj), TorsoProp(torso_traj), WandProp(LissajousTrajectory(wand))};
  return s;
}

SyntheticScene StaticMarkerScene(const Eigen::Vector3d& position_in_world) {
  SyntheticScene s;
  s.name = "static";
  SyntheticProp ball;
  ball.name = "ball";
  ball.world_from_prop = StaticTrajectory(Rigid3d::Translation(position_in_world));
  ball.markers = {{"ball.red", {40, 40, 215}, {0, 0, 0}, 0.015}};
  s.props = {ball};
  return s;
}

SyntheticScene BarScene(bool same_colour) {
  LissajousMotion m;
  m.centre_in_world = {0.0, 0.0, 1.5};
  m.amplitude_m = {0.15, 0.10, 0.10};
  m.frequency_hz = {1 / 5.0, 1 / 3.7, 1 / 6.3};
  m.phase_rad = {0.0, 1.0, 0.5};
  m.angle_amplitude_rad = {Deg(35), Deg(10), Deg(25)};
  m.angle_frequency_hz = {1 / 4.1, 1 / 5.3, 1 / 3.3};
  m.angle_phase_rad = {0.3, 0.0, 1.7};
  SyntheticProp bar;
  bar.name = "bar";
  bar.world_from_prop = LissajousTrajectory(m);
  const cv::Vec3b red{40, 40, 215}, green{60, 190, 40};
  bar.markers = {{"bar.a", red, {-0.15, 0, 0}, 0.015},
                 {"bar.b", same_colour ? red : green, {0.15, 0, 0}, 0.015}};
  SyntheticBody rod;
  rod.colour_bgr = {60, 60, 62};
  rod.radii_m = {0.16, 0.006, 0.006};
  bar.bodies = {rod};
  SyntheticScene s;
  s.name = same_colour ? "bar_same" : "bar_different";
  s.props = {bar};
  return s;
}

SyntheticScene LeaveReenterScene() {
  LissajousMotion m;
  m.centre_in_world = {0.0, 0.0, 1.5};
  m.amplitude_m = {1.2, 0.0, 0.0};
  m.frequency_hz = {1 / 8.0, 0, 0};
  SyntheticProp ball;
  ball.name = "ball";
  ball.world_from_prop = LissajousTrajectory(m);
  ball.markers = {{"ball.green", {60, 190, 40}, {0, 0, 0}, 0.015}};
  SyntheticScene s;
  s.name = "leave_reenter";
  s.props = {ball};
  return s;
}

SyntheticScene OcclusionScene(int camera, double t_begin_s, double t_end_s) {
  SyntheticScene s = DefaultScene();
  s.name = "occlusion";
  SyntheticOccluder o;
  o.camera = camera;
  o.t_begin_s = t_begin_s;
  o.t_end_s = t_end_s;
  o.follow_marker = "head.red";
  o.rect_px = cv::Rect2d(0, 0, 40, 40);
  s.occluders = {o};
  return s;
}

SyntheticScene DistractorScene(const Rig& rig, int camera) {
  CVBAR_CHECK(camera >= 0 && camera < static_cast<int>(rig.cameras.size()));
  const CameraModel& cam = rig.cameras[static_cast<size_t>(camera)];
  const Eigen::Isometry3d world_from_camera = cam.camera_from_world.ToIsometry().inverse();
  // Search the view's rim, nearest first, for a point only this camera sees
  // with a margin of 30 px to every other image.
  bool found = false;
  Vec3 best = Vec3::Zero();
  for (double depth = 0.5; depth <= 1.5 && !found; depth += 0.1) {
    for (int step = 0; step < 8 && !found; ++step) {
      const double frac = 0.08 + 0.02 * step;
      for (const Eigen::Vector2d& uv :
           {Eigen::Vector2d(frac * cam.width, 0.5 * cam.height),
            Eigen::Vector2d((1 - frac) * cam.width, 0.5 * cam.height),
            Eigen::Vector2d(0.5 * cam.width, frac * cam.height),
            Eigen::Vector2d(0.5 * cam.width, (1 - frac) * cam.height)}) {
        const Vec3 p = world_from_camera * (depth * RayInCamera(cam.K, uv.x(), uv.y()));
        bool others_see = false;
        for (size_t j = 0; j < rig.cameras.size(); ++j) {
          if (static_cast<int>(j) == camera) continue;
          const CameraModel& other = rig.cameras[j];
          Eigen::Vector2d px;
          if (other.Project(p, &px) && px.x() > -30 && px.x() < other.width + 30 && px.y() > -30 &&
              px.y() < other.height + 30)
            others_see = true;
        }
        if (!others_see) {
          best = p;
          found = true;
          break;
        }
      }
    }
  }
  CVBAR_CHECK(found);  // the rig's views overlap everywhere: no such place
  SyntheticScene s = DefaultScene();
  s.name = "distractor";
  SyntheticProp ball;
  ball.name = "distractor";
  ball.world_from_prop = StaticTrajectory(Rigid3d::Translation(best));
  ball.markers = {{"distractor.red", {40, 40, 215}, {0, 0, 0}, 0.015}};
  s.props.push_back(ball);
  return s;
}

SyntheticScene IlluminationScene(double t_gain_s, double gain, double t_cast_s,
                                 cv::Vec3d cast_bgr) {
  SyntheticScene s = DefaultScene();
  s.name = "illumination";
  s.illumination = {{0.0, 1.0, {1, 1, 1}}, {t_gain_s, gain, {1, 1, 1}}};
  if (t_cast_s >= t_gain_s) {
    s.illumination.push_back({t_cast_s, gain, cast_bgr});
  } else {
    s.illumination = {{0.0, 1.0, {1, 1, 1}}, {t_cast_s, 1.0, cast_bgr}, {t_gain_s, gain, cast_bgr}};
  }
  return s;
}

SyntheticScene StopScene(double t_stop_s) {
  LissajousMotion m;
  m.centre_in_world = {0.0, 0.0, 1.5};
  m.amplitude_m = {0.15, 0.10, 0.05};
  m.frequency_hz = {1 / 2.3, 1 / 1.7, 1 / 3.1};
  m.phase_rad = {0.3, 0.0, 0.9};
  SyntheticProp ball;
  ball.name = "ball";
  ball.world_from_prop = FreezeAfter(LissajousTrajectory(m), t_stop_s);
  ball.markers = {{"ball.blue", {210, 90, 30}, {0, 0, 0}, 0.015}};
  SyntheticScene s;
  s.name = "stop";
  s.props = {ball};
  return s;
}

SyntheticScene EmptyScene() {
  SyntheticScene s;
  s.name = "empty";
  return s;
}

Result<SyntheticScene> BoardScene(const Rig& rig, const BoardSpec& board, int poses, double move_s,
                                  double hold_s, uint64_t seed) {
  auto bad = [](const std::string& why) { return InvalidArgument("scenario board: " + why); };
  if (rig.cameras.empty()) return bad("needs >= 1 camera");
  if (board.kind != BoardKind::kChessboard) return bad("only a chessboard renders");
  if (Status st = board.Check(); !st.ok()) return bad(st.message());
  if (poses < 1 || poses > 1000) return bad("poses must be in [1, 1000]");
  if (!(move_s > 0 && move_s <= 60 && hold_s > 0 && hold_s <= 60))
    return bad("move_s and hold_s must be in (0, 60]");
  // Candidate poses for camera 0, kept where every other camera sees the
  // whole outline too (VariedBoardPoses has checked camera 0).
  const CameraModel& first = rig.cameras[0];
  const Rigid3d world_from_first = first.camera_from_world.Inverse();
  const double sq = board.square_m, m = board.margin_squares * sq, edge = 4.0;
  std::vector<Vec3> outline;
  for (int k = 0; k <= 8; ++k) {
    const double f = k / 8.0, x0 = -sq - m, y0 = -sq - m;
    const double x1 = board.cols * sq + m, y1 = board.rows * sq + m;
    outline.insert(outline.end(), {{x0 + f * (x1 - x0), y0, 0},
                                   {x0 + f * (x1 - x0), y1, 0},
                                   {x0, y0 + f * (y1 - y0), 0},
                                   {x1, y0 + f * (y1 - y0), 0}});
  }
  std::vector<Rigid3d> held;
  for (uint64_t round = 0; round < 20 && static_cast<int>(held.size()) < poses; ++round) {
    Result<std::vector<Rigid3d>> candidates =
        VariedBoardPoses(first, board, 4 * poses, seed + round * 7919);
    if (!candidates.ok()) return bad(candidates.status().message());
    for (const Rigid3d& first_from_board : *candidates) {
      const Rigid3d world_from_board = world_from_first * first_from_board;
      bool fits = true;
      for (size_t c = 1; c < rig.cameras.size() && fits; ++c) {
        const CameraModel& cam = rig.cameras[c];
        for (const Vec3& p : outline) {
          Eigen::Vector2d px;
          if (!cam.Project(world_from_board * p, &px) || px.x() < edge || px.y() < edge ||
              px.x() > cam.width - 1 - edge || px.y() > cam.height - 1 - edge) {
            fits = false;
            break;
          }
        }
      }
      if (fits && static_cast<int>(held.size()) < poses) held.push_back(world_from_board);
    }
  }
  if (static_cast<int>(held.size()) < poses)
    return bad("the board fits no view of every camera (" + std::to_string(held.size()) + " of " +
               std::to_string(poses) + " poses found)");
  // Moves interpolate the board centre's pose, so that the board turns about
  // its middle as a hand turns it.
  const Rigid3d board_from_centre =
      Rigid3d::Translation(Vec3((board.cols - 1) * sq / 2, (board.rows - 1) * sq / 2, 0));
  const Rigid3d centre_from_board = board_from_centre.Inverse();
  const double cycle = move_s + hold_s;
  Trajectory trajectory = [held, board_from_centre, centre_from_board, move_s,
                           cycle](double t_s) -> Rigid3d {
    const size_t n = held.size();
    const double u = std::fmod(std::max(0.0, t_s), cycle * static_cast<double>(n));
    const size_t k = std::min(n - 1, static_cast<size_t>(u / cycle));
    const double w = u - static_cast<double>(k) * cycle;
    if (w >= move_s) return held[k];
    const double f = w / move_s, smooth = f * f * (3 - 2 * f);
    const Rigid3d a = held[(k + n - 1) % n] * board_from_centre, b = held[k] * board_from_centre;
    const Rigid3d mid(a.rotation.slerp(smooth, b.rotation),
                      a.translation + smooth * (b.translation - a.translation));
    return mid * centre_from_board;
  };
  SyntheticProp prop;
  prop.name = "board";
  prop.world_from_prop = std::move(trajectory);
  SyntheticBoard printed;
  printed.spec = board;
  prop.boards = {printed};
  SyntheticScene s;
  s.name = "board";
  s.props = {prop};
  return s;
}

SyntheticScene LinearMarkerScene(double speed_mps, double gap_s) {
  CVBAR_CHECK(speed_mps > 0 && gap_s >= 0);
  const Vec3 line = kLagLineTo - kLagLineFrom;
  const Trajectory pass =
      LinearTrajectory(Rigid3d::Translation(kLagLineFrom), line.normalized() * speed_mps);
  SyntheticScene s = StaticMarkerScene();
  s.name = "linear_marker";
  s.props[0].world_from_prop =
      RepeatedPasses(pass, line.norm() / speed_mps, gap_s, Rigid3d::Translation({3.0, 0.0, 1.5}));
  return s;
}

SyntheticScene StoppingMarkerScene(double speed_mps, double t_stop_s, bool reverse) {
  const Vec3 line = kLagLineTo - kLagLineFrom;
  CVBAR_CHECK(speed_mps > 0 && t_stop_s >= 0 && speed_mps * t_stop_s <= line.norm());
  Trajectory moving =
      LinearTrajectory(Rigid3d::Translation(kLagLineFrom), line.normalized() * speed_mps);
  SyntheticScene s = StaticMarkerScene();
  s.name = reverse ? "reversing_marker" : "stopping_marker";
  s.props[0].world_from_prop = reverse ? FreezeAfter(ReverseAfter(moving, t_stop_s), 2 * t_stop_s)
                                       : FreezeAfter(moving, t_stop_s);
  return s;
}

SyntheticProp TetraBodyProp(Trajectory world_from_body) {
  const double r = 0.08, h = 0.08 / std::numbers::sqrt2;
  SyntheticProp p;
  p.name = "body";
  p.world_from_prop = std::move(world_from_body);
  p.markers = {{"body.red", {40, 40, 215}, {r, h, 0}, 0.015},
               {"body.green", {60, 190, 40}, {0, -h, r}, 0.015},
               {"body.blue", {210, 90, 30}, {-r, h, 0}, 0.015},
               {"body.yellow", {30, 215, 225}, {0, -h, -r}, 0.015}};
  return p;
}

SyntheticScene TurningBodyScene(double rate_deg_s) {
  // The prop's y axis along the turning axis: a turn about world x.
  const Eigen::Quaterniond world_from_body_at_0 =
      Eigen::Quaterniond::FromTwoVectors(Vec3::UnitY(), kLagTurnAxis);
  SyntheticScene s;
  s.name = rate_deg_s == 0 ? "still_body" : "turning_body";
  s.props = {TetraBodyProp(TurningTrajectory(Rigid3d(world_from_body_at_0, Vec3(0, 0, 1.5)),
                                             kLagTurnAxis, Deg(rate_deg_s)))};
  return s;
}

SyntheticScene StillBodyScene() { return TurningBodyScene(0.0); }

std::vector<std::string> SceneNames() {
  return {"default",    "static",       "bar_same", "bar_different", "leave_reenter", "occlusion",
          "distractor", "illumination", "stop",     "empty",         "board"};
}

Result<SyntheticScene> SceneByName(const std::string& name, const Rig& rig) {
  if (name == "default") return DefaultScene();
  if (name == "static") return StaticMarkerScene();
  if (name == "bar_same") return BarScene(true);
  if (name == "bar_different") return BarScene(false);
  if (name == "leave_reenter") return LeaveReenterScene();
  if (name == "occlusion") return OcclusionScene(rig.cameras.size() > 1 ? 1 : 0);
  if (name == "distractor") {
    if (rig.cameras.size() < 2) return InvalidArgument("scenario distractor: needs >= 2 cameras");
    return DistractorScene(rig, 0);
  }
  if (name == "illumination") return IlluminationScene();
  if (name == "stop") return StopScene();
  if (name == "empty") return EmptyScene();
  if (name == "board") return BoardScene(rig);
  std::string known;
  for (const auto& n : SceneNames()) known += (known.empty() ? "" : ", ") + n;
  return NotFound("scenario \"" + name + "\": unknown (known: " + known + ")");
}

}  // namespace cvbar
