// The daemon's configuration: one YAML file, every field optional, defaults
// equal to the embedded default (the synthetic rig with a tracked head and a
// wand). server/trackd/README.md documents every field; cvbar-trackd
// --print-config prints the configuration in effect (ConfigYaml), and
// --set KEY=VALUE changes one table key over the file (ApplyConfigSettings).
//
// Errors name the file and the field, e.g.
//   "trackd.yaml: pipeline.motion.still_y: must be <= motion.history_x"
//   "trackd.yaml: objects[1].markers[0]: no marker named 'wand.tip'"
//   "trackd.yaml: network.prot: unknown field"
//   "trackd.yaml: network.udp_lease_s: must be in [0.1, 600] s, not 0"
//
// Every numeric field has a physical range, declared once in an option
// table (server/base/option_table.h) beside the reason for it: network,
// canvas and the top-level numbers in config_options.cc, source.* in
// server/sources/frame_source.cc, the tracking sections in
// server/trackd/parameters.cc. The file is read from the tables; each
// struct's Check() checks their ranges (the top-level numbers: CheckConfig,
// and cvbar-trackd for --stats-interval), so a struct filled another way
// gets the same checks. The reader is config.cc, the tables and the checks
// of the sections here config_options.cc, the writer config_write.cc, --set
// config_settings.cc, the embedded default embedded_config.cc.
#pragma once

#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "server/base/option_table.h"
#include "server/base/service_types.h"
#include "server/base/status.h"
#include "server/net/pose_server.h"
#include "server/sources/frame_source.h"
#include "server/trackd/parameters.h"
#include "server/vision/tracker.h"

