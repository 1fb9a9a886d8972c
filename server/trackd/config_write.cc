// The config writer: a DaemonConfig as YAML text that reads back to it
// (ConfigYaml, cvbar-trackd --print-config), and the rewrites of a config
// file: its marker colours after teaching (StoreMarkerColours), a camera's
// control set from the console (StoreCameraControl). ConfigYaml and
// StoreMarkerColours write a marker's colour the same way (SetMarkerColour),
// numbers in their shortest exact form (OptionText), so what is written
// reads back bit for bit.
#include <yaml-cpp/yaml.h>

#include <functional>
#include <initializer_list>
#include <mutex>

#include "server/base/file_util.h"
#include "server/trackd/config.h"
#include "server/trackd/yaml_fields.h"

namespace cvbar {

namespace {

// The mapping at a dotted path below root ("source.v4l2"; "": root itself),
// made on the way. A node is a handle: reset() moves it down the tree, where
// assignment would overwrite the node it holds.
YAML::Node SectionNode(YAML::Node root, const std::string& where) {
  YAML::Node n = root;
  for (size_t begin = 0; !where.empty() && begin <= where.size();) {
    const size_t end = std::min(where.find('.', begin), where.size());
    YAML::Node child = n[where.substr(begin, end - begin)];
    n.reset(child);
    begin = end + 1;
  }
  return n;
}

// [a, b, c] on one line.
YAML::Node Numbers(std::initializer_list<double> values) {
  YAML::Node seq(YAML::NodeType::Sequence);
  seq.SetStyle(YAML::EmitterStyle::Flow);
  for (double v : values) seq.push_back(OptionText(v));
  return seq;
}

YAML::Node Vec3(const Eigen::Vector3d& v) { return Numbers({v.x(), v.y(), v.z()}); }

// A marker's colour into its mapping m, as the reader takes it (ParseMarker):
// `colour: PRESET` when its class is a preset, which the range then refines,
// else no colour key (the class is named after the marker); then hue,
// sat_min and val_min.
void SetMarkerColour(const MarkerColour& c, YAML::Node m) {
  if (NamedMarkerColour(c.name).ok())
    m["colour"] = c.name;
  else
    m.remove("colour");  // a range of its own, not a preset
  m["hue"] = Numbers({c.hue_min, c.hue_max});
  m["sat_min"] = OptionText(c.sat_min);
  m["val_min"] = OptionText(c.val_min);
}

// The list of node_of(item); [] when empty (the reader replaces the
// default list with it).
template <typename T, typename Fn>
YAML::Node List(const std::vector<T>& items, Fn node_of) {
  YAML::Node list(YAML::NodeType::Sequence);
  if (items.empty()) list.SetStyle(YAML::EmitterStyle::Flow);
  for (const T& item : items) list.push_back(node_of(item));
  return list;
}

// The keys of source without a table row (the rows are written already).
void WriteSource(const SourceConfig& s, YAML::Node n) {
  n["cameras"] = List(s.cameras, [](const SourceCameraConfig& cam) {
    YAML::Node c(YAML::NodeType::Map);
    c.SetStyle(YAML::EmitterStyle::Flow);
    for (const auto& [key, value] : {std::pair<const char*, const std::string&>{"name", cam.name},
                                     {"pattern", cam.pattern},
                                     {"path", cam.path},
                                     {"device", cam.device}})
      if (!value.empty()) c[key] = value;
    for (const auto& [name, value] : cam.controls) c["controls"][name] = value;
    return c;
  });
  if (!s.timestamps_path.empty()) n["timestamps"] = s.timestamps_path;
  if (!s.recording.path.empty()) n["path"] = s.recording.path;
  n["synthetic"]["scenario"] = s.synthetic.scenario;
  n["synthetic"]["seed"] = std::to_string(s.synthetic.seed);
  n["v4l2"]["pixel_format"] = s.v4l2.pixel_format;
}

YAML::Node ObjectNode(const ObjectSpec& o) {
  YAML::Node n(YAML::NodeType::Map);
  n["name"] = o.name;
  n["kind"] = ObjectKindName(o.kind);
  YAML::Node markers(YAML::NodeType::Sequence);
  markers.SetStyle(YAML::EmitterStyle::Flow);
  for (const std::string& m : o.markers) markers.push_back(m);
  n["markers"] = markers;
  if (!o.positions.empty()) {
    YAML::Node positions(YAML::NodeType::Sequence);
    for (const Eigen::Vector3d& p : o.positions) positions.push_back(Vec3(p));
    n["positions"] = positions;
  }
  n["ipd_m"] = OptionText(o.ipd_m);
  n["filter"]["kind"] = FilterKindName(o.filter.kind);
  WriteOptionFields(o.filter, n["filter"]);
  return n;
}

YAML::Node WorldNodeNode(const WorldNode& w) {
  YAML::Node n(YAML::NodeType::Map);
  n["name"] = w.name;
  n["kind"] = w.kind;
  for (const auto& [key, value] : {std::pair<const char*, const std::string&>{"parent", w.parent},
                                   {"object", w.tracked_object},
                                   {"mesh", w.mesh},
                                   {"material", w.material}})
    if (!value.empty()) n[key] = value;
  const Rigid3d& p = w.parent_from_node;
  n["position"] = Vec3(p.translation);
  n["orientation"] = Numbers({p.rotation.w(), p.rotation.x(), p.rotation.y(), p.rotation.z()});
  return n;
}

}  // namespace

std::string ConfigYaml(const DaemonConfig& c) {
  YAML::Node root(YAML::NodeType::Map);
  (void)ForEachConfigSection(c, [&](const std::string& where, const auto& section) {
    YAML::Node n = SectionNode(root, where);
    if (where == "source") n["kind"] = c.source.kind;  // first, for the reader's eye
    WriteOptionFields(section, n);
    return OkStatus();
  });
  WriteSource(c.source, root["source"]);
  if (c.calibration_canvas_from_camera1) {
    const Eigen::Matrix3d R = c.calibration_canvas_from_camera1->RotationMatrix();
    YAML::Node pose = root["calibration_canvas_from_camera1"];
    pose["R"] =
        Numbers({R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2)});
    pose["t"] = Vec3(c.calibration_canvas_from_camera1->translation);
  }
  root["markers"] = List(c.tracker.markers, [](const MarkerSpec& m) {
    YAML::Node n(YAML::NodeType::Map);
    n.SetStyle(YAML::EmitterStyle::Flow);
    n["name"] = m.name;
    SetMarkerColour(m.colour, n);
    return n;
  });
  root["objects"] = List(c.tracker.objects, ObjectNode);
  root["world"] = List(c.world, WorldNodeNode);
  YAML::Emitter out;
  out << root;
  return "# cvbar-trackd configuration (cvbar-trackd --print-config): every key; "
         "server/trackd/README.md explains them.\n" +
         std::string(out.c_str()) + "\n";
}

