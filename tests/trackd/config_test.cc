#include "server/trackd/config.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>

namespace cvbar {
namespace {

// The embedded default with one line replaced (or added).
std::string DefaultWith(const std::string& from, const std::string& to) {
  std::string s = EmbeddedDefaultConfigYaml();
  const size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) s.replace(at, from.size(), to);
  return s;
}

std::string ErrorOf(const std::string& yaml) {
  Result<DaemonConfig> c = ParseConfig(yaml, "test.yaml");
  return c.ok() ? "OK" : c.status().message();
}

TEST(Config, EmbeddedDefaultIsComplete) {
  DaemonConfig c = DefaultConfig();
  EXPECT_EQ(c.network.bind_address, "127.0.0.1");
  EXPECT_EQ(c.network.port, 7700);
  EXPECT_EQ(c.source.kind, "synthetic");
  ASSERT_EQ(c.tracker.objects.size(), 2u);
  EXPECT_EQ(c.tracker.objects[0].name, "head");
  EXPECT_EQ(c.tracker.objects[0].kind, ObjectSpec::Kind::kHead);
  EXPECT_EQ(c.tracker.objects[0].positions.size(), 3u);
  EXPECT_EQ(c.tracker.markers.size(), 4u);
  EXPECT_EQ(c.world.size(), 3u);
  EXPECT_DOUBLE_EQ(c.canvas.width_m, 0.6);
}

TEST(Config, MotionFilterParametersAreChecked) {
  EXPECT_NE(ErrorOf(DefaultWith("still_y: 4", "still_y: 7")).find("still_y"), std::string::npos);
  EXPECT_EQ(ErrorOf(DefaultWith("still_y: 4", "still_y: 7")).rfind("test.yaml: pipeline.motion", 0),
            0u)
      << ErrorOf(DefaultWith("still_y: 4", "still_y: 7"));
  EXPECT_NE(ErrorOf(DefaultWith("delta2: 24", "delta2: -1")).find("motion.delta2"),
            std::string::npos);
}

TEST(Config, UnknownMarkerInRigidBodyIsNamed) {
  const std::string e = ErrorOf(
      DefaultWith("[head.red, head.green, head.blue]", "[head.red, head.green, head.violet]"));
  EXPECT_EQ(e, "test.yaml: objects[0].markers[2]: no marker named 'head.violet'");
}

TEST(Config, TyposAndWrongTypesAreNamed) {
  EXPECT_EQ(ErrorOf(DefaultWith("  port: 7700", "  prot: 7700")),
            "test.yaml: network.prot: unknown field");
  EXPECT_EQ(ErrorOf(DefaultWith("  port: 7700", "  port: many")),
            "test.yaml: network.port: expected an integer");
  EXPECT_EQ(
      ErrorOf(DefaultWith("{name: wand.tip, colour: yellow}", "{name: wand.tip, colour: puce}"))
          .rfind("test.yaml: markers[3].colour: unknown colour 'puce'", 0),
      0u);
  EXPECT_NE(ErrorOf("network: [1, 2\n").find("test.yaml: line"), std::string::npos);
  EXPECT_EQ(ErrorOf(DefaultWith("kind: head     #", "kind: hat     #")),
            "test.yaml: objects[0].kind: must be head, rigid or point, not 'hat'");
}

TEST(Config, NetworkTimeoutsAreReadAndChecked) {
  const DaemonConfig d = DefaultConfig();
  EXPECT_DOUBLE_EQ(d.network.hello_timeout_s, 5.0);
  EXPECT_DOUBLE_EQ(d.network.write_timeout_s, 2.0);
  Result<DaemonConfig> c =
      ParseConfig(DefaultWith("hello_timeout_s: 5", "hello_timeout_s: 0.25"), "test.yaml");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_DOUBLE_EQ(c->network.hello_timeout_s, 0.25);
  c = ParseConfig(DefaultWith("write_timeout_s: 2", "write_timeout_s: 0.5"), "test.yaml");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_DOUBLE_EQ(c->network.write_timeout_s, 0.5);
  EXPECT_EQ(ErrorOf(DefaultWith("hello_timeout_s: 5", "hello_timeout_s: 0")),
            "test.yaml: network.hello_timeout_s: must be in [0.001, 3600] s, not 0");
  EXPECT_EQ(ErrorOf(DefaultWith("write_timeout_s: 2", "write_timeout_s: -1")),
            "test.yaml: network.write_timeout_s: must be in [0.001, 3600] s, not -1");
}

TEST(Config, NonLoopbackBindNeedsATokenFile) {
  EXPECT_EQ(ErrorOf(DefaultWith("bind: 127.0.0.1", "bind: 0.0.0.0")),
            "test.yaml: network.token_file: required when network.bind is 0.0.0.0 (not a "
            "loopback address); see README, Security model");
  EXPECT_EQ(
      ErrorOf(DefaultWith("bind: 127.0.0.1", "bind: 192.168.1.20")).find("network.token_file"),
      std::string("test.yaml: ").size());
  EXPECT_EQ(ErrorOf(DefaultWith("bind: 127.0.0.1", "bind: 127.0.0.2")), "OK");
  EXPECT_EQ(ErrorOf(DefaultWith("bind: 127.0.0.1", "bind: '::1'")), "OK");
  EXPECT_NE(ErrorOf(DefaultWith("bind: 127.0.0.1", "bind: '::'")), "OK");
  Result<DaemonConfig> c =
      ParseConfig(DefaultWith("bind: 127.0.0.1", "bind: 0.0.0.0\n  token_file: secrets/tokens"),
                  "test.yaml", "/etc/cvbar");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->network.token_file, "/etc/cvbar/secrets/tokens");  // beside the config
}

