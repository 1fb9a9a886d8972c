#include "client/render/screen_config.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <filesystem>
#include <set>
#include <utility>

#include "server/base/file_util.h"

namespace cvbar {
namespace {

// "<source>: " or "" for a config that came from no file.
std::string Prefix(const ScreenConfig& c) { return c.source.empty() ? "" : c.source + ": "; }

std::string SizeText(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

// Reads an int field; kInvalidArgument naming it when not an integer.
Status ReadInt(const YAML::Node& node, const std::string& field, int* out) {
  try {
    *out = node.as<int>();
  } catch (const YAML::Exception&) {
    return InvalidArgument(field + ": '" + (node.IsScalar() ? node.Scalar() : "?") +
                           "' is not an integer");
  }
  return OkStatus();
}

// A [a, b] pair of ints.
Status ReadPair(const YAML::Node& node, const std::string& field, int* a, int* b) {
  if (!node.IsSequence() || node.size() != 2)
    return InvalidArgument(field + ": must be a pair [a, b] of integers");
  CVBAR_RETURN_IF_ERROR(ReadInt(node[0], field, a));
  return ReadInt(node[1], field, b);
}

Status ParseOutput(const YAML::Node& n, const std::string& at, ScreenOutput* o) {
  if (!n.IsMap()) return InvalidArgument(at + ": must be a map");
  for (const auto& kv : n) {
    const std::string key = kv.first.Scalar();
    if (key != "projector" && key != "eye" && key != "offset" && key != "size" && key != "screen" &&
        key != "present")
      return InvalidArgument(at + "." + key +
                             ": unknown field (projector, eye, offset, size, screen, present)");
  }
  if (!n["projector"]) return InvalidArgument(at + ".projector: missing");
  CVBAR_RETURN_IF_ERROR(ReadInt(n["projector"], at + ".projector", &o->projector));
  if (!n["eye"]) return InvalidArgument(at + ".eye: missing (left or right)");
  const std::string eye = n["eye"].IsScalar() ? n["eye"].Scalar() : "";
  if (eye == "left") {
    o->eye = Eye::kLeft;
  } else if (eye == "right") {
    o->eye = Eye::kRight;
  } else {
    return InvalidArgument(at + ".eye: '" + eye + "' is not left or right");
  }
  if (n["offset"])
    CVBAR_RETURN_IF_ERROR(ReadPair(n["offset"], at + ".offset", &o->offset_x_px, &o->offset_y_px));
  if (n["size"])
    CVBAR_RETURN_IF_ERROR(ReadPair(n["size"], at + ".size", &o->width_px, &o->height_px));
  if (n["screen"]) {
    if (!n["screen"].IsScalar()) return InvalidArgument(at + ".screen: must be a name");
    o->screen = n["screen"].Scalar();
  }
  if (n["present"]) {
    const std::string mode = n["present"].IsScalar() ? n["present"].Scalar() : "";
    Result<PresentMode> m = ParsePresentMode(mode);
    if (!m.ok()) return InvalidArgument(at + ".present: " + m.status().message());
    o->present = *m;
  }
  return OkStatus();
}

}  // namespace

Status ScreenConfig::Check() const {
  const std::string p = Prefix(*this);
  if (canvas_path.empty()) return InvalidArgument(p + "canvas: missing (the canvas file)");
  if (outputs.empty() || outputs.size() > 16)
    return InvalidArgument(p + "outputs: needs 1 to 16 outputs, has " +
                           std::to_string(outputs.size()));
  std::set<std::pair<int, int>> seen;
  for (size_t i = 0; i < outputs.size(); ++i) {
    const ScreenOutput& o = outputs[i];
    const std::string at = p + "outputs[" + std::to_string(i) + "]";
    if (o.projector < 0) return InvalidArgument(at + ".projector: must be >= 0");
    if (o.eye != Eye::kLeft && o.eye != Eye::kRight)
      return InvalidArgument(at + ".eye: must be left or right");
    if (o.offset_x_px < 0 || o.offset_x_px >= 65536 || o.offset_y_px < 0 || o.offset_y_px >= 65536)
      return InvalidArgument(at + ".offset: must be in [0, 65536)");
    const bool no_size = o.width_px == 0 && o.height_px == 0;
    if (!no_size &&
        (o.width_px < 1 || o.width_px > 16384 || o.height_px < 1 || o.height_px > 16384))
      return InvalidArgument(at + ".size: must be in [1, 16384]");
    if (o.screen.size() > 256 ||
        std::any_of(o.screen.begin(), o.screen.end(), [](char ch) { return ch < 0x20; }))
      return InvalidArgument(at + ".screen: must be a printable name of at most 256 characters");
    if (!seen.insert({o.projector, int(o.eye)}).second)
      return InvalidArgument(at + ": projector " + std::to_string(o.projector) + " " +
                             EyeName(o.eye) + " is listed twice");
  }
  return OkStatus();
}

Result<ScreenConfig> LoadScreenConfig(const std::string& path) {
  CVBAR_ASSIGN_OR_RETURN(const std::string text, ReadFile(path));
  ScreenConfig c;
  c.source = path;
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    return InvalidArgument(path + ": not YAML: line " + std::to_string(e.mark.line + 1) + ": " +
                           e.msg);
  }
  if (!root.IsMap()) return InvalidArgument(path + ": must be a map with canvas and outputs");
  for (const auto& kv : root) {
    const std::string key = kv.first.Scalar();
    if (key != "canvas" && key != "outputs")
      return InvalidArgument(path + ": " + key + ": unknown field (canvas, outputs)");
  }
  if (!root["canvas"] || !root["canvas"].IsScalar())
    return InvalidArgument(path + ": canvas: missing (the canvas file)");
  c.canvas_path = root["canvas"].Scalar();
  if (std::filesystem::path(c.canvas_path).is_relative())
    c.canvas_path = (std::filesystem::path(path).parent_path() / c.canvas_path).string();
  const YAML::Node list = root["outputs"];
  if (!list || !list.IsSequence())
    return InvalidArgument(path + ": outputs: missing or not a list");
  if (list.size() > 16)
    return InvalidArgument(path + ": outputs: needs 1 to 16 outputs, has " +
                           std::to_string(list.size()));
  for (size_t i = 0; i < list.size(); ++i) {
    ScreenOutput o;
    CVBAR_RETURN_IF_ERROR(ParseOutput(list[i], path + ": outputs[" + std::to_string(i) + "]", &o));
    c.outputs.push_back(o);
  }
  CVBAR_RETURN_IF_ERROR(c.Check());
  return c;
}

ScreenConfig DefaultScreenConfig(const std::string& canvas_path,
                                 const std::vector<int>& widths_px) {
  ScreenConfig c;
  c.canvas_path = canvas_path;
  int x = 0;
  const int n = static_cast<int>(widths_px.size());
  for (int p = 0; p < n; ++p) {
    if (n == 2) {
      c.outputs.push_back({p, p == 0 ? Eye::kLeft : Eye::kRight, x, 0, 0, 0, "", std::nullopt});
    } else {
      c.outputs.push_back({p, Eye::kLeft, x, 0, 0, 0, "", std::nullopt});
      c.outputs.push_back({p, Eye::kRight, x, 0, 0, 0, "", std::nullopt});
    }
    x += widths_px[p];
  }
  return c;
}

namespace {

Result<Screens> Build(const ScreenConfig& config, const CanvasCalibration& canvas) {
  CVBAR_RETURN_IF_ERROR(config.Check());
  Screens s;
  s.config = config;
  s.rect = CanvasRect::Of(canvas);
  const int count = static_cast<int>(canvas.projectors.size());
  for (size_t i = 0; i < config.outputs.size(); ++i) {
    const ScreenOutput& o = config.outputs[i];
    const std::string at = Prefix(config) + "outputs[" + std::to_string(i) + "]";
    if (o.projector >= count)
      return InvalidArgument(at + ".projector: " + std::to_string(o.projector) +
                             " is out of range (" + config.canvas_path + " has " +
                             std::to_string(count) + " projectors)");
    const ProjectorCalibration& p = canvas.projectors[o.projector];
    if (o.width_px != 0 && (o.width_px != p.width || o.height_px != p.height))
      return InvalidArgument(at + ".size: " + SizeText(o.width_px, o.height_px) + ", projector " +
                             std::to_string(o.projector) + " of " + config.canvas_path + " is " +
                             SizeText(p.width, p.height));
    Result<WarpMap> m = WarpMapFromProjector(p);
    if (!m.ok()) return InvalidArgument(config.canvas_path + ": " + m.status().message());
    s.maps.push_back(std::move(m).value());
  }
  return s;
}

}  // namespace

Result<Screens> LoadScreens(const ScreenConfig& config) {
  CVBAR_RETURN_IF_ERROR(config.Check());
  Result<CanvasCalibration> canvas = LoadCanvasCalibration(config.canvas_path);
  if (!canvas.ok()) {
    return Status(canvas.status().code(), Prefix(config) + "canvas: " + canvas.status().message());
  }
  return Build(config, *canvas);
}

Result<Screens> LoadDefaultScreens(const std::string& canvas_path) {
  CVBAR_ASSIGN_OR_RETURN(const CanvasCalibration canvas, LoadCanvasCalibration(canvas_path));
  std::vector<int> widths;
  for (const ProjectorCalibration& p : canvas.projectors) widths.push_back(p.width);
  return Build(DefaultScreenConfig(canvas_path, widths), canvas);
}

}  // namespace cvbar
