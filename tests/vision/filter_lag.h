// Lag, jitter and transients of the published poses, measured on the
// synthetic rig against its exact ground truth: the instrument the pose
// filter (server/vision/pose_filter.h) is tuned with. Shared by
// filter_lag_test.cc (asserts the targets with the default FilterOptions)
// and filter_lag_bench.cc (prints the figures of every filter kind).
//
// The real pipeline runs: the rig renders every camera at t_k = k / fps, the
// real Tracker processes the frame set, and the measured object's pose is
// compared with the truth of the same capture time t_k:
//   raw       ObjectPose::raw_world_from_object (this frame's triangulation
//             or Kabsch fit, before any filter)
//   filtered  ObjectPose::world_from_object and the published rates
//             velocity_in_world, angular_velocity_in_world.
// Truth: the prop's world_from_prop(t) (times the marker's offset in the prop
// for a point object); true rates are central differences of it over
// +-0.1 ms (exact for constant velocity and constant-rate turns).
//
// Which frames count. The object must be in view (every marker of its prop
// visible in >= 2 cameras, per the truth) and must have been so for skip_s
// (default 0.5 s: the filter's start-up, skipped again after every
// re-appearance, e.g. each pass of LinearMarkerScene); of those frames, the
// ones the tracker measured (tracked) enter the statistics. `in_view` and
// `counted` say how many there were.
//
// Figures (units in the names; RMS = root mean square over counted frames):
//   position / orientation error: |p - p_true|, angle(q, q_true)
//   lag: the error along the motion over the speed, -(e . v) / |v|^2 for
//     position (e = p - p_true) and -(e . w) / |w|^2 for orientation (e the
//     rotation vector of q q_true^-1), averaged over frames moving faster
//     than 1 cm/s or 1 deg/s: how late the published pose is, in ms
//   rates: |v - v_true|, |w - w_true| (filtered only: there is no raw rate)
//   jitter: between consecutive counted frames, the RMS of the change of the
//     error, |(p_k - p_{k-1}) - (p_true_k - p_true_{k-1})| and the angle of
//     (q_k q_{k-1}^-1) against (q_true_k q_true_{k-1}^-1): for a still
//     object, |p_k - p_{k-1}| and the angle between consecutive orientations
//   transient: peak and RMS position error over [event_s, event_s +
//     window_s), tracked frames there (whether or not past skip_s).
//
//   Result<LagCase> c = LagCaseForProp(LinearMarkerScene(0.5), "ball", 3.0);
//   FilterOptions none;
//   none.kind = FilterOptions::kNone;
//   Result<std::vector<LagFigures>> f = MeasureFilterLag(*c, {FilterOptions{}, none});
//   // (*f)[0].filtered_position_rms_m <= (*f)[0].raw_position_rms_m ?
#pragma once

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "server/base/status.h"
#include "server/sim/synthetic_rig.h"
#include "server/vision/tracker.h"
#include "tests/vision/tracker_scenes.h"

