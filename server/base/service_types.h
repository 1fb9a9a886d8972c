// Plain types of the pose service's queries, shared by the daemon, the
// network layers and the clients. proto/cvbar.proto mirrors them on the wire.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "server/base/pose.h"

namespace cvbar {

// What a server says about itself when a client connects.
struct ServerInfo {
  uint32_t protocol_version = 1;
  std::string server_name;
  std::vector<std::string> capabilities;  // e.g. "pose-stream", "get-pose", "teach"
  double canvas_width_m = 0.0;            // the world frame's canvas, metres
  double canvas_height_m = 0.0;
  int64_t server_time_ns = 0;  // daemon CLOCK_MONOTONIC when it said Hello; 0: not sent
  bool udp_available = false;  // the server streams PoseFrames over UDP on request
  // The client must authenticate (Query.authenticate) before anything else;
  // set by the server (it has a token file), not by the PoseService.
  bool auth_required = false;
};

struct ObjectInfo {
  std::string name;
  std::string kind;  // "head", "point", "rigid"
  int dof = 3;
  // Rigid bodies: the marker positions in the object frame, metres, when the
  // service knows them (else empty).
  std::vector<Eigen::Vector3d> markers_in_object{};
};

// One node of the world model (scene graph).
struct WorldNode {
  std::string name;
  std::string kind;            // "real" (driven by tracking) or "virtual"
  std::string parent;          // empty for a child of the world root
  std::string tracked_object;  // real nodes: the tracked object driving it
  std::string mesh;            // virtual nodes
  std::string material;        // virtual nodes
  Rigid3d parent_from_node;
  // Resolved pose in the world, filled when the graph is queried.
  Rigid3d world_from_node;
};

struct WorldSnapshot {
  uint64_t version = 0;  // bumps when the graph changes
  std::vector<WorldNode> nodes;
};

// Daemon health, typed, as the daemon keeps it. It is flattened once, at the
// wire (proto/convert.h FlattenStats), into the named figures below.
struct CameraStats {
  double fps = 0;                 // camera.<i>.fps
  uint64_t frames_delivered = 0;  // camera.<i>.frames
  uint64_t frames_dropped = 0;    // camera.<i>.dropped
  uint64_t frames_missing = 0;    // camera.<i>.missing: frame sets it had no frame in
  uint64_t frames_bad_size = 0;   // camera.<i>.bad_size: frames not the rig's size, skipped
  bool connected = false;         // camera.<i>.connected
};

struct ObjectStats {
  std::string name;
  bool tracked = false;      // object.<name>.tracked
  double stale_age_s = 0.0;  // object.<name>.stale_age_s
};

struct PipelineStats {  // last frame set, ms; per-camera stages summed over cameras
  double motion_ms = 0, colour_ms = 0, blob_ms = 0;
  double correspondence_ms = 0, triangulation_ms = 0, objects_ms = 0, total_ms = 0;
};

struct ServerStats {
  uint64_t clients = 0;              // server.clients
  uint64_t frames_dropped = 0;       // server.frames_dropped (slow subscribers)
  uint64_t sessions_timed_out = 0;   // server.sessions_timed_out (stalled or silent peers)
  uint64_t sessions_rejected = 0;    // server.sessions_rejected (over max_clients, bad framing)
  uint64_t frames_rate_limited = 0;  // server.frames_rate_limited (replaced by a newer frame)
  uint64_t udp_datagrams = 0;        // server.udp_datagrams (PoseFrames sent over UDP)
  uint64_t auth_failures = 0;        // server.auth_failures (wrong tokens)
  uint64_t permission_denied = 0;    // server.permission_denied (read role asked for control)
  uint64_t publish_dropped = 0;      // server.publish_dropped (frames the io thread fell behind on)
  uint64_t world_dropped = 0;  // server.world_dropped (world snapshots replaced by a newer one
                               // before the io thread took them)
  // The UDP stream (server/net/pose_server.h): handshakes that proved an
  // endpoint (renewals included), and those refused (a nonce no session has,
  // from an address other than the session's TCP peer, before authentication);
  // streams sent back to TCP, by reason: ICMP unreachable, no renewal within
  // udp_lease_ms, the session's TCP writes waiting (counted once per stall;
  // datagrams resume when the writes drain).
  uint64_t udp_handshakes = 0;           // server.udp_handshakes
  uint64_t udp_handshakes_refused = 0;   // server.udp_handshakes_refused
  uint64_t udp_stopped_unreachable = 0;  // server.udp_stopped_unreachable
  uint64_t udp_stopped_lease = 0;        // server.udp_stopped_lease
  uint64_t udp_stopped_stalled = 0;      // server.udp_stopped_stalled
};

struct DaemonStats {
  uint64_t frames = 0;               // tracker.frames
  double rate_hz = 0.0;              // tracker.rate_hz
  double latency_ms = 0.0;           // tracker.latency_ms: capture -> publish, smoothed
  double reprojection_rms_px = 0.0;  // tracker.reprojection_rms_px
  int blobs = 0;                     // tracker.blobs
  int points = 0;                    // tracker.points
  uint64_t source_errors = 0;        // source.errors
  PipelineStats pipeline;            // pipeline.*_ms
  std::vector<CameraStats> cameras;
  std::vector<ObjectStats> objects;
  ServerStats server;
};

// Daemon health as it crosses the wire: named figures (rates in Hz, latencies
// in ms, counters), the names given beside DaemonStats' fields.
struct Stats {
  std::map<std::string, double> values;
};

// A tracking parameter that may be changed at run time (SetParameter).
// `key` is its path in the config file ("pipeline.motion.delta1"), `value`
// its text as the config file would spell it ("12", "0.5", "true").
struct Parameter {
  std::string key;
  std::string value;
  std::string help;  // one line: meaning, unit and range
};

// Teaching a marker's colour from pixels of one camera's latest frame.
struct TeachRequest {
  int camera = 0;
  int x = 0, y = 0, width = 1, height = 1;  // image rectangle, pixels
  std::string marker;
  // A colour box already fitted to that rectangle on the frame the operator
  // clicked (the console's preview): taught as it is, after the range checks
  // of MarkerColour, instead of fitting the newest frame, where a moving
  // marker may have left the rectangle. The console's only; not on the wire.
  bool fitted = false;
  double hue_min = 0, hue_max = 0, sat_min = 0, val_min = 0;  // OpenCV ranges (hue 0..180)
};

struct TeachResult {
  std::string marker;
  double hue_min = 0, hue_max = 0, sat_min = 0, val_min = 0;  // OpenCV ranges (hue 0..180)
};

// The frame lock's swap barrier (server/net/swap_barrier.h): "this member
// has finished `frame` of lock `group`; answer when `members` members have".
struct SwapBarrierRequest {
  std::string group;        // 1..64 printable ASCII characters
  uint64_t frame = 0;       // the lock schedule's frame index
  uint32_t members = 1;     // renderers in the group, 1..64
  int64_t deadline_ns = 0;  // daemon CLOCK_MONOTONIC; 0: 1 s from the daemon's now
};

// How a swap barrier released: `arrived` of the members had reported
// `frame`; complete when all had. release_ns: the daemon's clock at release.
struct SwapBarrierResult {
  uint64_t frame = 0;
  uint32_t arrived = 0;
  bool complete = false;
  int64_t release_ns = 0;
};

}  // namespace cvbar