TEST(Config, WorldNodesMustNameKnownObjects) {
  EXPECT_EQ(ErrorOf(DefaultWith("{name: viewer, kind: real, object: head}",
                                "{name: viewer, kind: real, object: hed}")),
            "test.yaml: world[0].object: no object named 'hed'");
}

TEST(Config, MissingFileIsNamed) {
  Result<DaemonConfig> c = LoadConfig("/nonexistent/trackd.yaml");
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().message(), "/nonexistent/trackd.yaml: cannot read config file");
}

TEST(Config, OversizeFileIsRefusedWithoutReadingItWhole) {
  const Result<DaemonConfig> zero = LoadConfig("/dev/zero");
  ASSERT_FALSE(zero.ok());
  EXPECT_EQ(zero.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(zero.status().message(), "/dev/zero: larger than 4194304 bytes");
}

// Every numeric option has a range from the one option table
// (server/trackd/parameters.h), named with the file and the field.
TEST(Config, NumericOptionsOutsideTheirPhysicalRangeAreRefused) {
  EXPECT_EQ(ErrorOf(DefaultWith("filter: {kind: kalman}", "filter: {kalman_accel_psd: 1e9}")),
            "test.yaml: objects[0].filter.kalman_accel_psd: must be in [1e-12, 10000] "
            "(m/s^2)^2/Hz, not 1e+09");
  EXPECT_EQ(
      ErrorOf(DefaultWith("max_epipolar_px: 3.0", "max_epipolar_px: 0")),
      "test.yaml: pipeline.correspondence.max_epipolar_px: must be in (0, 100] pixels, not 0");
  EXPECT_EQ(ErrorOf(DefaultWith("max_rms_m: 0.004", "max_rms_m: .nan")),
            "test.yaml: pipeline.rigid_body.max_rms_m: must be in (0, 0.1] m, not nan");
  EXPECT_EQ(ErrorOf(DefaultWith("stats_interval_s: 5", "stats_interval_s: 1e300")),
            "test.yaml: stats_interval_s: must be in [0, 86400] s, not 1e+300");
  // Positions: finite, within a room (world) or a body's size (layouts).
  EXPECT_EQ(ErrorOf(DefaultWith("position: [0.0, 0.0, -0.1]", "position: [0.0, .nan, -0.1]")),
            "test.yaml: world[2].position: each coordinate must be in [-1000, 1000] m");
  EXPECT_EQ(ErrorOf(DefaultWith("[-0.07, 0.05, -0.02]", "[-70, 0.05, -0.02]")),
            "test.yaml: objects[0].positions[0]: each coordinate must be in [-10, 10] m");
}

// network.*: every number from its table (config_options.cc), and the UDP keys
// reach the pose server's options.
TEST(Config, NetworkNumbersHaveRangesAndTheUdpKeysReachTheServer) {
  EXPECT_EQ(ErrorOf(DefaultWith("port: 7700", "port: 70000")),
            "test.yaml: network.port: must be in [0, 65535], not 70000");
  EXPECT_EQ(ErrorOf(DefaultWith("max_clients: 64", "max_clients: 0")),
            "test.yaml: network.max_clients: must be in [1, 4096] clients, not 0");
  EXPECT_EQ(ErrorOf(DefaultWith("udp_port: -1", "udp_port: -2")),
            "test.yaml: network.udp_port: must be in [-1, 65535], not -2");
  EXPECT_EQ(ErrorOf(DefaultWith("udp_lease_s: 5", "udp_lease_s: 0.01")),
            "test.yaml: network.udp_lease_s: must be in [0.1, 600] s, not 0.01");
  EXPECT_EQ(ErrorOf(DefaultWith("udp_max_rate_hz: 2000", "udp_max_rate_hz: 1e6")),
            "test.yaml: network.udp_max_rate_hz: must be in [1, 10000] Hz, not 1e+06");
  EXPECT_EQ(ErrorOf(DefaultWith("udp_max_rate_hz: 2000", "udp_max_rate_hz: .nan")),
            "test.yaml: network.udp_max_rate_hz: must be in [1, 10000] Hz, not nan");

  const PoseServer::Options d = DefaultConfig().network.ServerOptions();
  EXPECT_EQ(d.udp_port, -1);
  EXPECT_EQ(d.udp_lease_ms, 5000);
  EXPECT_DOUBLE_EQ(d.udp_max_datagrams_per_s, 2000);
  EXPECT_TRUE(d.Check().ok()) << d.Check().ToString();
  Result<DaemonConfig> c = ParseConfig(
      "network: {port: 7800, udp_port: 7901, udp_lease_s: 0.25, udp_max_rate_hz: 120, "
      "hello_timeout_s: 0.5}\n",
      "test.yaml");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  const PoseServer::Options o = c->network.ServerOptions();
  EXPECT_EQ(o.port, 7800);
  EXPECT_EQ(o.udp_port, 7901);
  EXPECT_EQ(o.udp_lease_ms, 250);
  EXPECT_DOUBLE_EQ(o.udp_max_datagrams_per_s, 120);
  EXPECT_EQ(o.hello_timeout_ms, 500);
  EXPECT_TRUE(o.Check().ok()) << o.Check().ToString();
  // Every value the table accepts, the server accepts too.
  c = ParseConfig("network: {udp_port: 65535, udp_lease_s: 600, udp_max_rate_hz: 1}\n", "t.yaml");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_TRUE(c->network.ServerOptions().Check().ok());
  c = ParseConfig("network: {udp_port: -1, udp_lease_s: 0.1, udp_max_rate_hz: 10000}\n", "t.yaml");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_TRUE(c->network.ServerOptions().Check().ok());
}

// source.*: every number from the tables of server/sources/frame_source.cc,
// refused before any source is built, for every section and whatever the kind.
TEST(Config, SourceNumbersHaveRangesCheckedBeforeAnythingIsBuilt) {
  auto source = [](const std::string& body) { return ErrorOf("source: {" + body + "}\n"); };
  EXPECT_EQ(source("fps: 1e6"), "test.yaml: source.fps: must be in [0, 10000] Hz, not 1e+06");
  EXPECT_EQ(source("fps: 0"),
            "test.yaml: source.fps: must be > 0 for kind synthetic (0, the file's own rate, is "
            "for video)");
  EXPECT_EQ(source("kind: poses, objects: 5000"),
            "test.yaml: source.objects: must be in [1, 1000] objects, not 5000");
  EXPECT_EQ(source("start_index: -1"),
            "test.yaml: source.start_index: must be in [0, 1e+09] index, not -1");
  // source.synthetic: cameras are images rendered per set.
  EXPECT_EQ(source("synthetic: {cameras: 1000000}"),
            "test.yaml: source.synthetic.cameras: must be in [1, 16] cameras, not 1000000");
  EXPECT_EQ(source("synthetic: {frame_count: -5}"),
            "test.yaml: source.synthetic.frame_count: must be in [-1, 1e+09] sets, not -5");
  EXPECT_EQ(source("synthetic: {start_time_s: 1e300}"),
            "test.yaml: source.synthetic.start_time_s: must be in [0, 1e+06] s, not 1e+300");
  EXPECT_EQ(source("synthetic: {noise_sigma: 100}"),
            "test.yaml: source.synthetic.noise_sigma: must be in [0, 50] grey levels, not 100");
  // source.v4l2: the frame size is bounded before a buffer is sized from it,
  // and checked even when the kind is not v4l2.
  EXPECT_EQ(source("v4l2: {width: 100000}"),
            "test.yaml: source.v4l2.width: must be in [16, 4096] pixels, not 100000");
  EXPECT_EQ(source("kind: v4l2, cameras: [{device: /dev/video0}], v4l2: {height: 2000000000}"),
            "test.yaml: source.v4l2.height: must be in [16, 4096] pixels, not 2000000000");
  EXPECT_EQ(source("kind: v4l2, cameras: [{device: /dev/video0}], v4l2: {width: 641}"),
            "test.yaml: source.v4l2.width: must be even (YUYV pairs pixels)");
  EXPECT_EQ(source("v4l2: {buffers: 64}"),
            "test.yaml: source.v4l2.buffers: must be in [2, 32] buffers, not 64");
  EXPECT_EQ(source("v4l2: {pair_tolerance_ms: 1e9}"),
            "test.yaml: source.v4l2.pair_tolerance_ms: must be in [0, 1000] ms, not 1e+09");
  EXPECT_EQ(source("v4l2: {max_wait_ms: -1}"),
            "test.yaml: source.v4l2.max_wait_ms: must be in [0, 10000] ms, not -1");
  EXPECT_EQ(source("v4l2: {frame_timeout_s: 0}"),
            "test.yaml: source.v4l2.frame_timeout_s: must be in [0.01, 3600] s, not 0");
  EXPECT_EQ(source("v4l2: {reconnect_interval_s: .inf}"),
            "test.yaml: source.v4l2.reconnect_interval_s: must be in [0.01, 3600] s, not inf");
  // The camera list is bounded too.
  std::string cams;
  for (int i = 0; i < 17; ++i) cams += std::string(i ? ", " : "") + "{device: /dev/video0}";
  EXPECT_EQ(source("kind: v4l2, cameras: [" + cams + "]"),
            "test.yaml: source.cameras: at most 16 cameras, not 17");
  // The ends of each range are accepted.
  EXPECT_EQ(source("fps: 10000, synthetic: {cameras: 16, frame_count: -1, noise_sigma: 50}"), "OK");
  EXPECT_EQ(source("kind: video, fps: 0, cameras: [{path: a.avi}]"), "OK");
}

// canvas and the top-level numbers: from their tables (config_options.cc).
TEST(Config, CanvasAndTopLevelNumbersHaveRanges) {
  EXPECT_EQ(ErrorOf(DefaultWith("width_m: 0.6", "width_m: 0")),
            "test.yaml: canvas.width_m: must be in (0, 100) m, not 0");
  EXPECT_EQ(ErrorOf(DefaultWith("height_m: 0.45", "height_m: 100")),
            "test.yaml: canvas.height_m: must be in (0, 100) m, not 100");
  EXPECT_EQ(ErrorOf(DefaultWith("history_s: 2.0", "history_s: 0")),
            "test.yaml: history_s: must be in (0, 600] s, not 0");
  EXPECT_EQ(ErrorOf(DefaultWith("max_extrapolation_s: 0.1", "max_extrapolation_s: 2")),
            "test.yaml: max_extrapolation_s: must be in [0, 1] s, not 2");
}

TEST(Config, RelativePathsResolveAgainstTheConfigFolder) {
  const std::string dir = testing::TempDir();
  const std::string path = dir + "/relative.yaml";
  {
    std::ofstream f(path);
    f << "source:\n  kind: images\n  cameras:\n    - {pattern: a/l_%04d.png}\n"
         "    - {pattern: /abs/r_%04d.png}\ncalibration: rig.yaml\n";
  }
  Result<DaemonConfig> c = LoadConfig(path);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->calibration, (std::filesystem::path(dir) / "rig.yaml").lexically_normal().string());
  EXPECT_EQ(c->source.cameras[1].pattern, "/abs/r_%04d.png");
  EXPECT_NE(c->source.cameras[0].pattern.find("a/l_%04d.png"), std::string::npos);
}

