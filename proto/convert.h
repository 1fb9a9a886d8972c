// Conversions between the plain cvbar structs (server/base/pose.h,
// server/base/service_types.h, server/base/status.h) and their cvbar.v1 wire
// messages. Written once here and used by both network layers (PoseServer in
// server/net and PoseClient in client/pose), so the two sides cannot drift apart.
//
// ToProto(plain, &msg) overwrites every field of msg that the plain struct
// has. FromProto(msg) is total: absent sub-messages give the struct defaults
// (zero vectors, identity quaternions), quaternions are renormalised (a zero
// or non-finite one becomes identity) because the bytes came from another
// process, and unknown error codes map to StatusCode::kUnknown.
//
//   v1::Message m;
//   ToProto(frame, m.mutable_pose_frame());
//   PoseFrame back = FromProto(m.pose_frame());
#pragma once

#include <map>
#include <string>
#include <vector>

#include "proto/cvbar.pb.h"
#include "server/base/pose.h"
#include "server/base/service_types.h"
#include "server/base/status.h"

namespace cvbar {

// Status codes: numbers are identical (checked at compile time in convert.cc).
v1::ErrorCode ToProto(StatusCode code);
StatusCode FromProto(v1::ErrorCode code);  // unknown numbers -> kUnknown
// `status` must not be OK (a bug: CVBAR_CHECK).
void ToProto(const Status& status, v1::Error* out);
// Never OK: an Error carrying ERROR_CODE_OK or an unknown code becomes UNKNOWN.
Status FromProto(const v1::Error& error);

void ToProto(const Eigen::Vector3d& v, v1::Vec3* out);
Eigen::Vector3d FromProto(const v1::Vec3& v);
void ToProto(const Eigen::Quaterniond& q, v1::Quat* out);
Eigen::Quaterniond FromProto(const v1::Quat& q);  // unit; zero/non-finite -> identity

void ToProto(const ServerInfo& info, v1::Hello* out);
ServerInfo FromProto(const v1::Hello& hello);

void ToProto(const ObjectPose& pose, v1::ObjectPose* out);
ObjectPose FromProto(const v1::ObjectPose& pose);
void ToProto(const PoseFrame& frame, v1::PoseFrame* out);
PoseFrame FromProto(const v1::PoseFrame& frame);

void ToProto(const ObjectInfo& info, v1::ObjectInfo* out);
ObjectInfo FromProto(const v1::ObjectInfo& info);
void ToProto(const std::vector<ObjectInfo>& objects, v1::ObjectList* out);
std::vector<ObjectInfo> FromProto(const v1::ObjectList& list);
// ObjectDescriptions (by_id subscriptions): an ObjectInfo and the id frames use.
void ToProto(const ObjectInfo& info, uint32_t id, v1::ObjectDescription* out);
ObjectInfo FromProto(const v1::ObjectDescription& description);  // the id is the caller's

void ToProto(const Stats& stats, v1::Stats* out);
Stats FromProto(const v1::Stats& stats);
// The typed daemon health as the wire's named figures, once, here: the keys
// are those named beside DaemonStats' fields (server/base/service_types.h),
// e.g. "tracker.rate_hz", "pipeline.motion_ms", "camera.0.fps",
// "object.head.tracked", "server.clients". Counters and flags become doubles
// (flags 0 or 1).
std::map<std::string, double> FlattenStats(const DaemonStats& stats);

void ToProto(const WorldNode& node, v1::WorldNode* out);
WorldNode FromProto(const v1::WorldNode& node);
void ToProto(const WorldSnapshot& world, v1::WorldSnapshot* out);
WorldSnapshot FromProto(const v1::WorldSnapshot& world);

void ToProto(const TeachRequest& request, v1::Query::Teach* out);
TeachRequest FromProto(const v1::Query::Teach& teach);
void ToProto(const TeachResult& result, v1::TeachResult* out);
TeachResult FromProto(const v1::TeachResult& result);

void ToProto(const SwapBarrierRequest& request, v1::Query::SwapBarrier* out);
SwapBarrierRequest FromProto(const v1::Query::SwapBarrier& barrier);
void ToProto(const SwapBarrierResult& result, v1::SwapBarrierResult* out);
SwapBarrierResult FromProto(const v1::SwapBarrierResult& result);

void ToProto(const Parameter& parameter, v1::Parameter* out);
Parameter FromProto(const v1::Parameter& parameter);
void ToProto(const std::vector<Parameter>& parameters, v1::ParameterList* out);
std::vector<Parameter> FromProto(const v1::ParameterList& list);

}  // namespace cvbar