namespace cvbar::test {

// One measurement: a scene, the tracker set up for it, the object measured
// and the prop that is its truth.
struct LagCase {
  std::string name;  // for tables: "marker 0.5 m/s"
  SyntheticScene scene;
  TrackerOptions tracker;
  std::string object;  // in tracker.objects; its filter is replaced per run
  std::string prop;    // in scene.props: the object's truth
  int frames = 90;
  double fps = 30.0;
  double skip_s = 0.5;    // start-up skipped after each appearance
  double event_s = -1;    // a manoeuvre (stop, reversal); < 0: none
  double window_s = 0.3;  // the transient window after event_s
};

struct LagFigures {
  int frames = 0;   // frame sets processed
  int in_view = 0;  // frames in view for >= skip_s
  int counted = 0;  // ... and tracked: the frames of the statistics
  int dof = 3;      // of the object: orientation figures only for 6
  double raw_position_rms_m = 0, filtered_position_rms_m = 0;
  double raw_position_max_m = 0, filtered_position_max_m = 0;
  double raw_orientation_rms_deg = 0, filtered_orientation_rms_deg = 0;
  double raw_position_lag_ms = 0, filtered_position_lag_ms = 0;        // 0: never moving
  double raw_orientation_lag_ms = 0, filtered_orientation_lag_ms = 0;  // 0: never turning
  double velocity_rms_mps = 0;
  double angular_velocity_rms_deg_s = 0;
  double raw_jitter_m = 0, filtered_jitter_m = 0;
  double raw_jitter_deg = 0, filtered_jitter_deg = 0;
  int window_frames = 0;  // tracked frames in the transient window
  double raw_window_peak_m = 0, filtered_window_peak_m = 0;
  double raw_window_rms_m = 0, filtered_window_rms_m = 0;
};

// Tracker options for one prop of a scene: a marker per scene marker, its
// colour the preset named after the last '.' of its name ("body.red": red),
// and one object named after the prop: a point for one marker (which must lie
// at the prop origin), a rigid body (positions in the prop frame) for >= 3.
inline Result<TrackerOptions> PropTrackerOptions(const SyntheticProp& prop) {
  TrackerOptions t;
  ObjectSpec o;
  o.name = prop.name;
  for (const SyntheticMarker& m : prop.markers) {
    const size_t dot = m.name.rfind('.');
    CVBAR_ASSIGN_OR_RETURN(
        MarkerColour colour,
        NamedMarkerColour(dot == std::string::npos ? m.name : m.name.substr(dot + 1)));
    t.markers.push_back({m.name, colour});
    o.markers.push_back(m.name);
    o.positions.push_back(m.position_in_prop);
  }
  if (prop.markers.size() == 1) {
    if (!prop.markers[0].position_in_prop.isZero())
      return InvalidArgument("prop " + prop.name + ": its one marker is not at the prop origin");
    o.kind = ObjectSpec::Kind::kPoint;
    o.positions.clear();
  } else if (prop.markers.size() >= 3) {
    o.kind = ObjectSpec::Kind::kRigid;
  } else {
    return InvalidArgument("prop " + prop.name + ": needs 1 or >= 3 markers");
  }
  t.objects = {o};
  CVBAR_RETURN_IF_ERROR(t.Check());
  return t;
}

// A case measuring prop `prop` of `scene` with PropTrackerOptions, for
// `seconds` at fps.
inline Result<LagCase> LagCaseForProp(SyntheticScene scene, const std::string& prop, double seconds,
                                      double fps = 30.0) {
  const SyntheticProp* p = nullptr;
  for (const SyntheticProp& q : scene.props)
    if (q.name == prop) p = &q;
  if (!p) return NotFound("scene " + scene.name + ": no prop named " + prop);
  LagCase c;
  CVBAR_ASSIGN_OR_RETURN(c.tracker, PropTrackerOptions(*p));
  c.name = scene.name;
  c.object = prop;
  c.prop = prop;
  c.frames = static_cast<int>(std::lround(seconds * fps));
  c.fps = fps;
  c.scene = std::move(scene);
  return c;
}

namespace lag_detail {

struct Rms {
  double sq = 0, max = 0;
  int n = 0;
  void Add(double e) {
    sq += e * e;
    max = std::max(max, std::abs(e));
    ++n;
  }
  double rms() const { return n ? std::sqrt(sq / n) : 0.0; }
};

struct Mean {
  double sum = 0;
  int n = 0;
  void Add(double x) {
    sum += x;
    ++n;
  }
  double mean() const { return n ? sum / n : 0.0; }
};

constexpr double kDeg = 180.0 / std::numbers::pi;

// The rotation vector of q (angle in [0, pi]).
inline Eigen::Vector3d RotationVector(const Eigen::Quaterniond& q) {
  const Eigen::AngleAxisd aa(q.w() < 0 ? Eigen::Quaterniond(-q.coeffs()) : q);
  return aa.angle() * aa.axis();
}

// Everything accumulated for one filter.
struct Accumulator {
  Rms raw_p, filt_p, raw_q, filt_q, v, w, raw_jp, filt_jp, raw_jq, filt_jq, raw_win, filt_win;
  Mean raw_lag_p, filt_lag_p, raw_lag_q, filt_lag_q;
  int in_view = 0;
  bool prev_valid = false;
  Rigid3d prev_raw, prev_filt, prev_true;
};

}  // namespace lag_detail

// Runs the case once per filter (the object's FilterOptions replaced by
// filters[i]; all trackers see the same rendered frames) and returns the
// figures in filters' order. Fails when the object or prop is unknown, or
// the tracker refuses the options.
inline Result<std::vector<LagFigures>> MeasureFilterLag(const LagCase& c,
                                                        const std::vector<FilterOptions>& filters) {
  using lag_detail::kDeg;
  int object = -1;
  for (size_t i = 0; i < c.tracker.objects.size(); ++i)
    if (c.tracker.objects[i].name == c.object) object = static_cast<int>(i);
  if (object < 0) return NotFound("lag case " + c.name + ": no object named " + c.object);
  const ObjectSpec& spec = c.tracker.objects[static_cast<size_t>(object)];
  const SyntheticProp* prop = nullptr;
  for (const SyntheticProp& p : c.scene.props)
    if (p.name == c.prop) prop = &p;
  if (!prop) return NotFound("lag case " + c.name + ": no prop named " + c.prop);
  if (!(c.fps > 0) || c.frames < 1) return InvalidArgument("lag case " + c.name + ": no frames");

  SyntheticRig rig(SyntheticRigOptions{}, c.scene);
  std::vector<std::unique_ptr<Tracker>> trackers;
  for (const FilterOptions& f : filters) {
    TrackerOptions options = c.tracker;
    options.objects[static_cast<size_t>(object)].filter = f;
    CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<Tracker> t, Tracker::Create(options, rig.rig()));
    trackers.push_back(std::move(t));
  }
  // The object's frame in the prop's: a point object is its marker's centre.
  const Rigid3d prop_from_object =
      spec.kind == ObjectSpec::Kind::kPoint
          ? Rigid3d::Translation(prop->markers.empty() ? Eigen::Vector3d::Zero()
                                                       : prop->markers[0].position_in_prop)
          : Rigid3d();
  auto true_pose = [&](double t) { return prop->world_from_prop(t) * prop_from_object; };
  const bool six_dof = spec.kind != ObjectSpec::Kind::kPoint;

