#include "server/vision/tracker.h"

#include <algorithm>
#include <chrono>
#include <limits>
#include <optional>
#include <string>

#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Hints are dropped for objects not measured for this long: their predicted
// pixels are no better than a full search.
constexpr double kHintMaxAgeS = 0.5;

}  // namespace

const char* ObjectKindName(ObjectSpec::Kind kind) {
  switch (kind) {
    case ObjectSpec::Kind::kHead:
      return "head";
    case ObjectSpec::Kind::kRigid:
      return "rigid";
    case ObjectSpec::Kind::kPoint:
      return "point";
  }
  return "?";
}

Status TrackerOptions::Check() const {
  CVBAR_RETURN_IF_ERROR(front_end.Check());
  CVBAR_RETURN_IF_ERROR(correspondence.Check());
  CVBAR_RETURN_IF_ERROR(triangulation.Check());
  CVBAR_RETURN_IF_ERROR(rigid_body.Check());
  if (markers.empty()) return InvalidArgument("markers: at least one marker is needed");
  for (size_t i = 0; i < markers.size(); ++i) {
    const std::string where = "markers[" + std::to_string(i) + "]";
    if (markers[i].name.empty()) return InvalidArgument(where + ".name: must not be empty");
    for (size_t j = 0; j < i; ++j)
      if (markers[j].name == markers[i].name)
        return InvalidArgument(where + ".name: '" + markers[i].name + "' is defined twice");
    Status s = markers[i].colour.Check();
    if (!s.ok()) return InvalidArgument(where + ".colour: " + s.message());
  }
  if (objects.empty()) return InvalidArgument("objects: at least one object is needed");
  std::vector<int> used(markers.size(), -1);
  for (size_t i = 0; i < objects.size(); ++i) {
    const ObjectSpec& o = objects[i];
    const std::string where = "objects[" + std::to_string(i) + "]";
    if (o.name.empty()) return InvalidArgument(where + ".name: must not be empty");
    for (size_t j = 0; j < i; ++j)
      if (objects[j].name == o.name)
        return InvalidArgument(where + ".name: '" + o.name + "' is defined twice");
    if (o.markers.empty()) return InvalidArgument(where + ".markers: must not be empty");
    if (o.kind == ObjectSpec::Kind::kPoint && o.markers.size() != 1)
      return InvalidArgument(where + ".markers: a point object has exactly one marker");
    if (o.kind == ObjectSpec::Kind::kRigid && o.markers.size() < 3)
      return InvalidArgument(where + ".markers: a rigid body needs at least 3 markers");
    if (o.kind == ObjectSpec::Kind::kHead && o.markers.size() == 2)
      return InvalidArgument(where + ".markers: a head has 1 marker (3-DoF) or >= 3 (6-DoF)");
    const bool body = o.markers.size() >= 3;
    if (body && o.positions.size() != o.markers.size())
      return InvalidArgument(where + ".positions: need one position per marker (" +
                             std::to_string(o.markers.size()) + ")");
    for (size_t k = 0; k < o.markers.size(); ++k) {
      int found = -1;
      for (size_t m = 0; m < markers.size(); ++m)
        if (markers[m].name == o.markers[k]) found = static_cast<int>(m);
      if (found < 0)
        return InvalidArgument(where + ".markers[" + std::to_string(k) + "]: no marker named '" +
                               o.markers[k] + "'");
      if (used[found] >= 0)
        return InvalidArgument(where + ".markers[" + std::to_string(k) + "]: marker '" +
                               o.markers[k] + "' already belongs to objects[" +
                               std::to_string(used[found]) + "]");
      used[found] = static_cast<int>(i);
    }
    if (o.kind == ObjectSpec::Kind::kHead && !(o.ipd_m > 0.0 && o.ipd_m < 0.2))
      return InvalidArgument(where + ".ipd_m: must be in (0, 0.2) metres");
    Status s = o.filter.Check();
    if (!s.ok()) return InvalidArgument(where + "." + s.message());
  }
  return OkStatus();
}

struct Tracker::ObjectState {
  ObjectSpec spec;
  std::vector<int> markers;  // marker indices
  std::optional<RigidBodyFitter> fitter;
  PoseFilter filter;
  bool has_pose = false;
  int64_t t_measured_ns = 0;
  ObjectPose pose;                             // last published
  std::vector<Eigen::Vector3d> marker_points;  // last known marker centres
};

Tracker::Tracker(const TrackerOptions& options, const Rig& rig) : options_(options), rig_(rig) {}
Tracker::~Tracker() = default;

