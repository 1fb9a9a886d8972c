// The console's JSON views of the daemon: the info a page loads once
// (GET /api/info) and the state message pushed over the WebSocket.
#include <cmath>

#include "server/base/json.h"
#include "server/console/calib_desk.h"
#include "server/console/canvas_desk.h"
#include "server/console/console.h"

namespace cvbar {

namespace {

// A blob of the marker's colour class this close to where the marker
// projects is the one it was triangulated from.
constexpr double kReprojectionSearchPx = 8.0;

void WritePose(JsonWriter& w, const Rigid3d& world_from_x) {
  w.Key("position").Vec3(world_from_x.translation).Key("orientation").Quat(world_from_x.rotation);
}

void WriteColour(JsonWriter& w, const MarkerColour& c) {
  w.Key("hue_min").Double(c.hue_min, "%.2f").Key("hue_max").Double(c.hue_max, "%.2f");
  w.Key("sat_min").Double(c.sat_min, "%.2f").Key("val_min").Double(c.val_min, "%.2f");
}

}  // namespace

std::string Console::InfoJson(Role role) {
  JsonWriter w;
  w.BeginObject();
  w.Key("name").String(setup_.name).Key("role").String(RoleName(role));
  w.Key("source").String(setup_.source).Key("synthetic").Bool(setup_.synthetic);
  w.Key("cameras").BeginArray();
  for (size_t i = 0; i < setup_.rig.cameras.size(); ++i) {
    const CameraModel& c = setup_.rig.cameras[i];
    w.BeginObject().Key("index").Int(static_cast<int>(i)).Key("name").String(c.name);
    w.Key("width").Int(c.width).Key("height").Int(c.height);
    w.Key("device").String(i < setup_.devices.size() ? setup_.devices[i] : "");
    w.EndObject();
  }
  w.EndArray();
  std::shared_ptr<const ConsoleFrame> latest;
  {
    std::lock_guard<std::mutex> lock(state_mu_);
    latest = latest_;
  }
  w.Key("markers").BeginArray();
  if (latest) {
    for (const MarkerSpec& m : latest->marker_specs) {
      w.BeginObject().Key("name").String(m.name).Key("colour").String(m.colour.name);
      WriteColour(w, m.colour);
      w.EndObject();
    }
  }
  w.EndArray();
  w.Key("colours").BeginArray();
  if (latest)
    for (const MarkerColour& c : latest->colours) w.String(c.name);
  w.EndArray();
  w.Key("objects").BeginArray();
  for (const ObjectInfo& o : service_->ListObjects()) {
    w.BeginObject().Key("name").String(o.name).Key("kind").String(o.kind).Key("dof").Int(o.dof);
    w.EndObject();
  }
  w.EndArray();
  w.Key("canvas").BeginObject().Key("width_m").Number(setup_.canvas_width_m);
  w.Key("height_m").Number(setup_.canvas_height_m).EndObject();
  w.Key("rig").BeginArray();
  for (size_t i = 0; i < setup_.rig.cameras.size(); ++i) {
    const CameraModel& c = setup_.rig.cameras[i];
    w.BeginObject().Key("index").Int(static_cast<int>(i));
    WritePose(w, c.camera_from_world.Inverse());
    w.Key("fx").Number(c.K(0, 0)).Key("fy").Number(c.K(1, 1));
    w.Key("cx").Number(c.K(0, 2)).Key("cy").Number(c.K(1, 2));
    w.Key("width").Int(c.width).Key("height").Int(c.height).EndObject();
  }
  w.EndArray();
  w.Key("image_rate_hz").Number(options_.image_rate_hz);
  w.Key("state_rate_hz").Number(options_.state_rate_hz);
  w.EndObject();
  return w.str();
}

std::string Console::StateJson(const ConsoleFrame& frame) {
  const DaemonStats stats = service_->GetStats();
  const ConsoleServerStats server = server_->stats();
  JsonWriter w;
  w.BeginObject().Key("type").String("state");
  w.Key("seq").Uint(frame.seq).Key("t_capture_ns").Int(frame.t_capture_ns);

  w.Key("stats").BeginObject();
  w.Key("rate_hz").Number(stats.rate_hz).Key("latency_ms").Number(stats.latency_ms);
  w.Key("reprojection_rms_px").Number(stats.reprojection_rms_px);
  w.Key("blobs").Int(stats.blobs).Key("points").Int(stats.points);
  w.Key("source_errors").Uint(stats.source_errors);
  const PipelineStats& p = stats.pipeline;
  w.Key("pipeline").BeginObject();
  w.Key("motion_ms").Number(p.motion_ms).Key("colour_ms").Number(p.colour_ms);
  w.Key("blob_ms").Number(p.blob_ms).Key("correspondence_ms").Number(p.correspondence_ms);
  w.Key("triangulation_ms").Number(p.triangulation_ms).Key("objects_ms").Number(p.objects_ms);
  w.Key("total_ms").Number(p.total_ms).EndObject();
  w.Key("cameras").BeginArray();
  for (const CameraStats& c : stats.cameras) {
    w.BeginObject().Key("fps").Number(c.fps).Key("frames").Uint(c.frames_delivered);
    w.Key("dropped").Uint(c.frames_dropped).Key("missing").Uint(c.frames_missing);
    w.Key("bad_size").Uint(c.frames_bad_size).Key("connected").Bool(c.connected).EndObject();
  }
  w.EndArray();
  w.Key("clients").Uint(stats.server.clients);
  w.Key("console").BeginObject().Key("clients").Uint(server.ws_clients);
  w.Key("connections").Uint(server.connections);
  w.Key("images_per_s").Number(images_per_s_).Key("bytes_per_s").Number(bytes_per_s_);
  w.Key("ws_dropped").Uint(server.ws_dropped).Key("ws_replaced").Uint(server.ws_replaced);
  w.EndObject();
  w.EndObject();  // stats

  w.Key("objects").BeginArray();
  for (const ObjectPose& o : frame.poses.objects) {
    w.BeginObject().Key("name").String(o.name).Key("tracked").Bool(o.tracked);
    w.Key("stale_age_s").Double(o.stale_age_s, "%.3f").Key("dof").Int(o.dof);
    WritePose(w, o.world_from_object);
    w.Key("velocity").Vec3(o.velocity_in_world).EndObject();
  }
  w.EndArray();

  w.Key("markers").BeginArray();
  for (const MarkerCandidate& m : frame.markers) {
    w.BeginObject();
    w.Key("colour").String(
        m.marker < static_cast<int>(frame.colours.size()) ? frame.colours[m.marker].name : "");
    w.Key("position").Vec3(m.point_in_world);
    // Per camera: the distance from where the marker projects to the nearest
    // blob of its colour class; null where none is that close.
    w.Key("reprojection_px").BeginArray();
    for (size_t c = 0; c < setup_.rig.cameras.size() && c < frame.cameras.size(); ++c) {
      Eigen::Vector2d px;
      double best = kReprojectionSearchPx;
      if (setup_.rig.cameras[c].Project(m.point_in_world, &px)) {
        for (const Blob& b : frame.cameras[c].blobs)
          if (b.marker == m.marker) best = std::min(best, (b.centroid - px).norm());
      }
      if (best < kReprojectionSearchPx)
        w.Double(best, "%.3f");
      else
        w.Null();
    }
    w.EndArray().EndObject();
  }
  w.EndArray();

  w.Key("blobs").BeginArray();
  for (const CameraSample& cam : frame.cameras) {
    w.BeginArray();
    for (size_t i = 0; i < cam.blobs.size(); ++i) {
      const Blob& b = cam.blobs[i];
      w.BeginObject().Key("id").Int(static_cast<int>(i));
      w.Key("colour").String(b.marker >= 0 && b.marker < static_cast<int>(frame.colours.size())
                                 ? frame.colours[b.marker].name
                                 : "");
      w.Key("x").Double(b.centroid.x(), "%.2f").Key("y").Double(b.centroid.y(), "%.2f");
      w.Key("area").Double(b.area, "%.1f").EndObject();
    }
    w.EndArray();
  }
  w.EndArray();

  w.Key("calib").Raw(calib_->StateJson());
  w.Key("canvas").Raw(canvas_->StateJson());
  if (frame.truth) {
    w.Key("truth").BeginObject().Key("head").BeginObject();
    WritePose(w, frame.truth->world_from_head);
    w.EndObject();
    w.Key("left_eye").Vec3(frame.truth->left_eye).Key("right_eye").Vec3(frame.truth->right_eye);
    w.EndObject();
  }
  w.EndObject();
  return w.str();
}

}  // namespace cvbar
