#include "server/sim/synthetic_rig.h"

#include <cstdio>

#include "server/sim/room.h"

namespace cvbar {

namespace {

RoomOptions RoomOptionsOf(const SyntheticRigOptions& o) {
  RoomOptions r;
  r.textured = o.textured_background;
  r.flat_bgr = o.flat_background_bgr;
  r.seed = o.background_seed;
  return r;
}

RayCastOptions RayCastOptionsOf(const SyntheticRigOptions& o) {
  RayCastOptions r;
  r.blur_sigma_px = o.blur_sigma_px;
  r.noise_sigma = o.noise_sigma;
  r.marker_supersampling = o.marker_supersampling;
  r.body_supersampling = o.body_supersampling;
  r.ambient = o.ambient;
  r.light_towards_in_world = o.light_towards_in_world;
  r.seed = o.seed;
  return r;
}

}  // namespace

Status SyntheticRigOptions::Check() const {
  auto bad = [](const std::string& field, const std::string& why) {
    return InvalidArgument("synthetic." + field + ": " + why);
  };
  if (camera_count < 1) return bad("camera_count", "must be >= 1");
  if (width <= 0) return bad("width", "must be > 0");
  if (height <= 0) return bad("height", "must be > 0");
  if (!(focal_px > 0)) return bad("focal_px", "must be > 0");
  if (camera_centres_in_world.empty() && camera_count > 1 && !(baseline_m > 0))
    return bad("baseline_m", "must be > 0");
  if (!camera_centres_in_world.empty() &&
      static_cast<int>(camera_centres_in_world.size()) != camera_count)
    return bad("camera_centres_in_world", "must list camera_count centres");
  if (!(blur_sigma_px >= 0 && blur_sigma_px <= 10))
    return bad("blur_sigma_px", "must be in [0, 10]");
  if (!(noise_sigma >= 0 && noise_sigma <= 50)) return bad("noise_sigma", "must be in [0, 50]");
  if (marker_supersampling < 1 || marker_supersampling > 16)
    return bad("marker_supersampling", "must be in [1, 16]");
  if (body_supersampling < 1 || body_supersampling > 8)
    return bad("body_supersampling", "must be in [1, 8]");
  if (!(ambient >= 0 && ambient <= 1)) return bad("ambient", "must be in [0, 1]");
  if (!(light_towards_in_world.norm() > 0))
    return bad("light_towards_in_world", "must be non-zero");
  for (int i = 0; i < camera_count; ++i) {
    const Eigen::Vector3d c = camera_centres_in_world.empty()
                                  ? rig_centre_in_world
                                  : camera_centres_in_world[static_cast<size_t>(i)];
    const Eigen::Vector3d dir = look_at_in_world - c;
    if (dir.norm() < 1e-6 || dir.normalized().cross(Eigen::Vector3d::UnitY()).norm() < 1e-6)
      return bad("look_at_in_world",
                 "must differ from the camera centres and not be straight up/down");
  }
  return OkStatus();
}

const MarkerTruth* GroundTruth::FindMarker(const std::string& name) const {
  for (const auto& m : markers)
    if (m.name == name) return &m;
  return nullptr;
}

const PropTruth* GroundTruth::FindProp(const std::string& name) const {
  for (const auto& p : props)
    if (p.name == name) return &p;
  return nullptr;
}

Rig MakeSyntheticCameras(const SyntheticRigOptions& o) {
  Rig rig;
  for (int i = 0; i < o.camera_count; ++i) {
    Eigen::Vector3d centre;
    if (!o.camera_centres_in_world.empty()) {
      centre = o.camera_centres_in_world[static_cast<size_t>(i)];
    } else if (o.camera_count == 1) {
      centre = o.rig_centre_in_world;
    } else {
      const double x = -0.5 * o.baseline_m + o.baseline_m * i / (o.camera_count - 1);
      centre = o.rig_centre_in_world + Eigen::Vector3d(x, 0, 0);
    }
    std::string name =
        o.camera_count == 2 ? (i == 0 ? "left" : "right") : "cam" + std::to_string(i);
    rig.cameras.push_back(
        LookAtCamera(std::move(name), o.width, o.height, o.focal_px, centre, o.look_at_in_world));
  }
  return rig;
}

bool SphereOutlineCentre(const CameraModel& camera, const Eigen::Vector3d& centre_in_world,
                         double radius_m, Eigen::Vector2d* pixel) {
  const Eigen::Vector3d c = camera.camera_from_world * centre_in_world;
  const double D2 = c.squaredNorm(), R2 = radius_m * radius_m;
  if (D2 <= R2 || c.z() * c.z() <= R2) return false;  // inside, or not wholly in front
  // Tangent cone: u^T (c c^T - (D^2 - R^2) I) u = 0 on normalised image
  // coordinates u = (x, y, 1); the ellipse centre solves A2 x = -b.
  const Eigen::Matrix3d A = c * c.transpose() - (D2 - R2) * Eigen::Matrix3d::Identity();
  const Eigen::Vector2d n = -A.topLeftCorner<2, 2>().inverse() * A.block<2, 1>(0, 2);
  const Eigen::Vector3d h = camera.K * Eigen::Vector3d(n.x(), n.y(), 1.0);
  *pixel = h.head<2>() / h.z();
  return true;
}

SyntheticRig::SyntheticRig(SyntheticRigOptions options, SyntheticScene scene)
    : options_(std::move(options)), scene_(std::move(scene)) {
  const Status st = options_.Check();
  if (!st.ok()) std::fprintf(stderr, "SyntheticRig: %s\n", st.ToString().c_str());
  CVBAR_CHECK(st.ok());
  const Status sc = scene_.Check(options_.camera_count);
  if (!sc.ok()) std::fprintf(stderr, "SyntheticRig: %s\n", sc.ToString().c_str());
  CVBAR_CHECK(sc.ok());
  rig_ = MakeSyntheticCameras(options_);
  const RoomOptions room = RoomOptionsOf(options_);
  const RayCastOptions render = RayCastOptionsOf(options_);
  for (size_t c = 0; c < rig_.cameras.size(); ++c) {
    const CameraModel& cam = rig_.cameras[c];
    cameras_.emplace_back(cam, static_cast<int>(c), CachedRoom(cam, room), render);
  }
  pool_ = std::make_shared<OutputPool>();
  pool_->mats.resize(rig_.cameras.size());
}

Result<SyntheticRig> SyntheticRig::Create(SyntheticRigOptions options, SyntheticScene scene) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  CVBAR_RETURN_IF_ERROR(scene.Check(options.camera_count));
  return SyntheticRig(std::move(options), std::move(scene));
}