namespace cvbar {

struct NetworkOptions {
  std::string bind_address = "127.0.0.1";
  int port = 7700;  // 0: any free port
  int max_clients = 64;
  // A client must send its first message this long after connecting; a
  // client whose queued data makes no progress for write_timeout_s is
  // dropped (PoseServer::Options::hello_timeout_ms, write_timeout_ms).
  double hello_timeout_s = 5.0;
  double write_timeout_s = 2.0;
  // Token file of the pose service (server/net/access.h: `ROLE TOKEN [NAME]`
  // lines, mode 0600). Required when bind_address is not a loopback address;
  // when given, every client must authenticate. Relative to the config file.
  std::string token_file;
  // The UDP stream, on bind_address: udp_port -1: the TCP port's number
  // (any free port when that is taken); 0: any free port; > 0: exactly this
  // port, or the daemon does not start. A client's handshake holds its
  // endpoint for udp_lease_s (clients renew every lease / 5); a session gets
  // at most udp_max_rate_hz datagrams a second (PoseServer::Options
  // udp_port, udp_lease_ms, udp_max_datagrams_per_s).
  int udp_port = -1;
  double udp_lease_s = 5.0;
  double udp_max_rate_hz = 2000;
  // The ranges of the table, then: bind not empty, a token file unless bind
  // is loopback. "network.port: must be in [0, 65535], not 70000".
  Status Check() const;
  // The pose server's options these give (the others keep their defaults).
  PoseServer::Options ServerOptions() const;
};

// (Not calib's CanvasOptions, the canvas calibration's options.)
struct CanvasSize {
  double width_m = 0.6;  // the canvas, centred on the world origin in z = 0
  double height_m = 0.45;
  Status Check() const;  // the ranges: "canvas.width_m: must be in (0, 100) m, not 0"
};

// The operator console in the browser (server/console): off by default, on
// its own port, behind network.token_file's tokens. root empty: the pages
// beside the binary (build/console, or PREFIX/share/cvbar/console).
struct ConsoleConfig {
  bool enabled = false;
  std::string bind_address = "127.0.0.1";
  int port = 7780;
  std::string root;
  double image_rate_hz = 15.0;
  double state_rate_hz = 20.0;
  int jpeg_quality = 80;
  int max_connections = 32;
  // The ranges, then: bind not empty; a loopback bind unless
  // network.token_file is set (checked by CheckConfig, which sees both).
  Status Check() const;
};

struct DaemonConfig {
  std::string path = "<embedded default>";  // where the config came from
  std::string name = "cvbar-trackd";
  NetworkOptions network;
  CanvasSize canvas;
  ConsoleConfig console;
  SourceConfig source;
  // Camera rig calibration file: a cvbar rig file (server/vision/camera.h)
  // or an OpenCV stereo file (cvbar-calib stereo's stereo.yml, told apart by
  // its "%YAML:1.0" header), which becomes a two-camera rig named after
  // source.cameras (when it names two), else "left", "right". Empty: the
  // source's own rig (the synthetic rig knows its exact calibration).
  std::string calibration;
  // For a stereo file: where camera 1 is in the world (canvas) frame,
  //   calibration_canvas_from_camera1: {R: [9 numbers, row-major], t: [x, y, z]}
  // (x_in_canvas = R * x_in_camera1 + t, metres); absent: camera 1's frame
  // is the world. Refused with a rig file (it is in its own world already).
  std::optional<Rigid3d> calibration_canvas_from_camera1;
  TrackerOptions tracker;
  std::vector<WorldNode> world;
  // Pose history kept for time queries, and how far past the newest
  // measurement a pose may be predicted.
  double history_s = 2.0;
  double max_extrapolation_s = 0.1;
  // Log a health line every this many seconds; 0: never.
  double stats_interval_s = 5.0;
};

// The option tables of the sections above (config_options.cc): network's numbers,
// canvas, and DaemonConfig's top-level numbers (history_s,
// max_extrapolation_s, stats_interval_s).
template <>
const std::vector<OptionField<NetworkOptions>>& OptionFieldsOf();
template <>
const std::vector<OptionField<CanvasSize>>& OptionFieldsOf();
template <>
const std::vector<OptionField<ConsoleConfig>>& OptionFieldsOf();
template <>
const std::vector<OptionField<DaemonConfig>>& OptionFieldsOf();

// Calls fn(config path, section) for every section of c with an option
// table, in the order of the README's config table: "network", "canvas",
// "source", "source.synthetic", "source.v4l2", the pipeline sections
// (ForEachPipelineSection) and last "" (the top-level keys: name, history_s,
// ...); stops at the first error fn returns. c is a DaemonConfig or a const
// one. The objects' filters are not among them (one per object: each
// caller names them its own way, objects[i].filter or objects.NAME.filter).
template <typename Config, typename Fn>
Status ForEachConfigSection(Config& c, Fn fn) {
  static_assert(std::is_same_v<std::remove_const_t<Config>, DaemonConfig>);
  CVBAR_RETURN_IF_ERROR(fn("network", c.network));
  CVBAR_RETURN_IF_ERROR(fn("canvas", c.canvas));
  CVBAR_RETURN_IF_ERROR(fn("console", c.console));
  CVBAR_RETURN_IF_ERROR(fn("source", c.source));
  CVBAR_RETURN_IF_ERROR(fn("source.synthetic", c.source.synthetic));
  CVBAR_RETURN_IF_ERROR(fn("source.v4l2", c.source.v4l2));
  CVBAR_RETURN_IF_ERROR(ForEachPipelineSection(c.tracker, fn));
  return fn("", c);
}

// The YAML text of the embedded default.
const std::string& EmbeddedDefaultConfigYaml();
// The markdown table of every config key with a table row (numbers,
// booleans, plain strings), generated from the option tables
// (server/base/option_table.h, OptionFieldsMarkdown): key, default (the
// embedded default's value; objects[].filter: a FilterOptions{}), unit,
// range, whether cvbar-pose set changes it, help; then a note on the
// defaults and the run-time names. cvbar-trackd --print-config-table prints
// it; server/trackd/README.md holds it between markers, and
// tests/trackd/config_table_test.cc fails when the two differ. Keys without
// a table row (lists, mappings, enumerations, the seed) are not in it.
std::string ConfigTableMarkdown();
// Parses YAML text; `where` names it in errors (a file name). Relative paths
// in the config (calibration, source patterns) are resolved against base_dir.
Result<DaemonConfig> ParseConfig(const std::string& yaml, const std::string& where,
                                 const std::string& base_dir = ".");
// Every check the config file gets after it is read, in its order: the
// ranges of the top-level keys, network, canvas and source Check(),
// CheckTrackerOptions, then each world node's object. The first error
// without the file's name ("network.port: must be in [0, 65535], not
// 70000"); ParseConfig prefixes it, ApplyConfigSettings too.
Status CheckConfig(const DaemonConfig& config);
// True for an address other than loopback (127.0.0.0/8, ::1): the console
// may be bound there only behind network.token_file.
bool ConsoleBindNeedsTokens(const std::string& bind);
// The rig of config.calibration (above). Errors name the config or the
// calibration file and the key: "stereo.yml: K1: expected a 3x3 matrix".
Result<Rig> LoadCalibrationRig(const DaemonConfig& config);
// The checks the config file applies to the tracking options, with its
// messages: first every field's range from the option table
// (server/trackd/parameters.h: "pipeline.motion.delta1: must be in [1, 255]
// grey levels, not 300", "objects[0].filter.reset_gap_s: must be in
// [0.001, 60] s, not 0"), then each stage's Check() for the relations between
// fields, then TrackerOptions::Check(); SetParameter reuses them.
Status CheckTrackerOptions(const TrackerOptions& options);
// The largest config file read: a thousand objects take some 300 KB, so a
// larger file (or /dev/zero) is a mistake and is not read whole.
inline constexpr size_t kMaxConfigFileBytes = size_t{4} << 20;  // 4 MiB
// Reads and parses a file; NOT_FOUND naming the file when it cannot be read,
// RESOURCE_EXHAUSTED "<path>: larger than 4194304 bytes" past the limit.
Result<DaemonConfig> LoadConfig(const std::string& path);
// The embedded default, parsed.
DaemonConfig DefaultConfig();

// The config as YAML text that ParseConfig (base_dir ".") or LoadConfig
// reads back to an equal config: every key of every option table, in the
// order of ForEachConfigSection, then the keys without a table row
// (source.kind, cameras and paths, synthetic.scenario and seed,
// v4l2.pixel_format, calibration_canvas_from_camera1, markers, objects with
// their filters, world), lists written whole (an empty list as []). Numbers
// in their shortest exact form (OptionText). Paths are written as held:
// ParseConfig resolved them against the config file's folder, so they are
// relative to the working directory (or absolute) and read back the same
// from there. No comments; config.path is not written.
std::string ConfigYaml(const DaemonConfig& config);

// Applies `settings`, each "KEY=VALUE" (cvbar-trackd --set), over *config
// through the option tables, in order, then runs CheckConfig. KEY is a
// table key as in the README's config table ("pipeline.motion.delta1",
// "network.port", "history_s"; an object's filter
// "objects.NAME.filter.KEY", as cvbar-pose set names it); VALUE is read as
// the config file reads it (YAML: "12", "0.5", "true", "text"; an empty
// value leaves the key as it was, as an empty one in the file does); a path
// is taken as given (relative to the working directory). Errors are the
// file's, naming "--set" where the file names itself:
//   "--set: pipeline.motion.delta1: must be in [1, 255] grey levels, not 300"
//   "--set: pipeline.motion.delta: unknown field"
//   "--set: network.port: expected an integer"
//   "--set: 'history_s': expected KEY=VALUE"
// *config is unchanged on failure.
Status ApplyConfigSettings(const std::vector<std::string>& settings, DaemonConfig* config);

// Rewrites the colours of markers in a config file (after teaching: every
// marker of the retuned colour class, so that they stay one class when the
// file is read again), keeping every other field. A marker keeps a `colour:`
// key only when its colour is a preset (the fitted range overrides it);
// otherwise it is stored by `hue`, `sat_min` and `val_min` alone. The new
// text is parsed by LoadConfig before it replaces the old file (atomically,
// the file's mode kept); any error leaves the old file as it was. Comments in
// the file are not kept. NOT_FOUND names a marker missing from the file.
Status StoreMarkerColours(const std::string& path, const std::vector<MarkerSpec>& markers);

// Sets `source.cameras[camera].controls.<name>: value` in a config file (a
// V4L2 control set live from the console), keeping every other field; as
// StoreMarkerColours, the new text must read back through LoadConfig, with
// that value, before it replaces the file atomically. NOT_FOUND when the
// file has no such camera; the name and value are checked by LoadConfig
// (SourceConfig::Check). Comments in the file are not kept.
Status StoreCameraControl(const std::string& path, int camera, const std::string& name,
                          int64_t value);

}  // namespace cvbar
