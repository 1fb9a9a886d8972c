// The config writer (ConfigYaml, cvbar-trackd --print-config): what it writes
// reads back, through ParseConfig and LoadConfig, to an equal config, every
// option-table field compared by its exact text and the parts without a
// table (source, markers, objects, world) field by field.
#include <gtest/gtest.h>

#include <fstream>
#include <set>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include "server/trackd/config.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

// Every table field of c as (config path, OptionText), objects' filters by
// index: equal rows are equal values (the text is the shortest exact form).
using Rows = std::vector<std::pair<std::string, std::string>>;

template <typename S>
void AddRows(const std::string& where, const S& s, Rows* rows) {
  for (const OptionField<S>& f : OptionFieldsOf<S>())
    rows->emplace_back(where + "." + f.key,
                       std::visit([&](auto m) { return OptionText(s.*m); }, f.member));
}

Rows TableRows(const DaemonConfig& c) {
  Rows rows;
  EXPECT_TRUE(ForEachConfigSection(c, [&rows](const std::string& where, const auto& s) {
                AddRows(where, s, &rows);
                return OkStatus();
              }).ok());
  for (size_t i = 0; i < c.tracker.objects.size(); ++i)
    AddRows("objects[" + std::to_string(i) + "].filter", c.tracker.objects[i].filter, &rows);
  return rows;
}

void ExpectNear(const Rigid3d& a, const Rigid3d& b, const std::string& what) {
  EXPECT_LT((a.translation - b.translation).norm(), 1e-12) << what;
  EXPECT_LT(a.rotation.angularDistance(b.rotation), 1e-9) << what;
}

// Everything ParseConfig fills, compared; `path` (where it came from) aside.
void ExpectEqualConfigs(const DaemonConfig& a, const DaemonConfig& b) {
  EXPECT_EQ(TableRows(a), TableRows(b));
  const SourceConfig& s = a.source;
  const SourceConfig& t = b.source;
  EXPECT_EQ(s.kind, t.kind);
  ASSERT_EQ(s.cameras.size(), t.cameras.size());
  for (size_t i = 0; i < s.cameras.size(); ++i) {
    EXPECT_EQ(s.cameras[i].name, t.cameras[i].name) << i;
    EXPECT_EQ(s.cameras[i].pattern, t.cameras[i].pattern) << i;
    EXPECT_EQ(s.cameras[i].path, t.cameras[i].path) << i;
    EXPECT_EQ(s.cameras[i].device, t.cameras[i].device) << i;
    EXPECT_EQ(s.cameras[i].controls, t.cameras[i].controls) << i;
  }
  EXPECT_EQ(s.timestamps_path, t.timestamps_path);
  EXPECT_EQ(s.recording.path, t.recording.path);
  EXPECT_EQ(s.synthetic.scenario, t.synthetic.scenario);
  EXPECT_EQ(s.synthetic.seed, t.synthetic.seed);
  EXPECT_EQ(s.v4l2.pixel_format, t.v4l2.pixel_format);
  ASSERT_EQ(a.calibration_canvas_from_camera1.has_value(),
            b.calibration_canvas_from_camera1.has_value());
  if (a.calibration_canvas_from_camera1)
    ExpectNear(*a.calibration_canvas_from_camera1, *b.calibration_canvas_from_camera1,
               "calibration_canvas_from_camera1");
  ASSERT_EQ(a.tracker.markers.size(), b.tracker.markers.size());
  for (size_t i = 0; i < a.tracker.markers.size(); ++i) {
    EXPECT_EQ(a.tracker.markers[i].name, b.tracker.markers[i].name) << i;
    EXPECT_EQ(a.tracker.markers[i].colour, b.tracker.markers[i].colour) << i;  // name and range
  }
  ASSERT_EQ(a.tracker.objects.size(), b.tracker.objects.size());
  for (size_t i = 0; i < a.tracker.objects.size(); ++i) {
    const ObjectSpec& o = a.tracker.objects[i];
    const ObjectSpec& p = b.tracker.objects[i];
    EXPECT_EQ(o.name, p.name) << i;
    EXPECT_EQ(o.kind, p.kind) << i;
    EXPECT_EQ(o.markers, p.markers) << i;
    EXPECT_EQ(o.positions, p.positions) << i;
    EXPECT_EQ(o.ipd_m, p.ipd_m) << i;
    EXPECT_EQ(o.filter.kind, p.filter.kind) << i;  // the rest: TableRows
  }
  ASSERT_EQ(a.world.size(), b.world.size());
  for (size_t i = 0; i < a.world.size(); ++i) {
    const WorldNode& n = a.world[i];
    const WorldNode& m = b.world[i];
    EXPECT_EQ(n.name, m.name) << i;
    EXPECT_EQ(n.kind, m.kind) << i;
    EXPECT_EQ(n.parent, m.parent) << i;
    EXPECT_EQ(n.tracked_object, m.tracked_object) << i;
    EXPECT_EQ(n.mesh, m.mesh) << i;
    EXPECT_EQ(n.material, m.material) << i;
    ExpectNear(n.parent_from_node, m.parent_from_node, "world[" + std::to_string(i) + "]");
  }
}