Result<std::unique_ptr<Tracker>> Tracker::Create(const TrackerOptions& options, const Rig& rig) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  if (rig.cameras.size() < 2) return InvalidArgument("rig: at least 2 cameras are needed");
  std::unique_ptr<Tracker> t(new Tracker(options, rig));

  // Colour classes: markers with equal colour ranges share one.
  for (const MarkerSpec& m : options.markers) {
    int cls = -1;
    for (size_t c = 0; c < t->colours_.size(); ++c) {
      if (t->colours_[c] == m.colour) cls = static_cast<int>(c);
    }
    if (cls < 0) {
      for (const MarkerColour& k : t->colours_)
        if (k.name == m.colour.name)
          return InvalidArgument("markers: '" + m.name + "': colour '" + m.colour.name +
                                 "' is defined twice with different ranges");
      cls = static_cast<int>(t->colours_.size());
      t->colours_.push_back(m.colour);
    }
    t->marker_colour_.push_back(cls);
  }
  std::vector<int> expected(t->colours_.size(), 0);
  for (int cls : t->marker_colour_) ++expected[cls];

  for (const CameraModel& cam : rig.cameras) {
    t->front_ends_.emplace_back(options.front_end, t->colours_, cam.width, cam.height);
    t->P_.push_back(cam.ProjectionMatrix());
  }
  t->hints_.resize(rig.cameras.size());
  t->blobs_.resize(rig.cameras.size());
  t->stats_.camera_missing_frames.assign(rig.cameras.size(), 0);
  t->stats_.camera_bad_size_frames.assign(rig.cameras.size(), 0);
  CVBAR_ASSIGN_OR_RETURN(CorrespondenceMatcher matcher,
                         CorrespondenceMatcher::Create(rig, expected, options.correspondence));
  t->matcher_ = std::make_unique<CorrespondenceMatcher>(std::move(matcher));

  for (const ObjectSpec& spec : options.objects) {
    // Bodies filter the centroid of their markers (see pose_filter.h).
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& p : spec.positions) centroid += p / spec.positions.size();
    ObjectState st{spec,  {}, std::nullopt, PoseFilter(spec.filter, centroid, spec.name),
                   false, 0,  {},           {}};
    for (const std::string& name : spec.markers)
      for (size_t m = 0; m < options.markers.size(); ++m)
        if (options.markers[m].name == name) st.markers.push_back(static_cast<int>(m));
    if (spec.markers.size() >= 3) {
      RigidBodyModel model;
      model.name = spec.name;
      for (size_t k = 0; k < st.markers.size(); ++k)
        model.markers.push_back({t->marker_colour_[st.markers[k]], spec.positions[k]});
      CVBAR_ASSIGN_OR_RETURN(RigidBodyFitter fitter,
                             RigidBodyFitter::Create(model, options.rigid_body));
      st.fitter = std::move(fitter);
    }
    st.pose.name = spec.name;
    st.pose.dof = st.fitter ? 6 : 3;
    st.marker_points.assign(st.markers.size(), Eigen::Vector3d::Zero());
    t->objects_.push_back(std::move(st));
  }
  return t;
}

void Tracker::UpdateHints(int64_t t_ns) {
  for (auto& h : hints_) h.clear();
  for (const ObjectState& o : objects_) {
    if (!o.has_pose) continue;
    const double dt = NsToSeconds(t_ns - o.t_measured_ns);
    if (dt > kHintMaxAgeS) continue;
    const Eigen::Vector3d shift = o.pose.velocity_in_world * std::max(dt, 0.0);
    for (const Eigen::Vector3d& p : o.marker_points) {
      const Eigen::Vector3d predicted = p + shift;
      for (size_t c = 0; c < rig_.cameras.size(); ++c) {
        Eigen::Vector2d px;
        if (rig_.cameras[c].Project(predicted, &px)) hints_[c].push_back(px);
      }
    }
  }
}

