// JSON text for poses: one object per line, as cvbar-pose prints and as
// cvbar-trackd --dump-poses writes. Field names follow the wire protocol.
//
//   {"name":"head","tracked":true,"stale_age_s":0.000000,"dof":6,
//    "position":[x,y,z],"orientation":[w,x,y,z],"velocity":[vx,vy,vz],
//    "raw_position":[x,y,z]}
//   {"seq":N,"t_capture_ns":T,"t_publish_ns":T,"objects":[...]}
//
// Metres and quaternion components are printed with 6 decimals.
#pragma once

#include <string>

#include "server/base/json.h"
#include "server/base/pose.h"

namespace cvbar {

void WriteObjectPoseJson(JsonWriter& w, const ObjectPose& pose);
// with_publish_time=false leaves out t_receive_ns and t_publish_ns (offline
// dumps, where host times would break bit-for-bit reproducibility).
void WritePoseFrameJson(JsonWriter& w, const PoseFrame& frame, bool with_publish_time = true);

std::string ObjectPoseJson(const ObjectPose& pose);
std::string PoseFrameJson(const PoseFrame& frame, bool with_publish_time = true);

}  // namespace cvbar