namespace {

// Both rewrites of a config file are read-modify-write: one at a time
// within the daemon (teach runs on the tracking thread, a control on the
// console's), so that neither undoes the other.
std::mutex rewrite_mu;

// Loads the file at path, lets edit change its tree, and writes the result
// atomically once LoadConfig reads it back and `check` accepts what it read.
Status RewriteConfig(const std::string& path, const std::function<Status(YAML::Node)>& edit,
                     const std::function<Status(const DaemonConfig&)>& check) {
  std::lock_guard<std::mutex> lock(rewrite_mu);
  CVBAR_ASSIGN_OR_RETURN(const std::string text, ReadFile(path, kMaxConfigFileBytes));
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    return InvalidArgument(path + ": " + e.what());
  }
  if (!root.IsMap()) return InvalidArgument(path + ": expected a mapping of sections");
  CVBAR_RETURN_IF_ERROR(edit(root));
  YAML::Emitter out;
  out << root;
  return WriteFileAtomic(path, std::string(out.c_str()) + "\n", [&](const std::string& written) {
    Result<DaemonConfig> reread = LoadConfig(written);
    if (!reread.ok()) return reread.status();
    return check(*reread);
  });
}

}  // namespace

Status StoreMarkerColours(const std::string& path, const std::vector<MarkerSpec>& markers) {
  return RewriteConfig(
      path,
      [&](YAML::Node root) {
        YAML::Node list = root["markers"];
        for (const MarkerSpec& spec : markers) {
          bool found = false;
          for (size_t i = 0; list && i < list.size(); ++i) {
            YAML::Node m = list[i];
            if (!m["name"] || m["name"].as<std::string>() != spec.name) continue;
            SetMarkerColour(spec.colour, m);
            found = true;
          }
          if (!found) return NotFound(path + ": markers: no marker named '" + spec.name + "'");
        }
        return OkStatus();
      },
      [](const DaemonConfig&) { return OkStatus(); });
}

Status StoreCameraControl(const std::string& path, int camera, const std::string& name,
                          int64_t value) {
  const std::string where = "source.cameras[" + std::to_string(camera) + "]";
  return RewriteConfig(
      path,
      [&](YAML::Node root) {
        YAML::Node cams = root["source"]["cameras"];
        if (!cams.IsSequence() || camera < 0 || static_cast<size_t>(camera) >= cams.size())
          return NotFound(path + ": " + where + ": not in the file");
        YAML::Node cam = cams[static_cast<size_t>(camera)];
        if (!cam.IsMap()) return InvalidArgument(path + ": " + where + ": expected a mapping");
        YAML::Node controls = cam["controls"];
        if (controls.IsDefined() && !controls.IsNull() && !controls.IsMap())
          return InvalidArgument(path + ": " + where + ".controls: expected a mapping");
        cam["controls"][name] = value;
        return OkStatus();
      },
      [&](const DaemonConfig& reread) {
        // Read back as written, or the file is not replaced.
        const std::vector<SourceCameraConfig>& cams = reread.source.cameras;
        const bool same = static_cast<size_t>(camera) < cams.size() &&
                          cams[camera].controls.count(name) &&
                          cams[camera].controls.at(name) == value;
        return same ? OkStatus()
                    : Internal(path + ": " + where + ".controls." + name + ": did not read back");
      });
}

}  // namespace cvbar