PoseFrame Tracker::Process(const FrameSet& frames) {
  const auto t_start = Clock::now();
  PoseFrame out;
  out.seq = frames.seq;
  out.t_capture_ns = frames.t_capture_ns;
  ++stats_.frames;
  UpdateHints(frames.t_capture_ns);

  stats_.motion_ms = stats_.colour_ms = stats_.blob_ms = 0;
  observations_.clear();
  const size_t n = std::min(frames.frames.size(), rig_.cameras.size());
  for (size_t c = 0; c < rig_.cameras.size(); ++c) {
    blobs_[c].clear();
    if (c >= n || !frames.frames[c].ok()) {
      ++stats_.camera_missing_frames[c];
      continue;
    }
    const CameraFrame& frame = frames.frames[c];
    if (!front_ends_[c].Accepts(frame.image)) {
      // Once per camera: a source that switched resolution would otherwise
      // log at the frame rate.
      if (stats_.camera_bad_size_frames[c]++ == 0) {
        const CameraModel& cam = rig_.cameras[c];
        const std::string from = frame.origin.empty() ? "" : " (" + frame.origin + ")";
        CVBAR_LOG(kWarn, "vision",
                  "camera '%s': frame %dx%d%s%s is not the rig's %dx%d BGR; skipping such frames "
                  "(counted in camera_bad_size_frames)",
                  cam.name.c_str(), frame.image.cols, frame.image.rows,
                  frame.image.type() == CV_8UC3 ? "" : " of another pixel type", from.c_str(),
                  cam.width, cam.height);
      }
      continue;
    }
    front_ends_[c].Process(frames.frames[c].image, hints_[c], &blobs_[c]);
    const FrontEndTimings& ft = front_ends_[c].timings();
    stats_.motion_ms += ft.motion_ms;
    stats_.colour_ms += ft.colour_ms;
    stats_.blob_ms += ft.blob_ms;
    for (const Blob& b : blobs_[c]) {
      observations_.push_back(
          {static_cast<int>(c), b.marker, rig_.cameras[c].UndistortPixel(b.centroid), b.area});
    }
  }
  stats_.blobs = static_cast<int>(observations_.size());

  auto t0 = Clock::now();
  const std::vector<MatchedMarker> matches = matcher_->Match(observations_);
  stats_.correspondence_ms = MsSince(t0);
  stats_.matches = static_cast<int>(matches.size());

  t0 = Clock::now();
  candidates_.clear();
  double rms_sum = 0;
  for (const MatchedMarker& m : matches) {
    view_P_.clear();
    view_px_.clear();
    for (const auto& [cam, px] : m.views) {
      view_P_.push_back(P_[cam]);
      view_px_.push_back(px);
    }
    const Triangulation tri = Triangulate(view_P_, view_px_, options_.triangulation);
    if (!tri.ok) continue;
    candidates_.push_back({m.marker, tri.point_in_world});
    rms_sum += tri.rms_reprojection_px;
  }
  stats_.triangulation_ms = MsSince(t0);
  stats_.points = static_cast<int>(candidates_.size());
  stats_.reprojection_rms_px = candidates_.empty() ? 0.0 : rms_sum / candidates_.size();

  t0 = Clock::now();
  SolveObjects(candidates_, frames.t_capture_ns, &out);
  stats_.objects_ms = MsSince(t0);
  stats_.total_ms = MsSince(t_start);
  return out;
}

void Tracker::SolveObjects(const std::vector<MarkerCandidate>& candidates, int64_t t_ns,
                           PoseFrame* out) {
  std::vector<bool> claimed(candidates.size(), false);
  std::vector<MarkerCandidate> free;
  std::vector<int> free_index;

  auto measure = [&](ObjectState& o, const Rigid3d& world_from_object, int dof) {
    o.pose.raw_world_from_object = world_from_object;
    Result<PoseSample> f = o.filter.Update(t_ns, world_from_object, dof);
    if (f.ok()) {
      o.pose.world_from_object = f->world_from_object;
      o.pose.velocity_in_world = f->velocity_in_world;
      o.pose.angular_velocity_in_world = f->angular_velocity_in_world;
    } else {  // a repeated timestamp: keep the measurement unfiltered
      o.pose.world_from_object = world_from_object;
    }
    o.pose.tracked = true;
    o.pose.stale_age_s = 0.0;
    o.has_pose = true;
    o.t_measured_ns = t_ns;
  };

  // Bodies first: their marker layout is the strongest evidence of identity.
  for (ObjectState& o : objects_) {
    if (!o.fitter) continue;
    free.clear();
    free_index.clear();
    for (size_t i = 0; i < candidates.size(); ++i) {
      if (claimed[i]) continue;
      free.push_back(candidates[i]);
      free_index.push_back(static_cast<int>(i));
    }
    Result<RigidBodyFit> fit = o.fitter->Fit(free);
    if (!fit.ok()) continue;
    for (size_t k = 0; k < fit->candidate_of_marker.size(); ++k) {
      const int c = fit->candidate_of_marker[k];
      if (c >= 0) claimed[free_index[c]] = true;
    }
    const Rigid3d& world_from_body = fit->world_from_body;
    for (size_t k = 0; k < o.marker_points.size(); ++k)
      o.marker_points[k] = world_from_body * o.spec.positions[k];
    measure(o, world_from_body, 6);
  }

  // Single-marker objects: the unclaimed candidate of their colour nearest to
  // the last position (the first one when nothing is known yet).
  for (ObjectState& o : objects_) {
    if (o.fitter) continue;
    const int cls = marker_colour_[o.markers[0]];
    int best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < candidates.size(); ++i) {
      if (claimed[i] || candidates[i].marker != cls) continue;
      const double d =
          o.has_pose ? (candidates[i].point_in_world - o.pose.raw_world_from_object.translation)
                           .squaredNorm()
                     : static_cast<double>(i);
      if (d < best_d) {
        best_d = d;
        best = static_cast<int>(i);
      }
    }
    if (best < 0) continue;
    claimed[best] = true;
    o.marker_points[0] = candidates[best].point_in_world;
    measure(o, Rigid3d::Translation(candidates[best].point_in_world), 3);
  }

  for (ObjectState& o : objects_) {
    if (o.has_pose && o.t_measured_ns != t_ns) {
      o.pose.tracked = false;
      o.pose.stale_age_s = NsToSeconds(t_ns - o.t_measured_ns);
    }
    ObjectPose pose = o.pose;
    if (!o.has_pose) {
      pose.tracked = false;
      pose.stale_age_s = -1.0;  // never measured
    }
    out->objects.push_back(pose);
  }
  // Heads also give their eyes, as points following the head.
  for (const ObjectState& o : objects_) {
    if (o.spec.kind != ObjectSpec::Kind::kHead) continue;
    const ObjectPose head = out->objects[&o - objects_.data()];  // a copy: push_back reallocates
    for (int side = 0; side < 2; ++side) {
      ObjectPose eye = head;
      eye.name = o.spec.name + (side == 0 ? ".left_eye" : ".right_eye");
      eye.dof = 3;
      const Eigen::Vector3d offset((side == 0 ? -0.5 : 0.5) * o.spec.ipd_m, 0, 0);
      // An eye is a point of the head: world_from_eye = world_from_head * head_from_eye.
      const Rigid3d head_from_eye = Rigid3d::Translation(offset);
      eye.world_from_object = head.world_from_object * head_from_eye;
      eye.raw_world_from_object = head.raw_world_from_object * head_from_eye;
      eye.velocity_in_world +=
          head.angular_velocity_in_world.cross(head.world_from_object.rotation * offset);
      out->objects.push_back(eye);
    }
  }
}