  std::vector<lag_detail::Accumulator> acc(filters.size());
  double in_view_since = -1;  // < 0: not in view
  for (int k = 0; k < c.frames; ++k) {
    const double t = k / c.fps;
    const GroundTruth truth = rig.Truth(t);
    bool in_view = true;
    for (const SyntheticMarker& m : prop->markers) {
      const MarkerTruth* mt = truth.FindMarker(m.name);
      int seen = 0;
      if (mt)
        for (const MarkerView& v : mt->views) seen += v.visible;
      in_view = in_view && seen >= 2;
    }
    if (!in_view) {
      in_view_since = -1;
    } else if (in_view_since < 0) {
      in_view_since = t;
    }
    const bool counts = in_view && t - in_view_since >= c.skip_s - 1e-9;
    const bool in_window = c.event_s >= 0 && t >= c.event_s - 1e-9 && t < c.event_s + c.window_s;

    const Rigid3d truth_pose = true_pose(t);
    const double h = 1e-4;
    const Rigid3d before = true_pose(t - h), after = true_pose(t + h);
    const Eigen::Vector3d v_true = (after.translation - before.translation) / (2 * h);
    const Eigen::Vector3d w_true =
        lag_detail::RotationVector(after.rotation * before.rotation.conjugate()) / (2 * h);

    const FrameSet set = RenderSet(rig, t, static_cast<uint64_t>(k));
    for (size_t i = 0; i < trackers.size(); ++i) {
      const PoseFrame frame = trackers[i]->Process(set);
      const ObjectPose& o = frame.objects[static_cast<size_t>(object)];
      lag_detail::Accumulator& a = acc[i];
      a.in_view += counts;
      if (in_window && o.tracked) {
        a.raw_win.Add((o.raw_world_from_object.translation - truth_pose.translation).norm());
        a.filt_win.Add((o.world_from_object.translation - truth_pose.translation).norm());
      }
      if (!counts || !o.tracked) {
        a.prev_valid = false;
        continue;
      }
      const Rigid3d& raw = o.raw_world_from_object;
      const Rigid3d& filt = o.world_from_object;
      const Eigen::Vector3d raw_e = raw.translation - truth_pose.translation;
      const Eigen::Vector3d filt_e = filt.translation - truth_pose.translation;
      a.raw_p.Add(raw_e.norm());
      a.filt_p.Add(filt_e.norm());
      a.v.Add((o.velocity_in_world - v_true).norm());
      if (v_true.norm() > 0.01) {
        a.raw_lag_p.Add(-raw_e.dot(v_true) / v_true.squaredNorm() * 1e3);
        a.filt_lag_p.Add(-filt_e.dot(v_true) / v_true.squaredNorm() * 1e3);
      }
      if (six_dof) {
        a.raw_q.Add(raw.rotation.angularDistance(truth_pose.rotation) * kDeg);
        a.filt_q.Add(filt.rotation.angularDistance(truth_pose.rotation) * kDeg);
        a.w.Add((o.angular_velocity_in_world - w_true).norm() * kDeg);
        if (w_true.norm() * kDeg > 1.0) {
          const Eigen::Vector3d raw_r =
              lag_detail::RotationVector(raw.rotation * truth_pose.rotation.conjugate());
          const Eigen::Vector3d filt_r =
              lag_detail::RotationVector(filt.rotation * truth_pose.rotation.conjugate());
          a.raw_lag_q.Add(-raw_r.dot(w_true) / w_true.squaredNorm() * 1e3);
          a.filt_lag_q.Add(-filt_r.dot(w_true) / w_true.squaredNorm() * 1e3);
        }
      }
      if (a.prev_valid) {
        const Eigen::Vector3d dt = truth_pose.translation - a.prev_true.translation;
        a.raw_jp.Add((raw.translation - a.prev_raw.translation - dt).norm());
        a.filt_jp.Add((filt.translation - a.prev_filt.translation - dt).norm());
        if (six_dof) {
          const Eigen::Quaterniond dq = truth_pose.rotation * a.prev_true.rotation.conjugate();
          a.raw_jq.Add((raw.rotation * a.prev_raw.rotation.conjugate()).angularDistance(dq) * kDeg);
          a.filt_jq.Add((filt.rotation * a.prev_filt.rotation.conjugate()).angularDistance(dq) *
                        kDeg);
        }
      }
      a.prev_valid = true;
      a.prev_raw = raw;
      a.prev_filt = filt;
      a.prev_true = truth_pose;
    }
  }

