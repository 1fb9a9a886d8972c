// Tracker: the whole per-frame tracking pipeline, from one synchronised set of
// camera images to the poses of the configured objects.
//
//   per camera  motion filter -> colour filter (grey world) -> blob filter
//               (CameraFrontEnd; searches moving regions plus a window around
//               each marker's predicted pixel position)
//   all cameras undistort -> epipolar correspondence per colour class
//               -> triangulation (DLT + LM, outlier views rejected)
//   objects     rigid bodies and heads (Kabsch, one missing marker tolerated)
//               -> single-marker points -> per-object filter (One-Euro or
//               constant-velocity Kalman) -> PoseFrame
//
// Markers are named and carry a colour; markers that share a colour form one
// colour class, which is all the image front end can tell apart -- the
// geometry (epipolar lines, inter-marker distances, the last position) tells
// same-coloured markers apart. An object that is not found in a frame keeps
// its last pose, flagged stale with the age of its last measurement.
//
// Heads: a head object's frame has its origin midway between the eyes, x to
// the viewer's right, y up, z out of the back of the head (the viewer looks
// along -z); the eyes are at (-+ipd/2, 0, 0). A head with a single marker is a
// 3-DoF point whose eyes lie along the world x axis.
//
// Single-threaded: call Process() from one thread. Deterministic: the same
// frames give the same poses, bit for bit.
//
//   CVBAR_ASSIGN_OR_RETURN(auto tracker, Tracker::Create(options, rig));
//   while (auto set = source.Next(); set.ok()) {
//     PoseFrame poses = tracker->Process(*set);
//   }
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "server/base/pose.h"
#include "server/base/service_types.h"
#include "server/base/status.h"
#include "server/vision/camera.h"
#include "server/vision/camera_front_end.h"
#include "server/vision/correspondence.h"
#include "server/vision/frame.h"
#include "server/vision/pose_filter.h"
#include "server/vision/rigid_body.h"
#include "server/vision/triangulation.h"

namespace cvbar {

struct MarkerSpec {
  std::string name;     // unique: "head.red"
  MarkerColour colour;  // colour.name names the colour class ("red")
};

struct ObjectSpec {
  enum class Kind { kHead, kRigid, kPoint };
  std::string name;
  Kind kind = Kind::kPoint;
  std::vector<std::string> markers;  // marker names; point: exactly 1
  // Marker centres in the object frame, metres, one per marker (rigid and
  // head objects with >= 3 markers).
  std::vector<Eigen::Vector3d> positions;
  double ipd_m = 0.064;  // heads: eye distance
  FilterOptions filter;
};

const char* ObjectKindName(ObjectSpec::Kind kind);  // "head", "rigid", "point"

struct TrackerOptions {
  FrontEndOptions front_end;
  CorrespondenceOptions correspondence;
  TriangulationOptions triangulation;
  RigidBodyOptions rigid_body;
  std::vector<MarkerSpec> markers;
  std::vector<ObjectSpec> objects;

  // Names the first wrong field: "objects[0].markers[2]: no marker named 'x'".
  Status Check() const;
};

// Per-stage cost of the last frame and running figures.
struct TrackerStats {
  uint64_t frames = 0;
  double motion_ms = 0, colour_ms = 0, blob_ms = 0;  // summed over cameras
  double correspondence_ms = 0, triangulation_ms = 0, objects_ms = 0, total_ms = 0;
  int blobs = 0, matches = 0, points = 0;
  double reprojection_rms_px = 0;          // mean over this frame's triangulated markers
  std::vector<int> camera_missing_frames;  // frames a camera delivered nothing
  // Frames of another size (or type) than the rig's camera: skipped, counted
  // here, and warned about once per camera.
  std::vector<int> camera_bad_size_frames;
};

class Tracker {
 public:
  // Fails when the options do not Check(), the rig has fewer than 2 cameras,
  // or a rigid body's marker layout is degenerate.
  static Result<std::unique_ptr<Tracker>> Create(const TrackerOptions& options, const Rig& rig);
  ~Tracker();

  // Runs the pipeline on one frame set (frames[i] from rig camera i; empty
  // frames and frames of another size than the rig's camera are skipped and
  // counted, see TrackerStats). Poses are in the order of
  // options.objects, followed by "<head>.left_eye" and "<head>.right_eye"
  // (3-DoF points) for every head object.
  PoseFrame Process(const FrameSet& frames);

  // Fits the colour of `request.marker` from a rectangle of the camera's
  // image (or takes request's fitted box), replaces that marker's colour
  // class in every camera, and returns the fitted range.
  Result<TeachResult> Teach(const FrameSet& frames, const TeachRequest& request);

  std::vector<ObjectInfo> Objects() const;
  const TrackerStats& stats() const { return stats_; }
  // The triangulated markers of the last frame (colour class + point), for
  // reconstruction debugging.
  const std::vector<MarkerCandidate>& candidates() const { return candidates_; }
  // The last frame's blobs of one camera (raw, distorted centroids; empty
  // when it delivered nothing), for the console's camera views.
  const std::vector<Blob>& blobs(int camera) const { return blobs_[camera]; }
  // One camera's image front end (its motion mask, its grey-world gains).
  const CameraFrontEnd& front_end(int camera) const { return front_ends_[camera]; }
  // The colour classes (markers sharing a colour share a class).
  const std::vector<MarkerColour>& colours() const { return colours_; }
  const TrackerOptions& options() const { return options_; }
  const Rig& rig() const { return rig_; }

 private:
  struct ObjectState;
  Tracker(const TrackerOptions& options, const Rig& rig);
  void UpdateHints(int64_t t_ns);
  void SolveObjects(const std::vector<MarkerCandidate>& candidates, int64_t t_ns, PoseFrame* out);

  TrackerOptions options_;
  Rig rig_;
  std::vector<MarkerColour> colours_;  // colour classes
  std::vector<int> marker_colour_;     // marker index -> colour class
  std::vector<CameraFrontEnd> front_ends_;
  std::unique_ptr<CorrespondenceMatcher> matcher_;
  std::vector<Matrix34d> P_;
  std::vector<ObjectState> objects_;
  std::vector<std::vector<Eigen::Vector2d>> hints_;  // per camera
  TrackerStats stats_;
  // Scratch reused every frame.
  std::vector<std::vector<Blob>> blobs_;  // per camera
  std::vector<BlobObservation> observations_;
  std::vector<MarkerCandidate> candidates_;
  std::vector<Matrix34d> view_P_;
  std::vector<Eigen::Vector2d> view_px_;
};

}  // namespace cvbar
