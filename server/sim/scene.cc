#include "server/sim/scene.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <set>

namespace cvbar {

Status SyntheticScene::Check(int camera_count) const {
  std::set<std::string> prop_names, marker_names;
  int heads = 0;
  for (size_t i = 0; i < props.size(); ++i) {
    const SyntheticProp& p = props[i];
    const std::string where = "scene.props[" + std::to_string(i) + "]";
    if (p.name.empty()) return InvalidArgument(where + ".name: missing");
    if (!prop_names.insert(p.name).second)
      return InvalidArgument(where + ".name: duplicate \"" + p.name + "\"");
    if (!p.world_from_prop) return InvalidArgument(where + ".world_from_prop: missing");
    if (p.is_head && ++heads > 1) return InvalidArgument(where + ".is_head: only one head allowed");
    for (size_t m = 0; m < p.markers.size(); ++m) {
      const SyntheticMarker& mk = p.markers[m];
      const std::string mw = where + ".markers[" + std::to_string(m) + "]";
      if (mk.name.empty()) return InvalidArgument(mw + ".name: missing");
      if (!marker_names.insert(mk.name).second)
        return InvalidArgument(mw + ".name: duplicate \"" + mk.name + "\"");
      if (!(mk.radius_m > 0)) return InvalidArgument(mw + ".radius_m: must be > 0");
    }
    for (size_t b = 0; b < p.bodies.size(); ++b) {
      if (!(p.bodies[b].radii_m.minCoeff() > 0))
        return InvalidArgument(where + ".bodies[" + std::to_string(b) + "].radii_m: must be > 0");
    }
    if (p.boards.size() > 1) return InvalidArgument(where + ".boards: at most one board");
    for (const SyntheticBoard& b : p.boards) {
      const std::string bw = where + ".boards[0]";
      if (b.spec.kind != BoardKind::kChessboard)
        return InvalidArgument(bw + ".spec: only a chessboard renders");
      if (Status st = b.spec.Check(); !st.ok())
        return InvalidArgument(bw + ".spec: " + st.message());
      for (int g : {b.black, b.white, b.back})
        if (g < 0 || g > 255) return InvalidArgument(bw + ": grey levels must be in [0, 255]");
    }
  }
  for (size_t i = 0; i < occluders.size(); ++i) {
    const SyntheticOccluder& o = occluders[i];
    const std::string where = "scene.occluders[" + std::to_string(i) + "]";
    if (o.camera < 0 || o.camera >= camera_count)
      return InvalidArgument(where + ".camera: must be in [0, " + std::to_string(camera_count) +
                             ")");
    if (!(o.t_end_s > o.t_begin_s)) return InvalidArgument(where + ".t_end_s: must be > t_begin_s");
    if (!(o.rect_px.width > 0 && o.rect_px.height > 0))
      return InvalidArgument(where + ".rect_px: must have a positive size");
    if (!o.follow_marker.empty() && !marker_names.count(o.follow_marker))
      return InvalidArgument(where + ".follow_marker: no marker \"" + o.follow_marker + "\"");
  }
  for (size_t i = 0; i < illumination.size(); ++i) {
    const IlluminationChange& c = illumination[i];
    const std::string where = "scene.illumination[" + std::to_string(i) + "]";
    if (!(c.gain > 0)) return InvalidArgument(where + ".gain: must be > 0");
    if (!(c.channel_gain_bgr[0] > 0 && c.channel_gain_bgr[1] > 0 && c.channel_gain_bgr[2] > 0))
      return InvalidArgument(where + ".channel_gain_bgr: must be > 0");
  }
  if (!(ipd_m > 0 && ipd_m < 0.2)) return InvalidArgument("scene.ipd_m: must be in (0, 0.2)");
  return OkStatus();
}

std::vector<Rigid3d> SyntheticScene::PosesAt(double t_s) const {
  std::vector<Rigid3d> out;
  out.reserve(props.size());
  for (const auto& p : props) out.push_back(p.world_from_prop(t_s));
  return out;
}

IlluminationChange SyntheticScene::IlluminationAt(double t_s) const {
  IlluminationChange best;
  double best_t = -1e300;
  for (const auto& c : illumination) {
    if (c.t_from_s <= t_s && c.t_from_s >= best_t) best = c, best_t = c.t_from_s;
  }
  return best;
}

// ---------------------------------------------------------------------------
// Trajectories.

namespace {

constexpr double kPi = std::numbers::pi;

Eigen::Matrix3d YawPitchRoll(double yaw, double pitch, double roll) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

}  // namespace

Trajectory StaticTrajectory(const Rigid3d& world_from_prop) {
  return [world_from_prop](double) { return world_from_prop; };
}

Trajectory LissajousTrajectory(const LissajousMotion& m) {
  return [m](double t) {
    Eigen::Vector3d p = m.centre_in_world, a;
    for (int i = 0; i < 3; ++i) {
      p[i] += m.amplitude_m[i] * std::sin(2 * kPi * m.frequency_hz[i] * t + m.phase_rad[i]);
      a[i] = m.angle_amplitude_rad[i] *
             std::sin(2 * kPi * m.angle_frequency_hz[i] * t + m.angle_phase_rad[i]);
    }
    return Rigid3d::FromMatrix(YawPitchRoll(a[0], a[1], a[2]) * m.base_rotation, p);
  };
}

Trajectory FreezeAfter(Trajectory trajectory, double t_stop_s) {
  return [trajectory = std::move(trajectory), t_stop_s](double t) {
    return trajectory(std::min(t, t_stop_s));
  };
}

Trajectory LinearTrajectory(const Rigid3d& world_from_prop_at_0,
                            const Eigen::Vector3d& velocity_in_world_mps) {
  return [world_from_prop_at_0, velocity_in_world_mps](double t) {
    return Rigid3d(world_from_prop_at_0.rotation,
                   world_from_prop_at_0.translation + velocity_in_world_mps * t);
  };
}

Trajectory TurningTrajectory(const Rigid3d& world_from_prop_at_0,
                             const Eigen::Vector3d& axis_in_world, double rate_rad_s) {
  CVBAR_CHECK(axis_in_world.norm() > 0);
  const Eigen::Vector3d axis = axis_in_world.normalized();
  return [world_from_prop_at_0, axis, rate_rad_s](double t) {
    const Eigen::Quaterniond turn(Eigen::AngleAxisd(rate_rad_s * t, axis));
    return Rigid3d((turn * world_from_prop_at_0.rotation).normalized(),
                   world_from_prop_at_0.translation);
  };
}

Trajectory RepeatedPasses(Trajectory pass, double pass_s, double gap_s, const Rigid3d& parked) {
  CVBAR_CHECK(pass_s > 0 && gap_s >= 0);
  return [pass = std::move(pass), pass_s, gap_s, parked](double t) {
    const double period = pass_s + gap_s;
    const double in_period = t - period * std::floor(t / period);  // in [0, period)
    return in_period < pass_s ? pass(in_period) : parked;
  };
}

Trajectory ReverseAfter(Trajectory trajectory, double t_turn_s) {
  return [trajectory = std::move(trajectory), t_turn_s](double t) {
    return trajectory(t <= t_turn_s ? t : 2 * t_turn_s - t);
  };
}

}  // namespace cvbar