TEST(Config, TaughtColourIsStoredAndReadBack) {
  const std::string path = testing::TempDir() + "/teach.yaml";
  {
    std::ofstream f(path);
    f << EmbeddedDefaultConfigYaml();
  }
  MarkerColour c{"yellow", 20, 38, 90, 70};
  ASSERT_TRUE(StoreMarkerColours(path, {{"wand.tip", c}}).ok());
  Result<DaemonConfig> back = LoadConfig(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_DOUBLE_EQ(back->tracker.markers[3].colour.hue_min, 20);
  EXPECT_DOUBLE_EQ(back->tracker.markers[3].colour.sat_min, 90);
  EXPECT_EQ(back->tracker.markers[3].colour.name, "yellow");
  EXPECT_EQ(StoreMarkerColours(path, {{"nope", c}}).code(), StatusCode::kNotFound);
}

// A marker defined by its hue alone has a colour named after itself, which is
// no preset: storing it as `colour: <name>` made the next start fail.
TEST(Config, TaughtHueOnlyMarkerIsStoredWithoutAPresetName) {
  const std::string path = testing::TempDir() + "/teach_hue.yaml";
  std::ofstream(path) << "markers:\n  - {name: ball, hue: [170, 8], sat_min: 120, val_min: 60}\n"
                         "objects: [{name: ball, kind: point, markers: [ball]}]\n";
  Result<DaemonConfig> before = LoadConfig(path);
  ASSERT_TRUE(before.ok()) << before.status().ToString();
  MarkerSpec taught = before->tracker.markers[0];
  taught.colour.hue_min = 172;
  taught.colour.sat_min = 140;
  ASSERT_TRUE(StoreMarkerColours(path, {taught}).ok());
  Result<DaemonConfig> back = LoadConfig(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_DOUBLE_EQ(back->tracker.markers[0].colour.hue_min, 172);
  EXPECT_DOUBLE_EQ(back->tracker.markers[0].colour.sat_min, 140);
}

// Markers sharing a colour form one class; teaching one retunes all of them,
// and all must be stored or the reload finds the colour defined twice.
TEST(Config, TaughtSharedColourIsStoredForEveryMarkerOfTheClass) {
  const std::string path = testing::TempDir() + "/teach_shared.yaml";
  std::ofstream(path) << "markers:\n  - {name: a, colour: green}\n  - {name: b, colour: green}\n"
                         "objects: [{name: a, kind: point, markers: [a]},\n"
                         "          {name: b, kind: point, markers: [b]}]\n";
  Result<DaemonConfig> before = LoadConfig(path);
  ASSERT_TRUE(before.ok()) << before.status().ToString();
  std::vector<MarkerSpec> taught = before->tracker.markers;
  for (MarkerSpec& m : taught) m.colour.hue_min += 3;
  ASSERT_TRUE(StoreMarkerColours(path, taught).ok());
  Result<DaemonConfig> back = LoadConfig(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_DOUBLE_EQ(back->tracker.markers[0].colour.hue_min, taught[0].colour.hue_min);
  EXPECT_DOUBLE_EQ(back->tracker.markers[1].colour.hue_min, taught[1].colour.hue_min);
}

// The new text is parsed before it replaces the file: a colour the parser
// refuses leaves the old file, byte for byte.
TEST(Config, StoredColourThatDoesNotParseLeavesTheFile) {
  const std::string path = testing::TempDir() + "/teach_bad.yaml";
  const std::string text =
      "markers:\n  - {name: a, colour: green}\n"
      "objects: [{name: a, kind: point, markers: [a]}]\n";
  std::ofstream(path) << text;
  MarkerColour bad{"green", 200, 30, 50, 50};  // hue beyond 180
  const Status s = StoreMarkerColours(path, {{"a", bad}});
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("hue"), std::string::npos) << s.ToString();
  std::ifstream f(path);
  const std::string after((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_EQ(after, text);
}

// ---- calibration: an OpenCV stereo file (cvbar-calib stereo's stereo.yml).

class StereoCalibrationConfig : public testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::testing::TempDir() + "/cvbar_config_stereo_" + std::to_string(getpid());
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  // What cvbar-calib stereo writes: camera 2 is 0.3 m along camera 1's +x
  // (T = -R * centre), turned 0.1 rad about y; `coefficients` per D.
  std::string WriteStereo(int coefficients = 5) const {
    const std::string path = dir_ + "/stereo.yml";
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    const double a = 0.1;
    const cv::Mat R = (cv::Mat_<double>(3, 3) << std::cos(a), 0, std::sin(a), 0, 1, 0, -std::sin(a),
                       0, std::cos(a));
    const cv::Mat c2 = (cv::Mat_<double>(3, 1) << 0.3, 0, 0);
    const cv::Mat K = (cv::Mat_<double>(3, 3) << 600, 0, 319.5, 0, 600, 239.5, 0, 0, 1);
    fs << "K1" << K << "D1" << cv::Mat::zeros(1, coefficients, CV_64F) << "K2" << K << "D2"
       << cv::Mat::zeros(1, coefficients, CV_64F);
    fs << "R" << R << "T" << cv::Mat(-R * c2) << "E" << cv::Mat::eye(3, 3, CV_64F) << "F"
       << cv::Mat::eye(3, 3, CV_64F);
    fs << "image_width" << 640 << "image_height" << 480 << "rms" << 0.2;
    return path;
  }
  Result<DaemonConfig> Parse(const std::string& extra) const {
    return ParseConfig(
        "source:\n  kind: images\n  cameras:\n    - {name: east, pattern: e_%04d.png}\n"
        "    - {name: west, pattern: w_%04d.png}\ncalibration: stereo.yml\n" +
            extra,
        "trackd.yaml", dir_);
  }
  std::string dir_;
};

TEST_F(StereoCalibrationConfig, BecomesATwoCameraRigNamedAfterTheSource) {
  WriteStereo();
  Result<DaemonConfig> c = Parse("");
  ASSERT_TRUE(c.ok()) << c.status().message();
  Result<Rig> rig = LoadCalibrationRig(*c);
  ASSERT_TRUE(rig.ok()) << rig.status().message();
  ASSERT_EQ(rig->cameras.size(), 2u);
  EXPECT_EQ(rig->cameras[0].name, "east");
  EXPECT_EQ(rig->cameras[1].name, "west");
  // Camera 1's frame is the world.
  EXPECT_NEAR(rig->cameras[0].CentreInWorld().norm(), 0, 1e-12);
  EXPECT_NEAR((rig->cameras[1].CentreInWorld() - Eigen::Vector3d(0.3, 0, 0)).norm(), 0, 1e-12);
  EXPECT_EQ(rig->cameras[1].width, 640);
  EXPECT_EQ(rig->cameras[1].K(0, 0), 600);
}

TEST_F(StereoCalibrationConfig, CanvasPoseOfCameraOnePlacesTheRig) {
  WriteStereo();
  // Camera 1 at (-0.15, 0.25, 0.05) looking along canvas +z, image up = +y.
  Result<DaemonConfig> c = Parse(
      "calibration_canvas_from_camera1: {R: [-1, 0, 0, 0, -1, 0, 0, 0, 1], "
      "t: [-0.15, 0.25, 0.05]}\n");
  ASSERT_TRUE(c.ok()) << c.status().message();
  Result<Rig> rig = LoadCalibrationRig(*c);
  ASSERT_TRUE(rig.ok()) << rig.status().message();
  EXPECT_NEAR((rig->cameras[0].CentreInWorld() - Eigen::Vector3d(-0.15, 0.25, 0.05)).norm(), 0,
              1e-12);
  // 0.3 m along camera 1's +x, which is canvas -x.
  EXPECT_NEAR((rig->cameras[1].CentreInWorld() - Eigen::Vector3d(-0.45, 0.25, 0.05)).norm(), 0,
              1e-12);
}

TEST_F(StereoCalibrationConfig, BadInputIsNamed) {
  EXPECT_EQ(Parse("calibration_canvas_from_camera1: {R: [1, 0, 0, 0, 1, 0, 0, 0, 2], t: [0, 0, "
                  "0]}\n")
                .status()
                .message(),
            "trackd.yaml: calibration_canvas_from_camera1.R: not a rotation matrix (orthonormal, "
            "determinant +1)");
  EXPECT_EQ(Parse("calibration_canvas_from_camera1: {R: [1, 0, 0, 0, 1, 0, 0, 0, 1]}\n")
                .status()
                .message(),
            "trackd.yaml: calibration_canvas_from_camera1.t: missing");
  EXPECT_EQ(Parse("calibration_canvas_from_camera1: {R: [1, 0, 0, 0, 1, 0, 0, 0, 1], t: [0, 0, "
                  "0], q: 1}\n")
                .status()
                .message(),
            "trackd.yaml: calibration_canvas_from_camera1.q: unknown field");
  // A rational stereo file cannot be a rig.
  WriteStereo(8);
  Result<DaemonConfig> c = Parse("");
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(LoadCalibrationRig(*c).status().message(),
            c->calibration +
                ": D1: 8 distortion coefficients (rational model): a rig holds the "
                "5-coefficient model only (calibrate with --model 5)");
  // A truncated one names the file and the key.
  WriteStereo();
  std::filesystem::resize_file(dir_ + "/stereo.yml", 200);
  const std::string m = LoadCalibrationRig(*c).status().message();
  EXPECT_EQ(m.rfind(c->calibration + ": ", 0), 0u) << m;
  EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  // A canvas pose is for stereo files only.
  std::ofstream(dir_ + "/stereo.yml") << "cameras: []\n";
  c = Parse("calibration_canvas_from_camera1: {R: [1, 0, 0, 0, 1, 0, 0, 0, 1], t: [0, 0, 0]}\n");
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(LoadCalibrationRig(*c).status().message(),
            "trackd.yaml: calibration_canvas_from_camera1: only for an OpenCV stereo file, but " +
                c->calibration + " is a rig file");
}

}  // namespace
}  // namespace cvbar