Result<TeachResult> Tracker::Teach(const FrameSet& frames, const TeachRequest& request) {
  if (request.camera < 0 || request.camera >= static_cast<int>(rig_.cameras.size()))
    return InvalidArgument("teach.camera: no camera " + std::to_string(request.camera));
  if (static_cast<size_t>(request.camera) >= frames.frames.size() ||
      !frames.frames[request.camera].ok())
    return FailedPrecondition("teach: camera " + std::to_string(request.camera) +
                              " has no frame yet");
  int marker = -1;
  for (size_t m = 0; m < options_.markers.size(); ++m)
    if (options_.markers[m].name == request.marker) marker = static_cast<int>(m);
  if (marker < 0) return NotFound("teach.marker: no marker named '" + request.marker + "'");
  const int cls = marker_colour_[marker];
  const cv::Rect rect(request.x, request.y, request.width, request.height);
  MarkerColour fitted;
  if (request.fitted) {
    fitted = MarkerColour{colours_[cls].name, request.hue_min, request.hue_max, request.sat_min,
                          request.val_min};
    if (Status s = fitted.Check(); !s.ok()) return InvalidArgument("teach: " + s.message());
  } else {
    CVBAR_ASSIGN_OR_RETURN(
        fitted, front_ends_[request.camera].Teach(frames.frames[request.camera].image, rect,
                                                  colours_[cls].name));
  }
  colours_[cls] = fitted;
  for (CameraFrontEnd& fe : front_ends_) fe.SetMarkers(colours_);
  for (size_t m = 0; m < options_.markers.size(); ++m)
    if (marker_colour_[m] == cls) options_.markers[m].colour = fitted;
  return TeachResult{request.marker, fitted.hue_min, fitted.hue_max, fitted.sat_min,
                     fitted.val_min};
}

std::vector<ObjectInfo> Tracker::Objects() const {
  std::vector<ObjectInfo> out;
  for (const ObjectState& o : objects_) {
    // Rigid bodies (fitted from >= 3 markers) describe their marker layout.
    out.push_back({o.spec.name, ObjectKindName(o.spec.kind), o.fitter ? 6 : 3,
                   o.fitter ? o.spec.positions : std::vector<Eigen::Vector3d>{}});
  }
  for (const ObjectState& o : objects_) {
    if (o.spec.kind != ObjectSpec::Kind::kHead) continue;
    out.push_back({o.spec.name + ".left_eye", "eye", 3});
    out.push_back({o.spec.name + ".right_eye", "eye", 3});
  }
  return out;
}

}  // namespace cvbar