// Writes c and reads it back.
DaemonConfig RoundTrip(const DaemonConfig& c) {
  Result<DaemonConfig> back = ParseConfig(ConfigYaml(c), "written.yaml");
  EXPECT_TRUE(back.ok()) << back.status().ToString() << "\n" << ConfigYaml(c);
  return back.ok() ? *back : DaemonConfig{};
}

// A value off the default in every table section, strings that need quotes,
// the keys without a table row, absolute paths (LoadConfig reads them the
// same from any folder).
constexpr char kNonDefault[] = R"yaml(
name: "lab: tracker #2"
network: {bind: 0.0.0.0, port: 7711, max_clients: 8, hello_timeout_s: 1.5,
          write_timeout_s: 0.25, udp_port: 0, udp_lease_s: 2.5, udp_max_rate_hz: 500,
          token_file: /etc/cvbar/tokens}
canvas: {width_m: 1.2, height_m: 0.675}
calibration: /srv/rigs/stereo.yml
calibration_canvas_from_camera1: {R: [0, -1, 0, 1, 0, 0, 0, 0, 1], t: [0.1, -0.2, 1.5]}
source:
  kind: synthetic
  cameras: [{name: left}, {name: right}, {name: top, device: /dev/video2,
            controls: {exposure_auto: 1, exposure_absolute: 156, gain: -3}}]
  fps: 90
  realtime: false
  start_index: 3
  objects: 5
  timestamps: /srv/times.txt
  path: /srv/run.cvbrec
  synthetic: {scenario: default, seed: 18446744073709551615, cameras: 3, frame_count: 500,
              start_time_s: 1.25, noise_sigma: 0.5}
  v4l2: {width: 1280, height: 720, pixel_format: MJPEG, buffers: 8, pair_tolerance_ms: 2.5,
         max_wait_ms: 30, frame_timeout_s: 2, reconnect_interval_s: 0.5}
markers:
  - {name: a, colour: red, hue: [172.5, 6.25], sat_min: 120, val_min: 55.5}
  - {name: b, hue: [10, 20.1], sat_min: 90, val_min: 30}
  - {name: c, colour: cyan}
  - {name: d, colour: magenta}
objects:
  - name: body
    kind: rigid
    markers: [a, b, c]
    positions: [[0.1, 0, 0], [0, 0.13, 0], [0, 0, 0.07]]
    filter: {kind: one_euro, one_euro_beta: 12.5, reset_gap_s: 0.25, adaptive_gain: false}
  - {name: tip, kind: point, markers: [d], ipd_m: 0.07,
     filter: {kind: none, kalman_accel_psd: 0.001}}
world:
  - {name: body, kind: real, object: body}
  - {name: cap, kind: virtual, parent: body, mesh: "cap mesh.obj", position: [0.01, 0.02, 0.03],
     orientation: [0.9, 0.1, 0.2, 0.3]}
