#include "server/trackd/config.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>

#include "server/base/file_util.h"
#include "server/trackd/parameters.h"
#include "server/trackd/yaml_fields.h"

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

// Positions in metres. Tracking happens in a room: no world position is a
// kilometre from the canvas, and no marker layout of one body spans more
// than a few metres.
constexpr double kMaxWorldPositionM = 1000;
constexpr double kMaxLayoutPositionM = 10;

// [x, y, z], finite, every coordinate within +-max_abs_m.
Status ReadVec3(const YAML::Node& node, const std::string& where, double max_abs_m,
                Eigen::Vector3d* out) {
  if (!node.IsSequence() || node.size() != 3)
    return InvalidArgument(where + ": expected [x, y, z] in metres");
  try {
    *out = {node[0].as<double>(), node[1].as<double>(), node[2].as<double>()};
  } catch (const YAML::Exception&) {
    return InvalidArgument(where + ": expected numbers");
  }
  if (!(out->array().abs() <= max_abs_m).all()) {  // NaN fails too
    const std::string m = std::to_string(static_cast<int>(max_abs_m));
    return InvalidArgument(where + ": each coordinate must be in [-" + m + ", " + m + "] m");
  }
  return OkStatus();
}

// {R: [9 numbers, row-major rotation], t: [x, y, z] metres}.
Status ParsePose(const YAML::Node& node, const std::string& where, Rigid3d* out) {
  YamlFields f(node, where);
  CVBAR_RETURN_IF_ERROR(f.ok());
  const YAML::Node r = f.Node("R");
  if (!r || !r.IsSequence() || r.size() != 9)
    return InvalidArgument(where + ".R: expected 9 numbers (a row-major rotation matrix)");
  Eigen::Matrix3d R;
  try {
    for (int i = 0; i < 9; ++i) R(i / 3, i % 3) = r[i].as<double>();
  } catch (const YAML::Exception&) {
    return InvalidArgument(where + ".R: expected numbers");
  }
  if (!R.allFinite() || !(R * R.transpose()).isApprox(Eigen::Matrix3d::Identity(), 1e-6) ||
      R.determinant() < 0)
    return InvalidArgument(where + ".R: not a rotation matrix (orthonormal, determinant +1)");
  Eigen::Vector3d t;
  if (!f.Node("t")) return InvalidArgument(where + ".t: missing");
  CVBAR_RETURN_IF_ERROR(ReadVec3(f.Node("t"), where + ".t", kMaxWorldPositionM, &t));
  CVBAR_RETURN_IF_ERROR(f.NoOthers());
  *out = Rigid3d::FromMatrix(R, t);
  return OkStatus();
}

// The pipeline stages and the pose filter are read through the option table
// (server/trackd/parameters.h), which also holds their ranges.
template <typename Options>
Status ParseOptions(const YamlFields& f, Options* o) {
  CVBAR_RETURN_IF_ERROR(ReadOptionFields(f, o));
  return f.NoOthers();
}

Status ParseFilter(const YamlFields& f, FilterOptions* o) {
  std::string kind = "kalman";
  CVBAR_RETURN_IF_ERROR(f.Get("kind", &kind));
  if (!ParseFilterKind(kind, &o->kind))
    return InvalidArgument(f.Where("kind") + ": must be none, one_euro or kalman, not '" + kind +
                           "'");
  return ParseOptions(f, o);
}