GroundTruth SyntheticRig::Truth(double t_s) const {
  const std::vector<Rigid3d> poses = scene_.PosesAt(t_s);
  GroundTruth gt;
  gt.t_s = t_s;
  for (size_t i = 0; i < scene_.props.size(); ++i) {
    const SyntheticProp& p = scene_.props[i];
    gt.props.push_back({p.name, poses[i]});
    if (p.is_head) {
      gt.has_head = true;
      gt.world_from_head = poses[i];
      gt.left_eye_in_world = gt.world_from_head * Eigen::Vector3d(-0.5 * scene_.ipd_m, 0, 0);
      gt.right_eye_in_world = gt.world_from_head * Eigen::Vector3d(0.5 * scene_.ipd_m, 0, 0);
    }
    for (const auto& m : p.markers) {
      MarkerTruth mt;
      mt.name = m.name;
      mt.prop = p.name;
      mt.centre_in_world = poses[i] * m.position_in_prop;
      mt.radius_m = m.radius_m;
      mt.colour_bgr = m.colour_bgr;
      gt.markers.push_back(std::move(mt));
    }
  }
  const size_t n_cam = rig_.cameras.size();
  for (auto& m : gt.markers) m.views.resize(n_cam);
  for (size_t c = 0; c < n_cam; ++c) {
    const CameraModel& cam = rig_.cameras[c];
    const std::vector<bool> clear = cameras_[c].ClearLinesOfSight(scene_, poses);
    const std::vector<PlacedCard> cards = cameras_[c].Cards(scene_, poses, t_s);
    for (size_t k = 0; k < gt.markers.size(); ++k) {
      MarkerView& view = gt.markers[k].views[c];
      view.in_front = (cam.camera_from_world * gt.markers[k].centre_in_world).z() > 1e-6;
      if (!view.in_front) continue;
      cam.Project(gt.markers[k].centre_in_world, &view.pixel);
      view.in_image = view.pixel.x() >= -0.5 && view.pixel.x() <= cam.width - 0.5 &&
                      view.pixel.y() >= -0.5 && view.pixel.y() <= cam.height - 0.5;
      view.visible = view.in_image && clear[k];
      for (const PlacedCard& r : cards) {
        if (view.pixel.x() >= r.x0 && view.pixel.x() <= r.x1 && view.pixel.y() >= r.y0 &&
            view.pixel.y() <= r.y1)
          view.visible = false;
      }
    }
  }
  return gt;
}

std::vector<cv::Mat> SyntheticRig::Render(double t_s, uint64_t frame_index) const {
  const std::vector<Rigid3d> poses = scene_.PosesAt(t_s);
  std::vector<cv::Mat> out;
  for (int c = 0; c < camera_count(); ++c) out.push_back(RenderWith(c, poses, t_s, frame_index));
  return out;
}

cv::Mat SyntheticRig::RenderCamera(int camera, double t_s, uint64_t frame_index) const {
  CVBAR_CHECK(camera >= 0 && camera < camera_count());
  return RenderWith(camera, scene_.PosesAt(t_s), t_s, frame_index);
}

cv::Mat SyntheticRig::RenderWith(int camera, const std::vector<Rigid3d>& world_from_props,
                                 double t_s, uint64_t frame_index) const {
  cv::Mat out = AcquireOutput(camera);
  cameras_[static_cast<size_t>(camera)].Render(scene_, world_from_props, t_s, frame_index, &out);
  return out;
}

cv::Mat SyntheticRig::AcquireOutput(int camera) const {
  // Reuse an image of this camera that no one holds any more: fresh ~1 MB
  // allocations every frame cost page faults (expensive on some hosts).
  const CameraModel& cam = rig_.cameras[static_cast<size_t>(camera)];
  std::lock_guard<std::mutex> lock(pool_->mu);
  auto& mats = pool_->mats[static_cast<size_t>(camera)];
  for (cv::Mat& m : mats) {
    if (m.u != nullptr && CV_XADD(&m.u->refcount, 0) == 1) return m;  // atomic read
  }
  cv::Mat m(cam.height, cam.width, CV_8UC3);
  if (mats.size() < 6) mats.push_back(m);
  return m;
}

}  // namespace cvbar