pipeline:
  motion: {history_x: 6, still_y: 3, colour: false, delta1: 14, delta2: 30, subsample: 1,
           max_run_px: 50, region_pad_px: 4, min_region_pixels: 5}
  colour: {grey_world: false, grey_world_step_px: 4, grey_world_smoothing: 0.35, max_gain: 3.5,
           lut_rebuild_change: 0.02}
  blobs: {eight_connected: false, fill_rows: false, subpixel: false, min_area: 20,
          max_area: 9000, min_roundness: 0.55, min_fill: 0.5, max_blobs_per_marker: 2}
  front_end: {use_motion_filter: false, window_px: 25, full_scan_every: 30,
              regrow_cut_blobs: false}
  correspondence: {max_epipolar_px: 1.5, max_reprojection_px: 2.5, ambiguity_margin_px: 0.75}
  triangulation: {max_reprojection_px: 1.25, min_depth_m: 0.05, max_iterations: 20}
  rigid_body: {max_rms_m: 0.003, distance_tolerance_m: 0.006, max_missing: 0,
               min_off_axis_m: 0.004}
history_s: 4.5
max_extrapolation_s: 0.05
stats_interval_s: 0
)yaml";

TEST(ConfigWrite, EmbeddedDefaultReadsBackEqual) {
  const DaemonConfig d = DefaultConfig();
  ExpectEqualConfigs(d, RoundTrip(d));
  // Every table key is written, so the text does not lean on the defaults.
  const std::string text = ConfigYaml(d);
  for (const auto& [key, value] : TableRows(d)) {
    if (key.rfind("objects[", 0) == 0) continue;  // written inside each object
    const std::string leaf = key.substr(key.rfind('.') + 1);
    EXPECT_NE(text.find(leaf + ":"), std::string::npos) << key;
  }
}

TEST(ConfigWrite, NonDefaultConfigReadsBackEqualFromTextAndFile) {
  Result<DaemonConfig> c = ParseConfig(kNonDefault, "non_default.yaml");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  // The config is off the default in every section, or the test tests little.
  const Rows defaults = TableRows(DefaultConfig());
  const Rows rows = TableRows(*c);
  std::set<std::string> sections_changed;
  for (const auto& [key, value] : rows)
    for (const auto& [dkey, dvalue] : defaults)
      if (key == dkey && value != dvalue) sections_changed.insert(key.substr(0, key.rfind('.')));
  EXPECT_EQ(sections_changed.size(), 15u);  // 13 sections, 2 objects' filters
  EXPECT_EQ(c->source.synthetic.seed, 18446744073709551615u);

  ExpectEqualConfigs(*c, RoundTrip(*c));
  EXPECT_EQ(RoundTrip(*c).name, "lab: tracker #2");

  testing_util::TempDir dir;
  const std::string path = dir / "printed.yaml";
  std::ofstream(path) << ConfigYaml(*c);
  Result<DaemonConfig> loaded = LoadConfig(path);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_EQ(loaded->path, path);
  ExpectEqualConfigs(*c, *loaded);
  // Written twice, the text is the same: nothing drifts on the way.
  EXPECT_EQ(ConfigYaml(*loaded), ConfigYaml(*c));
}

TEST(ConfigWrite, EmptyListsAreWrittenAndReplaceTheDefaultLists) {
  Result<DaemonConfig> c =
      ParseConfig("objects: [{name: tip, kind: point, markers: [wand.tip]}]\n", "t.yaml");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  ASSERT_TRUE(c->world.empty());  // the default world names the default objects
  const std::string text = ConfigYaml(*c);
  EXPECT_NE(text.find("world: []"), std::string::npos) << text;
  EXPECT_NE(text.find("cameras: []"), std::string::npos) << text;
  ExpectEqualConfigs(*c, RoundTrip(*c));
}

// Paths are written as held: resolved against the config's folder, relative
// to the working directory, so they read back the same from there.
TEST(ConfigWrite, RelativePathsAreWrittenAsResolved) {
  Result<DaemonConfig> c = ParseConfig(
      "calibration: rig.yaml\nsource: {kind: images, cameras: [{pattern: img/l_%04d.png}]}\n",
      "conf/trackd.yaml", "conf");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->calibration, "conf/rig.yaml");
  const DaemonConfig back = RoundTrip(*c);
  EXPECT_EQ(back.calibration, "conf/rig.yaml");
  EXPECT_EQ(back.source.cameras.at(0).pattern, "conf/img/l_%04d.png");
  ExpectEqualConfigs(*c, back);
}

}  // namespace
}  // namespace cvbar