// 127.0.0.0/8 or ::1 (also v4-mapped); anything else, names included, is not.
bool IsLoopbackAddress(const std::string& address) {
  in_addr v4{};
  if (::inet_pton(AF_INET, address.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (::inet_pton(AF_INET6, address.c_str(), &v6) != 1) return false;
  if (IN6_IS_ADDR_LOOPBACK(&v6)) return true;
  return IN6_IS_ADDR_V4MAPPED(&v6) && v6.s6_addr[12] == 127;
}

std::string Resolve(const std::string& base_dir, const std::string& p) {
  if (p.empty() || std::filesystem::path(p).is_absolute()) return p;
  return (std::filesystem::path(base_dir) / p).lexically_normal().string();
}

Status ParseSource(const YamlFields& f, const std::string& base_dir, SourceConfig* c) {
  CVBAR_RETURN_IF_ERROR(f.Get("kind", &c->kind));
  CVBAR_RETURN_IF_ERROR(ReadOptionFields(f, c));  // fps, realtime, start_index, objects
  CVBAR_RETURN_IF_ERROR(f.Get("timestamps", &c->timestamps_path));
  c->timestamps_path = Resolve(base_dir, c->timestamps_path);
  CVBAR_RETURN_IF_ERROR(f.Get("path", &c->recording.path));
  c->recording.path = Resolve(base_dir, c->recording.path);
  if (f.Has("cameras")) {
    const YAML::Node cams = f.Node("cameras");
    if (!cams.IsSequence()) return InvalidArgument(f.Where("cameras") + ": expected a list");
    c->cameras.clear();
    for (size_t i = 0; i < cams.size(); ++i) {
      YamlFields cf(cams[i], f.Where("cameras[" + std::to_string(i) + "]"));
      SourceCameraConfig cam;
      CVBAR_RETURN_IF_ERROR(cf.Get("name", &cam.name));
      CVBAR_RETURN_IF_ERROR(cf.Get("pattern", &cam.pattern));
      CVBAR_RETURN_IF_ERROR(cf.Get("path", &cam.path));
      CVBAR_RETURN_IF_ERROR(cf.Get("device", &cam.device));
      CVBAR_RETURN_IF_ERROR(cf.NoOthers());
      cam.pattern = Resolve(base_dir, cam.pattern);
      cam.path = Resolve(base_dir, cam.path);
      c->cameras.push_back(cam);
    }
  }
  {
    YamlFields s(f.Node("synthetic"), f.Where("synthetic"));
    SyntheticSourceConfig& o = c->synthetic;
    CVBAR_RETURN_IF_ERROR(s.Get("scenario", &o.scenario));
    CVBAR_RETURN_IF_ERROR(s.Get("seed", &o.seed));  // any 64-bit value
    CVBAR_RETURN_IF_ERROR(ReadOptionFields(s, &o));
    CVBAR_RETURN_IF_ERROR(s.NoOthers());
  }
  {
    YamlFields v(f.Node("v4l2"), f.Where("v4l2"));
    V4l2SourceConfig& o = c->v4l2;
    CVBAR_RETURN_IF_ERROR(v.Get("pixel_format", &o.pixel_format));
    CVBAR_RETURN_IF_ERROR(ReadOptionFields(v, &o));
    CVBAR_RETURN_IF_ERROR(v.NoOthers());
  }
  return f.NoOthers();
}

// A stage's Check() names its own fields ("motion.still_y"); in the file
// they live below "pipeline.".
Status PipelineError(const Status& s) {
  return s.ok() ? s : InvalidArgument("pipeline." + s.message());
}

// Only reads: the checks (ranges, then each stage's Check()) run on the
// whole TrackerOptions in CheckTrackerOptions, as for SetParameter.
Status ParsePipeline(const YamlFields& f, TrackerOptions* t) {
  CVBAR_RETURN_IF_ERROR(f.ok());
  FrontEndOptions& fe = t->front_end;
  auto section = [&f](const char* key) { return YamlFields(f.Node(key), f.Where(key)); };
  CVBAR_RETURN_IF_ERROR(ParseOptions(section("motion"), &fe.motion));
  CVBAR_RETURN_IF_ERROR(ParseOptions(section("colour"), &fe.colour));
  CVBAR_RETURN_IF_ERROR(ParseOptions(section("blobs"), &fe.blobs));
  CVBAR_RETURN_IF_ERROR(ParseOptions(section("front_end"), &fe));
  CVBAR_RETURN_IF_ERROR(ParseOptions(section("correspondence"), &t->correspondence));
  CVBAR_RETURN_IF_ERROR(ParseOptions(section("triangulation"), &t->triangulation));
  CVBAR_RETURN_IF_ERROR(ParseOptions(section("rigid_body"), &t->rigid_body));
  return f.NoOthers();
}

// A marker's colour: a preset name, a preset refined by explicit fields, or
// explicit fields alone (the class is then named after the marker).
Status ParseMarker(const YamlFields& f, MarkerSpec* m) {
  CVBAR_RETURN_IF_ERROR(f.Require("name", &m->name));
  std::string preset;
  CVBAR_RETURN_IF_ERROR(f.Get("colour", &preset));
  if (!preset.empty()) {
    Result<MarkerColour> c = NamedMarkerColour(preset);
    if (!c.ok()) {
      std::string names;
      for (const auto& n : MarkerColourNames()) names += (names.empty() ? "" : ", ") + n;
      return InvalidArgument(f.Where("colour") + ": unknown colour '" + preset +
                             "' (presets: " + names + "; or give hue, sat_min, val_min)");
    }
    m->colour = *c;
  } else {
    if (!f.Has("hue")) return InvalidArgument(f.Where("colour") + ": give a colour or a hue range");
    m->colour = MarkerColour{};
    m->colour.name = m->name;
  }
  if (f.Has("hue")) {
    std::vector<double> hue;
    CVBAR_RETURN_IF_ERROR(f.Get("hue", &hue));
    if (hue.size() != 2) return InvalidArgument(f.Where("hue") + ": expected [hue_min, hue_max]");
    m->colour.hue_min = hue[0];
    m->colour.hue_max = hue[1];
  }
  CVBAR_RETURN_IF_ERROR(f.Get("sat_min", &m->colour.sat_min));
  CVBAR_RETURN_IF_ERROR(f.Get("val_min", &m->colour.val_min));
  CVBAR_RETURN_IF_ERROR(f.NoOthers());
  Status s = m->colour.Check();
  if (!s.ok()) return InvalidArgument(f.Where("colour") + ": " + s.message());
  return OkStatus();
}

Status ParseObject(const YamlFields& f, ObjectSpec* o) {
  CVBAR_RETURN_IF_ERROR(f.Require("name", &o->name));
  std::string kind = "point";
  CVBAR_RETURN_IF_ERROR(f.Get("kind", &kind));
  if (kind == "head")
    o->kind = ObjectSpec::Kind::kHead;
  else if (kind == "rigid")
    o->kind = ObjectSpec::Kind::kRigid;
  else if (kind == "point")
    o->kind = ObjectSpec::Kind::kPoint;
  else
    return InvalidArgument(f.Where("kind") + ": must be head, rigid or point, not '" + kind + "'");
  CVBAR_RETURN_IF_ERROR(f.Require("markers", &o->markers));
  if (f.Has("positions")) {
    const YAML::Node p = f.Node("positions");
    if (!p.IsSequence()) return InvalidArgument(f.Where("positions") + ": expected a list");
    o->positions.clear();
    for (size_t i = 0; i < p.size(); ++i) {
      Eigen::Vector3d v;
      CVBAR_RETURN_IF_ERROR(
          ReadVec3(p[i], f.Where("positions[" + std::to_string(i) + "]"), kMaxLayoutPositionM, &v));
      o->positions.push_back(v);
    }
  }
  CVBAR_RETURN_IF_ERROR(f.Get("ipd_m", &o->ipd_m));
  CVBAR_RETURN_IF_ERROR(ParseFilter(YamlFields(f.Node("filter"), f.Where("filter")), &o->filter));
  return f.NoOthers();
}

Status ParseWorldNode(const YamlFields& f, WorldNode* n) {
  CVBAR_RETURN_IF_ERROR(f.Require("name", &n->name));
  CVBAR_RETURN_IF_ERROR(f.Require("kind", &n->kind));
  CVBAR_RETURN_IF_ERROR(f.Get("parent", &n->parent));
  CVBAR_RETURN_IF_ERROR(f.Get("object", &n->tracked_object));
  CVBAR_RETURN_IF_ERROR(f.Get("mesh", &n->mesh));
  CVBAR_RETURN_IF_ERROR(f.Get("material", &n->material));
  if (f.Has("position"))
    CVBAR_RETURN_IF_ERROR(ReadVec3(f.Node("position"), f.Where("position"), kMaxWorldPositionM,
                                   &n->parent_from_node.translation));
  if (f.Has("orientation")) {
    std::vector<double> q;
    CVBAR_RETURN_IF_ERROR(f.Get("orientation", &q));
    if (q.size() != 4 || !Eigen::Vector4d(q[0], q[1], q[2], q[3]).allFinite() ||
        Eigen::Vector4d(q[0], q[1], q[2], q[3]).norm() < 1e-9)
      return InvalidArgument(f.Where("orientation") + ": expected a quaternion [w, x, y, z]");
    n->parent_from_node.rotation = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized();
  }
  return f.NoOthers();
}

template <typename T, typename Fn>
Status ParseList(const YamlFields& parent, const char* key, std::vector<T>* out, Fn parse) {
  if (!parent.Has(key)) return OkStatus();
  const YAML::Node list = parent.Node(key);
  if (!list.IsSequence()) return InvalidArgument(parent.Where(key) + ": expected a list");
  out->clear();
  for (size_t i = 0; i < list.size(); ++i) {
    T item;
    CVBAR_RETURN_IF_ERROR(
        parse(YamlFields(list[i], parent.Where(std::string(key) + "[" + std::to_string(i) + "]")),
              &item));
    out->push_back(std::move(item));
  }
  return OkStatus();
}

Status ParseRoot(const YAML::Node& root, const std::string& base_dir, DaemonConfig* c) {
  YamlFields f(root, "");
  CVBAR_RETURN_IF_ERROR(f.ok());
  // name, calibration, history_s, max_extrapolation_s, stats_interval_s
  CVBAR_RETURN_IF_ERROR(ReadOptionFields(f, c));
  c->calibration = Resolve(base_dir, c->calibration);
  {
    YamlFields n(f.Node("network"), "network");
    CVBAR_RETURN_IF_ERROR(ReadOptionFields(n, &c->network));
    c->network.token_file = Resolve(base_dir, c->network.token_file);
    CVBAR_RETURN_IF_ERROR(n.NoOthers());
  }
  {
    YamlFields n(f.Node("canvas"), "canvas");
    CVBAR_RETURN_IF_ERROR(ReadOptionFields(n, &c->canvas));
    CVBAR_RETURN_IF_ERROR(n.NoOthers());
  }
  CVBAR_RETURN_IF_ERROR(ParseSource(YamlFields(f.Node("source"), "source"), base_dir, &c->source));
  if (f.Has("calibration_canvas_from_camera1")) {
    Rigid3d pose;
    CVBAR_RETURN_IF_ERROR(ParsePose(f.Node("calibration_canvas_from_camera1"),
                                    "calibration_canvas_from_camera1", &pose));
    if (c->calibration.empty())
      return InvalidArgument("calibration_canvas_from_camera1: needs calibration: a stereo file");
    c->calibration_canvas_from_camera1 = pose;
  }
  CVBAR_RETURN_IF_ERROR(ParseList(f, "markers", &c->tracker.markers, ParseMarker));
  CVBAR_RETURN_IF_ERROR(ParseList(f, "objects", &c->tracker.objects, ParseObject));
  CVBAR_RETURN_IF_ERROR(ParseList(f, "world", &c->world, ParseWorldNode));
  CVBAR_RETURN_IF_ERROR(ParsePipeline(YamlFields(f.Node("pipeline"), "pipeline"), &c->tracker));
  CVBAR_RETURN_IF_ERROR(f.NoOthers());

  CVBAR_RETURN_IF_ERROR(CheckOptionFields("", *c));
  CVBAR_RETURN_IF_ERROR(c->network.Check());
  CVBAR_RETURN_IF_ERROR(c->canvas.Check());
  CVBAR_RETURN_IF_ERROR(c->source.Check());
  CVBAR_RETURN_IF_ERROR(CheckTrackerOptions(c->tracker));
  for (size_t i = 0; i < c->world.size(); ++i) {
    const WorldNode& n = c->world[i];
    if (n.tracked_object.empty()) continue;
    bool known = false;
    for (const ObjectSpec& o : c->tracker.objects) known |= o.name == n.tracked_object;
    if (!known)
      return InvalidArgument("world[" + std::to_string(i) + "].object: no object named '" +
                             n.tracked_object + "'");
  }
  return OkStatus();
}

}  // namespace

Result<Rig> LoadCalibrationRig(const DaemonConfig& c) {
  if (!IsOpenCvFileStorage(c.calibration)) {
    if (c.calibration_canvas_from_camera1)
      return InvalidArgument(c.path +
                             ": calibration_canvas_from_camera1: only for an OpenCV stereo file, "
                             "but " +
                             c.calibration + " is a rig file");
    return LoadRig(c.calibration);
  }
  Result<OpenCvStereoFile> stereo = LoadOpenCvStereo(c.calibration);
  if (!stereo.ok()) return stereo.status();
  StereoRigOptions o;
  if (c.source.cameras.size() == 2 && !c.source.cameras[0].name.empty() &&
      !c.source.cameras[1].name.empty())
    o.names = {c.source.cameras[0].name, c.source.cameras[1].name};
  if (c.calibration_canvas_from_camera1) o.world_from_camera1 = *c.calibration_canvas_from_camera1;
  Result<Rig> rig = RigFromStereoFile(*stereo, o);
  if (!rig.ok()) return Status(rig.status().code(), c.calibration + ": " + rig.status().message());
  return rig;
}

Status CheckTrackerOptions(const TrackerOptions& t) {
  CVBAR_RETURN_IF_ERROR(CheckTrackerRanges(t));
  CVBAR_RETURN_IF_ERROR(PipelineError(t.front_end.Check()));
  CVBAR_RETURN_IF_ERROR(PipelineError(t.correspondence.Check()));
  CVBAR_RETURN_IF_ERROR(PipelineError(t.triangulation.Check()));
  CVBAR_RETURN_IF_ERROR(PipelineError(t.rigid_body.Check()));
  return t.Check();
}

// One row per option, laid out as in server/trackd/parameters.cc.
// clang-format off
template <>
const std::vector<OptionField<NetworkOptions>>& OptionFieldsOf() {
  using O = NetworkOptions;
  static const std::vector<OptionField<O>> f = {
      {"bind", &O::bind_address, kText, kFileOnly,
       "listening address, TCP and UDP (not empty; --bind)"},
      {"port", &O::port, {0, 65535, ""}, kFileOnly, "TCP port (0: any free port; --port)"},
      // Each client is a socket, a send queue and a slot in every fan-out.
      {"max_clients", &O::max_clients, {1, 4096, "clients"}, kFileOnly, "client limit"},
      // The server counts milliseconds; an hour is no longer a handshake or
      // a stall.
      {"hello_timeout_s", &O::hello_timeout_s, {1e-3, 3600, "s"}, kFileOnly,
       "a client's first message (Subscribe or a query) must come within this"},
      {"write_timeout_s", &O::write_timeout_s, {1e-3, 3600, "s"}, kFileOnly,
       "a client whose writes stall this long is dropped"},
      {"udp_port", &O::udp_port, {-1, 65535, ""}, kFileOnly,
       "UDP stream port, on network.bind (-1: the TCP port's number, or any free port when that "
       "is taken; 0: any free port; > 0: exactly this one, or the daemon does not start)"},
      // Clients renew every lease / 5: under 0.1 s that is a renewal every
      // couple of frames; a lease of 10 minutes streams to a vanished client
      // for that long.
      {"udp_lease_s", &O::udp_lease_s, {0.1, 600, "s"}, kFileOnly,
       "a client's UDP handshake holds its endpoint this long (clients renew every lease / 5)"},
      // One datagram per PoseFrame, and no source is faster than 10 kHz
      // (source.fps).
      {"udp_max_rate_hz", &O::udp_max_rate_hz, {1, 10000, "Hz"}, kFileOnly,
       "datagrams per second per session, at most"},
      // Relative to the config file; mode 0600 (server/net/access.h).
      {"token_file", &O::token_file, kText, kFileOnly,
       "access tokens of the pose service (`ROLE TOKEN [NAME]` lines, mode 0600); required when "
       "bind is not a loopback address, and when given every client must authenticate "
       "(--token-file); empty: none"},
  };
  return f;
}

template <>
const std::vector<OptionField<CanvasOptions>>& OptionFieldsOf() {
  using O = CanvasOptions;
  // A projection canvas is a screen or a wall: under 100 m.
  static const std::vector<OptionField<O>> f = {
      {"width_m", &O::width_m, {0, 100, "m", true, true}, kFileOnly,
       "projection canvas width, centred on the world origin in the z = 0 plane; sent to "
       "renderers"},
      {"height_m", &O::height_m, {0, 100, "m", true, true}, kFileOnly, "canvas height"},
  };
  return f;
}

template <>
const std::vector<OptionField<DaemonConfig>>& OptionFieldsOf() {
  using O = DaemonConfig;
  static const std::vector<OptionField<O>> f = {
      {"name", &O::name, kText, kFileOnly, "server name sent to clients"},
      // Relative to the config file (LoadCalibrationRig reads it).
      {"calibration", &O::calibration, kText, kFileOnly,
       "camera rig file, or an OpenCV stereo file (`cvbar-calib stereo`'s `stereo.yml`, told "
       "apart by its `%YAML:1.0` header; 5-coefficient model only) read as a two-camera rig "
       "named after source.cameras (else left, right); empty: the source's own rig (only the "
       "synthetic rig has one)"},
      // Ten minutes of history at 1 kHz is 600k poses per object.
      {"history_s", &O::history_s, {0, 600, "s", true}, kFileOnly,
       "pose history kept for time queries"},
      // A second past the newest measurement a prediction is a guess.
      {"max_extrapolation_s", &O::max_extrapolation_s, {0, 1, "s"}, kFileOnly,
       "how far past the newest measurement a pose may be predicted"},
      // A health line at least once a day; 0: never.
      {"stats_interval_s", &O::stats_interval_s, {0, 86400, "s"}, kFileOnly,
       "seconds between health lines (0: none); --stats-interval overrides it"},
  };
  return f;
}

// clang-format on

Status NetworkOptions::Check() const {
  if (bind_address.empty()) return InvalidArgument("network.bind: must not be empty");
  CVBAR_RETURN_IF_ERROR(CheckOptionFields("network", *this));
  if (token_file.empty() && !IsLoopbackAddress(bind_address))
    return InvalidArgument("network.token_file: required when network.bind is " + bind_address +
                           " (not a loopback address); see README, Security model");
  return OkStatus();
}

PoseServer::Options NetworkOptions::ServerOptions() const {
  PoseServer::Options o;
  o.bind_address = bind_address;
  o.port = port;
  o.max_clients = max_clients;
  o.hello_timeout_ms = static_cast<int>(std::lround(hello_timeout_s * 1e3));
  o.write_timeout_ms = static_cast<int>(std::lround(write_timeout_s * 1e3));
  o.token_file = token_file;
  o.udp_port = udp_port;
  o.udp_lease_ms = static_cast<int>(std::lround(udp_lease_s * 1e3));
  o.udp_max_datagrams_per_s = udp_max_rate_hz;
  return o;
}

Status CanvasOptions::Check() const { return CheckOptionFields("canvas", *this); }

const std::string& EmbeddedDefaultConfigYaml() {
  static const std::string s = kEmbeddedDefault;
  return s;
}

std::string ConfigTableMarkdown() {
  const DaemonConfig d = DefaultConfig();
  std::string t = kOptionTableMarkdownHeader;
  t += OptionFieldsMarkdown("network.", d.network);
  t += OptionFieldsMarkdown("canvas.", d.canvas);
  t += OptionFieldsMarkdown("source.", d.source);
  t += OptionFieldsMarkdown("source.synthetic.", d.source.synthetic);
  t += OptionFieldsMarkdown("source.v4l2.", d.source.v4l2);
  (void)ForEachPipelineSection(d.tracker, [&t](const std::string& where, const auto& section) {
    t += OptionFieldsMarkdown(where + ".", section);
    return OkStatus();
  });
  t += OptionFieldsMarkdown("objects[].filter.", FilterOptions{});
  t += OptionFieldsMarkdown("", d);
  t += "\nDefaults are the embedded default's (`cvbar-trackd --print-config`); an object's "
       "`filter` fields default as above whatever its `kind`. `cvbar-pose set` names an object's "
       "filter fields `objects.NAME.filter.KEY` (`cvbar-pose params` lists them).\n";
  return t;
}

Result<DaemonConfig> ParseConfig(const std::string& yaml, const std::string& where,
                                 const std::string& base_dir) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml);
  } catch (const YAML::Exception& e) {
    return InvalidArgument(where + ": line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  if (!root.IsMap()) return InvalidArgument(where + ": expected a YAML mapping at the top");
  // Every field defaults to the embedded default; lists given in the file
  // replace the default lists. The default world refers to the default
  // objects, so it is dropped when the file defines its own objects.
  DaemonConfig c;
  if (&yaml != &EmbeddedDefaultConfigYaml()) {
    c = DefaultConfig();
    if (root["objects"] && !root["world"]) c.world.clear();
  }
  c.path = where;
  Status s;
  try {
    s = ParseRoot(root, base_dir, &c);
  } catch (const YAML::Exception& e) {
    s = InvalidArgument("line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  if (!s.ok()) return Status(s.code(), where + ": " + s.message());
  return c;
}

Result<DaemonConfig> LoadConfig(const std::string& path) {
  Result<std::string> text = ReadFile(path, kMaxConfigFileBytes);
  if (!text.ok()) {
    if (text.status().code() == StatusCode::kResourceExhausted) return text.status();
    return NotFound(path + ": cannot read config file");
  }
  const std::string dir = std::filesystem::path(path).parent_path().string();
  return ParseConfig(*text, path, dir.empty() ? "." : dir);
}

DaemonConfig DefaultConfig() {
  Result<DaemonConfig> c = ParseConfig(EmbeddedDefaultConfigYaml(), "<embedded default>");
  if (!c.ok()) {
    std::fprintf(stderr, "cvbar: embedded default config is invalid: %s\n",
                 c.status().ToString().c_str());
    std::abort();
  }
  return *c;
}

Status StoreMarkerColours(const std::string& path, const std::vector<MarkerSpec>& markers) {
  CVBAR_ASSIGN_OR_RETURN(const std::string text, ReadFile(path, kMaxConfigFileBytes));
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    return InvalidArgument(path + ": " + e.what());
  }
  YAML::Node list = root["markers"];
  for (const MarkerSpec& spec : markers) {
    bool found = false;
    for (size_t i = 0; list && i < list.size(); ++i) {
      YAML::Node m = list[i];
      if (!m["name"] || m["name"].as<std::string>() != spec.name) continue;
      const MarkerColour& c = spec.colour;
      if (NamedMarkerColour(c.name).ok())
        m["colour"] = c.name;
      else
        m.remove("colour");  // a range of its own, not a preset
      m["hue"] = std::vector<double>{c.hue_min, c.hue_max};
      m["sat_min"] = c.sat_min;
      m["val_min"] = c.val_min;
      found = true;
    }
    if (!found) return NotFound(path + ": markers: no marker named '" + spec.name + "'");
  }
  YAML::Emitter out;
  out << root;
  return WriteFileAtomic(path, std::string(out.c_str()) + "\n", [](const std::string& written) {
    Result<DaemonConfig> reread = LoadConfig(written);
    return reread.ok() ? OkStatus() : reread.status();
  });
}

}  // namespace cvbar
