// The config reader: YAML text -> DaemonConfig over the embedded default
// (ParseConfig, LoadConfig, DefaultConfig), every section read through its
// option table and checked (CheckConfig) as config.h describes.
#include "server/trackd/config.h"

#include <yaml-cpp/yaml.h>

#include <filesystem>

#include "server/base/file_util.h"
#include "server/trackd/parameters.h"
#include "server/trackd/yaml_fields.h"

namespace cvbar {

namespace {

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

std::string Resolve(const std::string& base_dir, const std::string& p) {
  if (p.empty() || std::filesystem::path(p).is_absolute()) return p;
  return (std::filesystem::path(base_dir) / p).lexically_normal().string();
}

// A camera's `controls: {name: integer, ...}`; the names and the values'
// width are checked by SourceConfig::Check, the device's ranges when it opens.
Status ParseCameraControls(const YamlFields& cf, std::map<std::string, int64_t>* controls) {
  if (!cf.Has("controls")) return OkStatus();
  const YAML::Node node = cf.Node("controls");
  const std::string where = cf.Where("controls");
  if (!node.IsMap()) return InvalidArgument(where + ": expected a mapping of name: integer");
  for (const auto& kv : node) {
    const std::string name = kv.first.as<std::string>();
    try {
      (*controls)[name] = kv.second.as<int64_t>();
    } catch (const YAML::Exception&) {
      return InvalidArgument(where + "." + name + ": expected an integer");
    }
  }
  return OkStatus();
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
      CVBAR_RETURN_IF_ERROR(ParseCameraControls(cf, &cam.controls));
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

// Only reads: the checks (ranges, then each stage's Check()) run on the
// whole TrackerOptions in CheckTrackerOptions, as for SetParameter.
Status ParsePipeline(const YamlFields& f, TrackerOptions* t) {
  CVBAR_RETURN_IF_ERROR(f.ok());
  CVBAR_RETURN_IF_ERROR(ForEachPipelineSection(*t, [&f](const std::string& where, auto& section) {
    const std::string key = where.substr(where.find('.') + 1);  // "pipeline.motion"
    return ParseOptions(YamlFields(f.Node(key.c_str()), where), &section);
  }));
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
  {
    YamlFields n(f.Node("console"), "console");
    CVBAR_RETURN_IF_ERROR(ReadOptionFields(n, &c->console));
    c->console.root = Resolve(base_dir, c->console.root);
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
  return f.NoOthers();
}

}  // namespace

Status CheckConfig(const DaemonConfig& c) {
  CVBAR_RETURN_IF_ERROR(CheckOptionFields("", c));
  CVBAR_RETURN_IF_ERROR(c.network.Check());
  CVBAR_RETURN_IF_ERROR(c.canvas.Check());
  CVBAR_RETURN_IF_ERROR(c.console.Check());
  if (c.console.enabled && c.network.token_file.empty() &&
      ConsoleBindNeedsTokens(c.console.bind_address))
    return InvalidArgument("console.bind: " + c.console.bind_address +
                           " is not a loopback address: needs network.token_file");
  CVBAR_RETURN_IF_ERROR(c.source.Check());
  CVBAR_RETURN_IF_ERROR(CheckTrackerOptions(c.tracker));
  for (size_t i = 0; i < c.world.size(); ++i) {
    const WorldNode& n = c.world[i];
    if (n.tracked_object.empty()) continue;
    bool known = false;
    for (const ObjectSpec& o : c.tracker.objects) known |= o.name == n.tracked_object;
    if (!known)
      return InvalidArgument("world[" + std::to_string(i) + "].object: no object named '" +
                             n.tracked_object + "'");
  }
  return OkStatus();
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
    if (s.ok()) s = CheckConfig(c);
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

}  // namespace cvbar
