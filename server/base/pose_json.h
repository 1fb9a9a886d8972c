// JSON text for poses: one object per line, as cvbar-pose prints and as
// cvbar-trackd --dump-poses writes. Field names follow the wire protocol.
//
//   {"name":"head","tracked":true,"stale_age_s":0.0,"dof":6,
//    "position":[x,y,z],"orientation":[w,x,y,z],"velocity":[vx,vy,vz]}
//   {"seq":N,"t_capture_ns":T,"t_publish_ns":T,"objects":[...]}
//
// Metres are printed with 6 decimals (micrometres), quaternions with 9.
#pragma once

#include <string>

#include "server/base/pose.h"

namespace cvbar {

// Escapes a string for a JSON string literal (quotes included).
std::string JsonString(const std::string& s);
std::string ObjectPoseJson(const ObjectPose& pose);
// with_publish_time=false leaves out t_publish_ns (offline dumps, where it
// would break bit-for-bit reproducibility).
std::string PoseFrameJson(const PoseFrame& frame, bool with_publish_time = true);

}  // namespace cvbar
