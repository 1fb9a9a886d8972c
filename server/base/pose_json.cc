#include "server/base/pose_json.h"

namespace cvbar {

void WriteObjectPoseJson(JsonWriter& w, const ObjectPose& p) {
  w.BeginObject();
  w.Key("name").String(p.name);
  w.Key("tracked").Bool(p.tracked);
  w.Key("stale_age_s").Double(p.stale_age_s);
  w.Key("dof").Int(p.dof);
  w.Key("position").Vec3(p.world_from_object.translation);
  w.Key("orientation").Quat(p.world_from_object.rotation);
  w.Key("velocity").Vec3(p.velocity_in_world);
  w.Key("raw_position").Vec3(p.raw_world_from_object.translation);
  w.Key("raw_orientation").Quat(p.raw_world_from_object.rotation);
  w.Key("angular_velocity").Vec3(p.angular_velocity_in_world);
  w.EndObject();
}

void WritePoseFrameJson(JsonWriter& w, const PoseFrame& f, bool with_publish_time) {
  w.BeginObject();
  w.Key("seq").Uint(f.seq);
  w.Key("t_capture_ns").Int(f.t_capture_ns);
  if (with_publish_time) {
    w.Key("t_receive_ns").Int(f.t_receive_ns);
    w.Key("t_publish_ns").Int(f.t_publish_ns);
  }
  w.Key("objects").BeginArray();
  for (const ObjectPose& o : f.objects) WriteObjectPoseJson(w, o);
  w.EndArray().EndObject();
}

std::string ObjectPoseJson(const ObjectPose& pose) {
  JsonWriter w;
  WriteObjectPoseJson(w, pose);
  return w.str();
}

std::string PoseFrameJson(const PoseFrame& frame, bool with_publish_time) {
  JsonWriter w;
  WritePoseFrameJson(w, frame, with_publish_time);
  return w.str();
}

}  // namespace cvbar
