#include "server/base/pose_json.h"

#include <cinttypes>
#include <cstdio>

namespace cvbar {

std::string JsonString(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\t':
        out += "\\t";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", c);
          out += buf;
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

std::string ObjectPoseJson(const ObjectPose& p) {
  char buf[512];
  const Eigen::Quaterniond& q = p.world_from_object;
  std::snprintf(buf, sizeof buf,
                "\"tracked\":%s,\"stale_age_s\":%.6f,\"dof\":%d,\"position\":[%.6f,%.6f,%.6f],"
                "\"orientation\":[%.9f,%.9f,%.9f,%.9f],\"velocity\":[%.6f,%.6f,%.6f]}",
                p.tracked ? "true" : "false", p.stale_age_s, p.dof, p.position_in_world.x(),
                p.position_in_world.y(), p.position_in_world.z(), q.w(), q.x(), q.y(), q.z(),
                p.velocity_in_world.x(), p.velocity_in_world.y(), p.velocity_in_world.z());
  return "{\"name\":" + JsonString(p.name) + "," + buf;
}

std::string PoseFrameJson(const PoseFrame& f, bool with_publish_time) {
  char buf[128];
  if (with_publish_time) {
    std::snprintf(buf, sizeof buf,
                  "{\"seq\":%" PRIu64 ",\"t_capture_ns\":%" PRId64 ",\"t_publish_ns\":%" PRId64
                  ",\"objects\":[",
                  f.seq, f.t_capture_ns, f.t_publish_ns);
  } else {
    std::snprintf(buf, sizeof buf,
                  "{\"seq\":%" PRIu64 ",\"t_capture_ns\":%" PRId64 ",\"objects\":[", f.seq,
                  f.t_capture_ns);
  }
  std::string out = buf;
  for (size_t i = 0; i < f.objects.size(); ++i) {
    if (i) out += ",";
    out += ObjectPoseJson(f.objects[i]);
  }
  return out + "]}";
}

}  // namespace cvbar
