#include "proto/convert.h"

#include <cmath>

namespace cvbar {

#define CVBAR_SAME_CODE(ours, wire)                                               \
  static_assert(static_cast<int>(StatusCode::ours) == static_cast<int>(v1::wire), \
                #ours " and " #wire " differ")
CVBAR_SAME_CODE(kOk, ERROR_CODE_OK);
CVBAR_SAME_CODE(kCancelled, ERROR_CODE_CANCELLED);
CVBAR_SAME_CODE(kUnknown, ERROR_CODE_UNKNOWN);
CVBAR_SAME_CODE(kInvalidArgument, ERROR_CODE_INVALID_ARGUMENT);
CVBAR_SAME_CODE(kDeadlineExceeded, ERROR_CODE_DEADLINE_EXCEEDED);
CVBAR_SAME_CODE(kNotFound, ERROR_CODE_NOT_FOUND);
CVBAR_SAME_CODE(kAlreadyExists, ERROR_CODE_ALREADY_EXISTS);
CVBAR_SAME_CODE(kPermissionDenied, ERROR_CODE_PERMISSION_DENIED);
CVBAR_SAME_CODE(kResourceExhausted, ERROR_CODE_RESOURCE_EXHAUSTED);
CVBAR_SAME_CODE(kFailedPrecondition, ERROR_CODE_FAILED_PRECONDITION);
CVBAR_SAME_CODE(kAborted, ERROR_CODE_ABORTED);
CVBAR_SAME_CODE(kOutOfRange, ERROR_CODE_OUT_OF_RANGE);
CVBAR_SAME_CODE(kUnimplemented, ERROR_CODE_UNIMPLEMENTED);
CVBAR_SAME_CODE(kInternal, ERROR_CODE_INTERNAL);
CVBAR_SAME_CODE(kUnavailable, ERROR_CODE_UNAVAILABLE);
CVBAR_SAME_CODE(kDataLoss, ERROR_CODE_DATA_LOSS);
CVBAR_SAME_CODE(kUnauthenticated, ERROR_CODE_UNAUTHENTICATED);
#undef CVBAR_SAME_CODE

v1::ErrorCode ToProto(StatusCode code) { return static_cast<v1::ErrorCode>(code); }

StatusCode FromProto(v1::ErrorCode code) {
  const int n = static_cast<int>(code);
  if (n < 0 || n > static_cast<int>(StatusCode::kUnauthenticated)) return StatusCode::kUnknown;
  return static_cast<StatusCode>(n);
}

void ToProto(const Status& status, v1::Error* out) {
  CVBAR_CHECK(!status.ok());
  out->set_code(ToProto(status.code()));
  out->set_message(status.message());
}

Status FromProto(const v1::Error& error) {
  StatusCode code = FromProto(error.code());
  if (code == StatusCode::kOk) code = StatusCode::kUnknown;
  std::string message = error.message();
  if (message.empty())
    message = "error without a message (wire code " +
              std::to_string(static_cast<int>(error.code())) + ")";
  return Status(code, std::move(message));
}

void ToProto(const Eigen::Vector3d& v, v1::Vec3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

Eigen::Vector3d FromProto(const v1::Vec3& v) { return Eigen::Vector3d(v.x(), v.y(), v.z()); }

void ToProto(const Eigen::Quaterniond& q, v1::Quat* out) {
  out->set_w(q.w());
  out->set_x(q.x());
  out->set_y(q.y());
  out->set_z(q.z());
}

Eigen::Quaterniond FromProto(const v1::Quat& q) {
  Eigen::Quaterniond r(q.w(), q.x(), q.y(), q.z());
  const double n = r.norm();
  if (!std::isfinite(n) || n < 1e-12) return Eigen::Quaterniond::Identity();
  r.coeffs() /= n;
  return r;
}

void ToProto(const ServerInfo& info, v1::Hello* out) {
  out->set_protocol_version(info.protocol_version);
  out->set_server_name(info.server_name);
  out->clear_capabilities();
  for (const auto& c : info.capabilities) out->add_capabilities(c);
  out->set_canvas_width_m(info.canvas_width_m);
  out->set_canvas_height_m(info.canvas_height_m);
  out->set_server_time_ns(info.server_time_ns);
  out->set_udp_available(info.udp_available);
  out->set_auth_required(info.auth_required);
}

ServerInfo FromProto(const v1::Hello& hello) {
  ServerInfo info;
  info.protocol_version = hello.protocol_version();
  info.server_name = hello.server_name();
  info.capabilities.assign(hello.capabilities().begin(), hello.capabilities().end());
  info.canvas_width_m = hello.canvas_width_m();
  info.canvas_height_m = hello.canvas_height_m();
  info.server_time_ns = hello.server_time_ns();
  info.udp_available = hello.udp_available();
  info.auth_required = hello.auth_required();
  return info;
}

void ToProto(const ObjectPose& pose, v1::ObjectPose* out) {
  out->set_name(pose.name);
  ToProto(pose.world_from_object.translation, out->mutable_position_in_world());
  ToProto(pose.world_from_object.rotation, out->mutable_world_from_object());
  ToProto(pose.velocity_in_world, out->mutable_velocity_in_world());
  ToProto(pose.raw_world_from_object.translation, out->mutable_raw_position_in_world());
  if (pose.dof == 6) {
    ToProto(pose.raw_world_from_object.rotation, out->mutable_raw_world_from_object());
    ToProto(pose.angular_velocity_in_world, out->mutable_angular_velocity_in_world());
  }
  out->set_tracked(pose.tracked);
  out->set_stale_age_s(pose.stale_age_s);
  out->set_dof(pose.dof);
}

ObjectPose FromProto(const v1::ObjectPose& pose) {
  ObjectPose p;
  p.name = pose.name();
  p.world_from_object.translation = FromProto(pose.position_in_world());
  p.world_from_object.rotation = pose.has_world_from_object() ? FromProto(pose.world_from_object())
                                                              : Eigen::Quaterniond::Identity();
  p.velocity_in_world = FromProto(pose.velocity_in_world());
  p.raw_world_from_object.translation = FromProto(pose.raw_position_in_world());
  // Older servers send no raw orientation: the filtered one stands in.
  p.raw_world_from_object.rotation = pose.has_raw_world_from_object()
                                         ? FromProto(pose.raw_world_from_object())
                                         : p.world_from_object.rotation;
  p.angular_velocity_in_world = FromProto(pose.angular_velocity_in_world());
  p.tracked = pose.tracked();
  p.stale_age_s = pose.stale_age_s();
  p.dof = pose.dof();
  return p;
}

void ToProto(const PoseFrame& frame, v1::PoseFrame* out) {
  out->set_seq(frame.seq);
  out->set_t_capture_ns(frame.t_capture_ns);
  out->set_t_receive_ns(frame.t_receive_ns);
  out->set_t_publish_ns(frame.t_publish_ns);
  out->clear_objects();
  out->mutable_objects()->Reserve(static_cast<int>(frame.objects.size()));
  for (const auto& o : frame.objects) ToProto(o, out->add_objects());
}

PoseFrame FromProto(const v1::PoseFrame& frame) {
  PoseFrame f;
  f.seq = frame.seq();
  f.t_capture_ns = frame.t_capture_ns();
  f.t_receive_ns = frame.t_receive_ns();
  f.t_publish_ns = frame.t_publish_ns();
  f.objects.reserve(frame.objects_size());
  for (const auto& o : frame.objects()) f.objects.push_back(FromProto(o));
  return f;
}

void ToProto(const ObjectInfo& info, v1::ObjectInfo* out) {
  out->set_name(info.name);
  out->set_kind(info.kind);
  out->set_dof(info.dof);
}

ObjectInfo FromProto(const v1::ObjectInfo& info) {
  ObjectInfo o;
  o.name = info.name();
  o.kind = info.kind();
  o.dof = info.dof();
  return o;
}

void ToProto(const std::vector<ObjectInfo>& objects, v1::ObjectList* out) {
  out->clear_objects();
  for (const auto& o : objects) ToProto(o, out->add_objects());
}

void ToProto(const ObjectInfo& info, uint32_t id, v1::ObjectDescription* out) {
  out->set_id(id);
  out->set_name(info.name);
  out->set_kind(info.kind);
  out->set_dof(info.dof);
  out->clear_markers_in_object();
  for (const auto& m : info.markers_in_object) ToProto(m, out->add_markers_in_object());
}

ObjectInfo FromProto(const v1::ObjectDescription& d) {
  ObjectInfo o;
  o.name = d.name();
  o.kind = d.kind();
  o.dof = d.dof();
  o.markers_in_object.reserve(d.markers_in_object_size());
  for (const auto& m : d.markers_in_object()) o.markers_in_object.push_back(FromProto(m));
  return o;
}

std::vector<ObjectInfo> FromProto(const v1::ObjectList& list) {
  std::vector<ObjectInfo> v;
  v.reserve(list.objects_size());
  for (const auto& o : list.objects()) v.push_back(FromProto(o));
  return v;
}

void ToProto(const Stats& stats, v1::Stats* out) {
  out->clear_values();
  auto& m = *out->mutable_values();
  for (const auto& [k, v] : stats.values) m[k] = v;
}

Stats FromProto(const v1::Stats& stats) {
  Stats s;
  for (const auto& [k, v] : stats.values()) s.values[k] = v;
  return s;
}

std::map<std::string, double> FlattenStats(const DaemonStats& s) {
  std::map<std::string, double> v;
  auto count = [](uint64_t n) { return static_cast<double>(n); };
  v["tracker.frames"] = count(s.frames);
  v["tracker.rate_hz"] = s.rate_hz;
  v["tracker.latency_ms"] = s.latency_ms;
  v["tracker.reprojection_rms_px"] = s.reprojection_rms_px;
  v["tracker.blobs"] = s.blobs;
  v["tracker.points"] = s.points;
  v["source.errors"] = count(s.source_errors);
  const PipelineStats& p = s.pipeline;
  v["pipeline.motion_ms"] = p.motion_ms;
  v["pipeline.colour_ms"] = p.colour_ms;
  v["pipeline.blob_ms"] = p.blob_ms;
  v["pipeline.correspondence_ms"] = p.correspondence_ms;
  v["pipeline.triangulation_ms"] = p.triangulation_ms;
  v["pipeline.objects_ms"] = p.objects_ms;
  v["pipeline.total_ms"] = p.total_ms;
  for (size_t i = 0; i < s.cameras.size(); ++i) {
    const CameraStats& c = s.cameras[i];
    const std::string k = "camera." + std::to_string(i) + ".";
    v[k + "fps"] = c.fps;
    v[k + "frames"] = count(c.frames_delivered);
    v[k + "dropped"] = count(c.frames_dropped);
    v[k + "missing"] = count(c.frames_missing);
    v[k + "bad_size"] = count(c.frames_bad_size);
    v[k + "connected"] = c.connected ? 1.0 : 0.0;
  }
  for (const ObjectStats& o : s.objects) {
    v["object." + o.name + ".tracked"] = o.tracked ? 1.0 : 0.0;
    v["object." + o.name + ".stale_age_s"] = o.stale_age_s;
  }
  v["server.clients"] = count(s.server.clients);
  v["server.frames_dropped"] = count(s.server.frames_dropped);
  v["server.sessions_timed_out"] = count(s.server.sessions_timed_out);
  v["server.sessions_rejected"] = count(s.server.sessions_rejected);
  v["server.frames_rate_limited"] = count(s.server.frames_rate_limited);
  v["server.udp_datagrams"] = count(s.server.udp_datagrams);
  v["server.auth_failures"] = count(s.server.auth_failures);
  v["server.permission_denied"] = count(s.server.permission_denied);
  v["server.publish_dropped"] = count(s.server.publish_dropped);
  v["server.world_dropped"] = count(s.server.world_dropped);
  v["server.udp_handshakes"] = count(s.server.udp_handshakes);
  v["server.udp_handshakes_refused"] = count(s.server.udp_handshakes_refused);
  v["server.udp_stopped_unreachable"] = count(s.server.udp_stopped_unreachable);
  v["server.udp_stopped_lease"] = count(s.server.udp_stopped_lease);
  v["server.udp_stopped_stalled"] = count(s.server.udp_stopped_stalled);
  return v;
}

void ToProto(const WorldNode& node, v1::WorldNode* out) {
  out->set_name(node.name);
  out->set_kind(node.kind);
  out->set_parent(node.parent);
  out->set_tracked_object(node.tracked_object);
  out->set_mesh(node.mesh);
  out->set_material(node.material);
  ToProto(node.parent_from_node.translation, out->mutable_position_in_parent());
  ToProto(node.parent_from_node.rotation, out->mutable_parent_from_node());
  ToProto(node.world_from_node.translation, out->mutable_position_in_world());
  ToProto(node.world_from_node.rotation, out->mutable_world_from_node());
}

WorldNode FromProto(const v1::WorldNode& node) {
  WorldNode n;
  n.name = node.name();
  n.kind = node.kind();
  n.parent = node.parent();
  n.tracked_object = node.tracked_object();
  n.mesh = node.mesh();
  n.material = node.material();
  n.parent_from_node =
      Rigid3d(FromProto(node.parent_from_node()), FromProto(node.position_in_parent()));
  n.world_from_node =
      Rigid3d(FromProto(node.world_from_node()), FromProto(node.position_in_world()));
  return n;
}

void ToProto(const WorldSnapshot& world, v1::WorldSnapshot* out) {
  out->set_version(world.version);
  out->clear_nodes();
  for (const auto& n : world.nodes) ToProto(n, out->add_nodes());
}

WorldSnapshot FromProto(const v1::WorldSnapshot& world) {
  WorldSnapshot w;
  w.version = world.version();
  w.nodes.reserve(world.nodes_size());
  for (const auto& n : world.nodes()) w.nodes.push_back(FromProto(n));
  return w;
}

void ToProto(const TeachRequest& request, v1::Query::Teach* out) {
  out->set_camera(request.camera);
  out->set_x(request.x);
  out->set_y(request.y);
  out->set_w(request.width);
  out->set_h(request.height);
  out->set_marker(request.marker);
}

TeachRequest FromProto(const v1::Query::Teach& teach) {
  TeachRequest r;
  r.camera = teach.camera();
  r.x = teach.x();
  r.y = teach.y();
  r.width = teach.w();
  r.height = teach.h();
  r.marker = teach.marker();
  return r;
}

void ToProto(const TeachResult& result, v1::TeachResult* out) {
  out->set_marker(result.marker);
  out->set_hue_min(result.hue_min);
  out->set_hue_max(result.hue_max);
  out->set_sat_min(result.sat_min);
  out->set_val_min(result.val_min);
}

TeachResult FromProto(const v1::TeachResult& result) {
  TeachResult r;
  r.marker = result.marker();
  r.hue_min = result.hue_min();
  r.hue_max = result.hue_max();
  r.sat_min = result.sat_min();
  r.val_min = result.val_min();
  return r;
}

void ToProto(const SwapBarrierRequest& request, v1::Query::SwapBarrier* out) {
  out->set_group(request.group);
  out->set_frame(request.frame);
  out->set_members(request.members);
  out->set_deadline_ns(request.deadline_ns);
}

SwapBarrierRequest FromProto(const v1::Query::SwapBarrier& barrier) {
  return {barrier.group(), barrier.frame(), barrier.members(), barrier.deadline_ns()};
}

void ToProto(const SwapBarrierResult& result, v1::SwapBarrierResult* out) {
  out->set_frame(result.frame);
  out->set_arrived(result.arrived);
  out->set_complete(result.complete);
  out->set_release_ns(result.release_ns);
}

SwapBarrierResult FromProto(const v1::SwapBarrierResult& result) {
  return {result.frame(), result.arrived(), result.complete(), result.release_ns()};
}

void ToProto(const Parameter& parameter, v1::Parameter* out) {
  out->set_key(parameter.key);
  out->set_value(parameter.value);
  out->set_help(parameter.help);
}

Parameter FromProto(const v1::Parameter& parameter) {
  return {parameter.key(), parameter.value(), parameter.help()};
}

void ToProto(const std::vector<Parameter>& parameters, v1::ParameterList* out) {
  out->clear_parameters();
  for (const Parameter& p : parameters) ToProto(p, out->add_parameters());
}

std::vector<Parameter> FromProto(const v1::ParameterList& list) {
  std::vector<Parameter> out;
  out.reserve(list.parameters_size());
  for (const v1::Parameter& p : list.parameters()) out.push_back(FromProto(p));
  return out;
}

}  // namespace cvbar