  std::vector<LagFigures> out;
  for (const lag_detail::Accumulator& a : acc) {
    LagFigures f;
    f.frames = c.frames;
    f.in_view = a.in_view;
    f.counted = a.raw_p.n;
    f.dof = six_dof ? 6 : 3;
    f.raw_position_rms_m = a.raw_p.rms();
    f.filtered_position_rms_m = a.filt_p.rms();
    f.raw_position_max_m = a.raw_p.max;
    f.filtered_position_max_m = a.filt_p.max;
    f.raw_orientation_rms_deg = a.raw_q.rms();
    f.filtered_orientation_rms_deg = a.filt_q.rms();
    f.raw_position_lag_ms = a.raw_lag_p.mean();
    f.filtered_position_lag_ms = a.filt_lag_p.mean();
    f.raw_orientation_lag_ms = a.raw_lag_q.mean();
    f.filtered_orientation_lag_ms = a.filt_lag_q.mean();
    f.velocity_rms_mps = a.v.rms();
    f.angular_velocity_rms_deg_s = a.w.rms();
    f.raw_jitter_m = a.raw_jp.rms();
    f.filtered_jitter_m = a.filt_jp.rms();
    f.raw_jitter_deg = a.raw_jq.rms();
    f.filtered_jitter_deg = a.filt_jq.rms();
    f.window_frames = a.raw_win.n;
    f.raw_window_peak_m = a.raw_win.max;
    f.filtered_window_peak_m = a.filt_win.max;
    f.raw_window_rms_m = a.raw_win.rms();
    f.filtered_window_rms_m = a.filt_win.rms();
    out.push_back(f);
  }
  return out;
}

// One filter.
inline Result<LagFigures> MeasureFilterLag(const LagCase& c, const FilterOptions& filter = {}) {
  CVBAR_ASSIGN_OR_RETURN(std::vector<LagFigures> f,
                         MeasureFilterLag(c, std::vector<FilterOptions>{filter}));
  return f[0];
}

}  // namespace cvbar::test
