// The embedded default config: the YAML text cvbar-trackd runs on without
// --config, and the defaults under every config file (config.h).
#include "server/trackd/config.h"

namespace cvbar {

namespace {

const char kEmbeddedDefault[] = R"yaml(# cvbar-trackd configuration: the embedded default.
# The built-in synthetic stereo rig, a head wearing three markers and a wand.
name: cvbar-trackd
network:
  bind: 127.0.0.1
  port: 7700
  max_clients: 64
  hello_timeout_s: 5   # a client's first message must come within this
  write_timeout_s: 2   # a client whose writes stall this long is dropped
  udp_port: -1         # the UDP stream: -1 the TCP port's number, 0 any, > 0 exactly
  udp_lease_s: 5       # a client's UDP handshake holds this long
  udp_max_rate_hz: 2000  # datagrams per second per session, at most
  # token_file: tokens  # required unless bind is loopback (README: Security model)
canvas:            # the projection canvas, metres; the world frame's origin is its centre
  width_m: 0.6
  height_m: 0.45
source:
  kind: synthetic  # synthetic | images | video | v4l2 | recording | poses
  synthetic: {scenario: default}
  fps: 60
  realtime: true
calibration: ""    # rig file; empty: the source's own (the synthetic rig is exact)
markers:
  - {name: head.red, colour: red}
  - {name: head.green, colour: green}
  - {name: head.blue, colour: blue}
  - {name: wand.tip, colour: yellow}
objects:
  - name: head
    kind: head     # head | rigid | point
    markers: [head.red, head.green, head.blue]
    positions: [[-0.07, 0.05, -0.02], [0.07, 0.05, -0.02], [0.0, 0.09, -0.02]]
    ipd_m: 0.064
    filter: {kind: kalman}
  - name: wand
    kind: point
    markers: [wand.tip]
    filter: {kind: kalman}
world:
  - {name: viewer, kind: real, object: head}
  - {name: wand, kind: real, object: wand}
  - {name: probe, kind: virtual, parent: wand, mesh: probe.obj, material: steel,
     position: [0.0, 0.0, -0.1]}
pipeline:
  motion: {history_x: 4, still_y: 4, colour: true, delta1: 10, delta2: 24, subsample: 2}
  colour: {grey_world: true}
  blobs: {min_area: 12, min_roundness: 0.4}
  front_end: {use_motion_filter: true, window_px: 40}
  correspondence: {max_epipolar_px: 3.0}
  triangulation: {max_reprojection_px: 2.0}
  rigid_body: {max_rms_m: 0.004}
history_s: 2.0
max_extrapolation_s: 0.1
stats_interval_s: 5
)yaml";

}  // namespace

const std::string& EmbeddedDefaultConfigYaml() {
  static const std::string s = kEmbeddedDefault;
  return s;
}

}  // namespace cvbar
