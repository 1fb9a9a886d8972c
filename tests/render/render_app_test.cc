// cvbar-render's option parsing and its one entry point, run in-process.
#include "client/render/render_app.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <vector>

#include "client/render/screen_config.h"
#include "tests/render/test_canvas.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

Result<RenderAppOptions> Parse(std::vector<const char*> args) {
  args.insert(args.begin(), "cvbar-render");
  return ParseRenderAppArgs(static_cast<int>(args.size()), args.data());
}

TEST(RenderAppArgs, Defaults) {
  Result<RenderAppOptions> o = Parse({});
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_EQ(o->connect, "127.0.0.1:7700");
  EXPECT_FALSE(o->head.has_value());
  EXPECT_EQ(o->volume_path, kDefaultVolumePath);
  EXPECT_EQ(o->frames, 1);
  EXPECT_EQ(o->out_dir, "out");
  EXPECT_EQ(o->width, 640);
  EXPECT_EQ(o->height, 480);
  EXPECT_DOUBLE_EQ(o->ipd_m, 0.064);
  EXPECT_DOUBLE_EQ(o->volume_scale, 1.0);
  EXPECT_EQ(o->object, "head");
  EXPECT_TRUE(o->dvr.empty_space_skipping);
  EXPECT_DOUBLE_EQ(o->complete_timeout_s, 30);  // a still picture waits at most 30 s
}

TEST(RenderAppArgs, ParsesEveryOption) {
  Result<RenderAppOptions> o = Parse({"--connect",
                                      "10.0.0.2:7701",
                                      "--head",
                                      "0.1,-0.2,0.7",
                                      "--volume",
                                      "a.nii",
                                      "--frames",
                                      "5",
                                      "--out",
                                      "dir",
                                      "--width",
                                      "320",
                                      "--height",
                                      "200",
                                      "--canvas-width",
                                      "1.6",
                                      "--canvas-height",
                                      "1.0",
                                      "--ipd",
                                      "0.06",
                                      "--volume-scale",
                                      "2",
                                      "--volume-center",
                                      "0,0,-0.1",
                                      "--object",
                                      "viewer",
                                      "--step",
                                      "0.5",
                                      "--no-skip",
                                      "--shading",
                                      "--pose-timeout-ms",
                                      "50"});
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_EQ(o->connect, "10.0.0.2:7701");
  ASSERT_TRUE(o->head.has_value());
  EXPECT_DOUBLE_EQ(o->head->y(), -0.2);
  EXPECT_EQ(o->frames, 5);
  EXPECT_EQ(o->width, 320);
  EXPECT_DOUBLE_EQ(o->canvas_height_m, 1.0);
  EXPECT_DOUBLE_EQ(o->volume_center.z(), -0.1);
  EXPECT_EQ(o->object, "viewer");
  EXPECT_FALSE(o->dvr.empty_space_skipping);
  EXPECT_TRUE(o->dvr.shading);
  EXPECT_DOUBLE_EQ(o->dvr.step_voxels, 0.5);
  EXPECT_EQ(o->pose_timeout_ms, 50);

  Result<RenderAppOptions> raw =
      Parse({"--volume", "v.raw", "--raw-dims", "64,32,16", "--raw-type", "u16", "--raw-spacing-mm",
             "0.5,0.5,2", "--raw-big-endian"});
  ASSERT_TRUE(raw.ok()) << raw.status().ToString();
  ASSERT_TRUE(raw->raw.has_value());
  EXPECT_EQ(raw->raw->path, "v.raw");
  EXPECT_EQ(raw->raw->dims, (std::array<int, 3>{64, 32, 16}));
  EXPECT_EQ(raw->raw->type, VoxelType::kU16);
  EXPECT_NEAR(raw->raw->spacing_m.z(), 0.002, 1e-12);
  EXPECT_TRUE(raw->raw->big_endian);
}

TEST(RenderAppArgs, NamesTheBadOption) {
  auto message = [](std::vector<const char*> a) { return Parse(a).status().message(); };
  EXPECT_NE(message({"--frames", "0"}).find("--frames"), std::string::npos);
  EXPECT_NE(message({"--frames", "x"}).find("--frames"), std::string::npos);
  EXPECT_NE(message({"--head", "1,2"}).find("--head"), std::string::npos);
  EXPECT_NE(message({"--head", "0,0,-1"}).find("--head"), std::string::npos);
  EXPECT_NE(message({"--width"}).find("--width: needs a value"), std::string::npos);
  EXPECT_NE(message({"--frobnicate"}).find("--frobnicate: unknown option"), std::string::npos);
  EXPECT_NE(message({"--connect", "nohost"}).find("--connect"), std::string::npos);
  EXPECT_NE(message({"--canvas-width", "1"}).find("give both"), std::string::npos);
  EXPECT_NE(message({"--raw-dims", "4,4,4", "--raw-type", "q8"}).find("q8"), std::string::npos);
  EXPECT_NE(message({"--ipd", "2"}).find("--ipd"), std::string::npos);
  EXPECT_EQ(message({"--config", "r.yaml", "--canvas", "c.yml"}),
            "--config/--canvas: give one (the config names its canvas file)");
  EXPECT_EQ(message({"--canvas", "c.yml", "--canvas-width", "1", "--canvas-height", "1"}),
            "--canvas-width/--canvas-height: the canvas file gives the canvas");
}

TEST(RenderAppArgs, ParsesProjectorAndDeviceOptions) {
  Result<RenderAppOptions> o = Parse({"--canvas", "c.yml", "--device", "llvm", "--list-devices"});
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_EQ(o->canvas_path, "c.yml");
  EXPECT_EQ(o->device, "llvm");
  EXPECT_TRUE(o->list_devices);
  o = Parse({"--config", "render.yaml", "--device", "0"});
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_EQ(o->config_path, "render.yaml");
  EXPECT_EQ(o->device, "0");
  EXPECT_FALSE(o->list_devices);
}

TEST(RenderAppArgs, HelpListsEveryOption) {
  Result<RenderAppOptions> o = Parse({"--help"});
  ASSERT_TRUE(o.ok());
  EXPECT_TRUE(o->help);
  const std::string usage = RenderAppUsage();
  for (const char* flag : {"--connect",
                           "--head",
                           "--volume",
                           "--frames",
                           "--out",
                           "--width",
                           "--height",
                           "--canvas-width",
                           "--canvas-height",
                           "--ipd",
                           "--volume-scale",
                           "--object",
                           "--help",
                           "--volume-center",
                           "--raw-dims",
                           "--raw-type",
                           "--raw-spacing-mm",
                           "--raw-big-endian",
                           "--step",
                           "--no-skip",
                           "--shading",
                           "--pose-timeout-ms",
                           "--log-level",
                           "--canvas",
                           "--config",
                           "--list-devices",
                           "--device"}) {
    EXPECT_NE(usage.find(flag), std::string::npos) << flag;
  }
}

TEST(RenderAppMain, HelpExitsZeroAndABadOptionIsOneLineAndExitTwo) {
  auto run = [](std::vector<const char*> args, std::string* out, std::string* err) {
    args.insert(args.begin(), "cvbar-render");
    testing::internal::CaptureStdout();
    testing::internal::CaptureStderr();
    const int rc = RenderAppMain(static_cast<int>(args.size()), args.data());
    *out = testing::internal::GetCapturedStdout();
    *err = testing::internal::GetCapturedStderr();
    return rc;
  };
  std::string out, err;
  EXPECT_EQ(run({"--help"}, &out, &err), 0);
  EXPECT_EQ(out, RenderAppUsage());
  EXPECT_EQ(out.rfind("usage: cvbar-render [options]\n", 0), 0u) << out;
  EXPECT_EQ(err, "");
  EXPECT_EQ(run({"--frames", "2", "--frobnicate"}, &out, &err), 2);
  EXPECT_EQ(err, "cvbar-render: --frobnicate: unknown option (see --help)\n");
  EXPECT_EQ(out, "");
  EXPECT_EQ(run({"--head", "1,2"}, &out, &err), 2);
  EXPECT_EQ(err, "cvbar-render: --head: '1,2' is not X,Y,Z (see --help)\n");
  EXPECT_EQ(run({"--frames", "0"}, &out, &err), 2);  // Check() after parsing
  EXPECT_EQ(err, "cvbar-render: --frames: must be >= 1 (see --help)\n");
  EXPECT_EQ(run({"--connect", "host:http"}, &out, &err), 2);
  EXPECT_EQ(err,
            "cvbar-render: --connect: 'host:http': the port must be in [1, 65535] (see --help)\n");
}

using cvbar::testing_util::TempDir;

TEST(RenderApp, RendersPngPairsWithAFixedHead) {
  if (!std::filesystem::exists(kDefaultVolumePath))
    GTEST_FAIL() << kDefaultVolumePath << " missing";
  TempDir dir;
  const std::string out = dir.path() + "/frames";
  Result<RenderAppOptions> o = Parse({"--head", "0.02,0.01,0.6", "--frames", "2", "--width", "64",
                                      "--height", "48", "--out", out.c_str()});
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  testing::internal::CaptureStdout();
  testing::internal::CaptureStderr();
  const int rc = RunRenderApp(*o);
  const std::string stdout_text = testing::internal::GetCapturedStdout();
  const std::string stderr_text = testing::internal::GetCapturedStderr();
  if (rc != 0 && stderr_text.find("no Vulkan") != std::string::npos) GTEST_FAIL() << stderr_text;
  ASSERT_EQ(rc, 0) << stderr_text;
  EXPECT_NE(stdout_text.find("render: 2 stereo frames, "), std::string::npos) << stdout_text;
  EXPECT_NE(stdout_text.find("stereo frames/s, coverage "), std::string::npos) << stdout_text;
  EXPECT_NE(stdout_text.find(" s per stereo frame (64x48 per eye, device "), std::string::npos);
  EXPECT_NE(stdout_text.find("(0.020, 0.010, 0.600)"), std::string::npos) << stdout_text;
  for (const char* name : {"frame_0000_left.png", "frame_0000_right.png", "frame_0001_left.png",
                           "frame_0001_right.png"}) {
    std::ifstream f(out + "/" + name, std::ios::binary);
    ASSERT_TRUE(f.good()) << name;
    char magic[8] = {};
    f.read(magic, 8);
    EXPECT_EQ(std::string(magic + 1, 3), "PNG") << name;
  }
  // Written atomically: no temporary file is left behind.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(out)) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 4);
}

TEST(RenderAppArgs, SinkOrbitAndTargetFps) {
  Result<RenderAppOptions> o = Parse(
      {"--sink", "raw", "--out", "/tmp/x.rgba", "--head-path", "orbit", "--target-fps", "20"});
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_EQ(o->sink, SinkKind::kRaw);
  EXPECT_EQ(o->head_path, "orbit");
  EXPECT_DOUBLE_EQ(o->target_fps, 20);
  EXPECT_EQ(Parse({}).value().sink, SinkKind::kPng);
  EXPECT_EQ(Parse({}).value().target_fps, 0);
  EXPECT_EQ(Parse({"--sink", "jpeg"}).status().message(),
            "--sink: 'jpeg' is not png, raw, shm, null or display");
  EXPECT_EQ(Parse({"--head-path", "spiral"}).status().message(),
            "--head-path: 'spiral' is not orbit");
  EXPECT_EQ(Parse({"--target-fps", "-1"}).status().message(),
            "--target-fps: must be in [0, 1000] (0 = fixed sampling)");
  EXPECT_EQ(Parse({"--head-path", "orbit", "--head", "0,0,0.6"}).status().message(),
            "--head-path: give it or --head, not both");
}

TEST(RenderApp, OrbitIsRepeatableAndInFrontOfTheCanvas) {
  for (int f = 0; f < 240; ++f) {
    const Eigen::Vector3d p = OrbitHeadPosition(f);
    EXPECT_GT(p.z(), 0.5) << f;
    EXPECT_EQ(p, OrbitHeadPosition(f + 240)) << f;
  }
  EXPECT_GT((OrbitHeadPosition(60) - OrbitHeadPosition(0)).norm(), 0.1);
}

// Raw sink: one 32-byte header and width * height * 4 bytes per viewport.
TEST(RenderApp, RawSinkWritesHeaderedFramesOnTheOrbit) {
  if (!std::filesystem::exists(kDefaultVolumePath))
    GTEST_FAIL() << kDefaultVolumePath << " missing";
  TempDir dir;
  const std::string out = dir.path() + "/frames.rgba";
  Result<RenderAppOptions> o =
      Parse({"--head-path", "orbit", "--frames", "3", "--width", "40", "--height", "30", "--sink",
             "raw", "--out", out.c_str(), "--target-fps", "1000"});
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  testing::internal::CaptureStdout();
  testing::internal::CaptureStderr();
  const int rc = RunRenderApp(*o);
  const std::string stdout_text = testing::internal::GetCapturedStdout();
  const std::string stderr_text = testing::internal::GetCapturedStderr();
  ASSERT_EQ(rc, 0) << stderr_text;
  EXPECT_NE(stdout_text.find("render: adaptive sampling to 1000.0 stereo frames/s: "),
            std::string::npos)
      << stdout_text;
  std::ifstream f(out, std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  const size_t record = RawSink::kHeaderBytes + 40 * 30 * 4;
  ASSERT_EQ(bytes.size(), 3 * 2 * record);
  auto u32 = [&](size_t at) {
    uint32_t v = 0;
    for (int i = 3; i >= 0; --i) v = (v << 8) | uint8_t(bytes[at + i]);
    return v;
  };
  for (int r = 0; r < 6; ++r) {
    const size_t at = r * record;
    EXPECT_EQ(std::string(&bytes[at], 4), "CVBF");
    EXPECT_EQ(u32(at + 4), RawSink::kHeaderBytes);
    EXPECT_EQ(u32(at + 8), uint32_t(r / 2));   // frame index
    EXPECT_EQ(u32(at + 16), uint32_t(r % 2));  // viewport
    EXPECT_EQ(u32(at + 20), 40u);
    EXPECT_EQ(u32(at + 24), 30u);
    EXPECT_EQ(u32(at + 28), 160u);
  }
}

TEST(RenderApp, RawSinkNamesAnUnwritablePath) {
  Result<std::unique_ptr<RawSink>> s = RawSink::Create("/nonexistent-dir/x.rgba");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("/nonexistent-dir/x.rgba: cannot open for raw frames"),
            std::string::npos)
      << s.status().message();
}

// A display process that goes away: the write fails with a message naming
// the pipe (SIGPIPE ignored, as RunRenderApp does for the raw sink).
TEST(RenderApp, RawSinkReportsAClosedReader) {
  std::signal(SIGPIPE, SIG_IGN);
  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  const std::string path = "/dev/fd/" + std::to_string(fds[1]);
  Result<std::unique_ptr<RawSink>> sink = RawSink::Create(path);
  ASSERT_TRUE(sink.ok()) << sink.status().ToString();
  close(fds[0]);
  close(fds[1]);
  std::vector<uint8_t> pixels(8 * 4 * 4, 7);
  RgbaImageView image{8, 4, 8 * 4, pixels.data()};
  StereoFrame frame;
  frame.viewports.resize(2);
  Status s = (*sink)->Consume(frame, 0, image);
  if (s.ok()) s = (*sink)->EndFrame(frame);  // buffered until the flush
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message().rfind(path + ": ", 0), 0u) << s.message();
  EXPECT_NE(s.message().find("Broken pipe"), std::string::npos) << s.message();
}

TEST(RenderApp, FailsWithOneLineNamingTheProblem) {
  TempDir dir;
  const std::string missing = dir.path() + "/missing.nii.gz";
  Result<RenderAppOptions> o =
      Parse({"--head", "0,0,0.6", "--volume", missing.c_str(), "--out", dir.path().c_str()});
  ASSERT_TRUE(o.ok());
  testing::internal::CaptureStderr();
  EXPECT_EQ(RunRenderApp(*o), 1);
  std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("cvbar-render: " + missing + ": cannot open"), std::string::npos) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;

  // Nobody listens on port 1.
  Result<RenderAppOptions> c = Parse({"--connect", "127.0.0.1:1", "--out", dir.path().c_str()});
  ASSERT_TRUE(c.ok());
  testing::internal::CaptureStderr();
  EXPECT_EQ(RunRenderApp(*c), 1);
  err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("cvbar-render: cannot connect to cvbar-trackd"), std::string::npos) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
}

// The PNG's IHDR width and height.
std::pair<int, int> PngSize(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  unsigned char h[24] = {};
  f.read(reinterpret_cast<char*>(h), 24);
  auto be32 = [&](int at) {
    return (h[at] << 24) | (h[at + 1] << 16) | (h[at + 2] << 8) | h[at + 3];
  };
  return {be32(16), be32(20)};
}

struct RunOutput {
  int rc = 0;
  std::string out, err;
};

// Runs the app; err keeps stderr without the log lines ("[0.000 info ...").
RunOutput RunApp(const RenderAppOptions& o) {
  testing::internal::CaptureStdout();
  testing::internal::CaptureStderr();
  RunOutput r;
  r.rc = RunRenderApp(o);
  r.out = testing::internal::GetCapturedStdout();
  std::istringstream err(testing::internal::GetCapturedStderr());
  for (std::string line; std::getline(err, line);)
    if (line.rfind("[", 0) != 0) r.err += line + "\n";
  return r;
}

// Needs the Vulkan device (lavapipe): fails without one.
TEST(RenderApp, CanvasFileWarpsIntoProjectorImagesAndPrintsTheWarpTime) {
  TempDir dir;
  const std::string canvas = dir.path() + "/canvas.yml", out = dir.path() + "/frames";
  WriteTestCanvas(canvas);
  const std::string volume = WriteTestVolume(dir.path());
  Result<RenderAppOptions> o =
      Parse({"--head", "0.02,0.01,0.6", "--frames", "2", "--width", "80", "--height", "60",
             "--volume", volume.c_str(), "--raw-dims", "16,16,16", "--raw-spacing-mm", "8,8,8",
             "--canvas", canvas.c_str(), "--out", out.c_str()});
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  RunOutput r = RunApp(*o);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("render: 2 stereo frames, "), std::string::npos) << r.out;
  double warp_ms = -1;
  const size_t at = r.out.find(", warp ");
  ASSERT_NE(at, std::string::npos) << r.out;
  EXPECT_EQ(std::sscanf(r.out.c_str() + at, ", warp %lf ms", &warp_ms), 1) << r.out;
  EXPECT_GT(warp_ms, 0) << r.out;
  // Two projectors: passive stereo, p0 left, p1 right, each its projector's size.
  for (const char* name : {"frame_0000_left.png", "frame_0000_p1_right.png", "frame_0001_left.png",
                           "frame_0001_p1_right.png"}) {
    EXPECT_EQ(PngSize(out + "/" + name), std::make_pair(64, 48)) << name;
  }
  EXPECT_FALSE(std::filesystem::exists(out + "/frame_0000_right.png"));

  // The same through a config: projector 0 with both eyes.
  const std::string config = dir.path() + "/render.yaml";
  std::ofstream(config) << "canvas: canvas.yml\noutputs:\n"
                           "  - {projector: 0, eye: left, size: [64, 48]}\n"
                           "  - {projector: 0, eye: right, offset: [64, 0]}\n";
  o->canvas_path.clear();
  o->config_path = config;
  o->out_dir = dir.path() + "/config_frames";
  r = RunApp(*o);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(PngSize(o->out_dir + "/frame_0000_left.png"), std::make_pair(64, 48));
  EXPECT_EQ(PngSize(o->out_dir + "/frame_0000_right.png"), std::make_pair(64, 48));
}

TEST(RenderApp, BadScreenConfigsFailInOneLineNamingTheField) {
  TempDir dir;
  const std::string canvas = dir.path() + "/canvas.yml";
  WriteTestCanvas(canvas);
  const std::string volume = WriteTestVolume(dir.path());
  const std::string config = dir.path() + "/render.yaml";
  auto run_with = [&](const std::string& yaml) {
    std::ofstream(config) << yaml;
    Result<RenderAppOptions> o =
        Parse({"--head", "0,0,0.6", "--volume", volume.c_str(), "--raw-dims", "16,16,16",
               "--config", config.c_str(), "--out", (dir.path() + "/f").c_str()});
    EXPECT_TRUE(o.ok());
    RunOutput r = RunApp(*o);
    EXPECT_EQ(r.rc, 1) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    return r.err;
  };
  const std::string p = "cvbar-render: " + config + ": ";
  EXPECT_EQ(run_with("canvas: missing.yml\noutputs:\n  - {projector: 0, eye: left}\n")
                .rfind(p + "canvas: " + dir.path() + "/missing.yml: ", 0),
            0u);
  EXPECT_EQ(run_with("canvas: canvas.yml\noutputs:\n  - {projector: 0, eye: left}\n"
                     "  - {projector: 2, eye: right}\n"),
            p + "outputs[1].projector: 2 is out of range (" + canvas + " has 2 projectors)\n");
  EXPECT_EQ(
      run_with("canvas: canvas.yml\noutputs:\n  - {projector: 1, eye: left, size: [800, 600]}\n"),
      p + "outputs[0].size: 800x600, projector 1 of " + canvas + " is 64x48\n");
  EXPECT_EQ(run_with("canvas: canvas.yml\noutputs:\n  - {projector: 0, eye: middle}\n"),
            p + "outputs[0].eye: 'middle' is not left or right\n");
  EXPECT_EQ(run_with("canvas: canvas.yml\noutputs:\n  - {projector: 0, eye: left}\n"
                     "  - {projector: 0, eye: left}\n"),
            p + "outputs[1]: projector 0 left is listed twice\n");
  EXPECT_EQ(run_with("canvas: canvas.yml\noutputs:\n  - {projector: 0, eye: left, zoom: 2}\n"),
            p + "outputs[0].zoom: unknown field (projector, eye, offset, size, screen, present)\n");
  EXPECT_EQ(run_with("canvas: canvas.yml\noutputs: []\n"),
            p + "outputs: needs 1 to 16 outputs, has 0\n");
  EXPECT_NE(run_with("canvas: [unclosed\n").find(p + "not YAML: line "), std::string::npos);

  // A missing config file, and a --canvas file that is not one.
  Result<RenderAppOptions> o =
      Parse({"--head", "0,0,0.6", "--config", (dir.path() + "/no.yaml").c_str()});
  ASSERT_TRUE(o.ok());
  RunOutput r = RunApp(*o);
  EXPECT_EQ(r.rc, 1);
  EXPECT_EQ(r.err.rfind("cvbar-render: " + dir.path() + "/no.yaml: ", 0), 0u) << r.err;
  const std::string not_canvas = dir.path() + "/not_canvas.yml";
  std::ofstream(not_canvas) << "%YAML:1.0\na: 1\n";
  o = Parse({"--head", "0,0,0.6", "--canvas", not_canvas.c_str()});
  ASSERT_TRUE(o.ok());
  r = RunApp(*o);
  EXPECT_EQ(r.rc, 1);
  EXPECT_EQ(r.err, "cvbar-render: " + not_canvas + ": format: missing or not cvbar.canvas.v1\n");
}

TEST(RenderApp, ListsDevicesAndRejectsAnUnknownDevice) {
  Result<RenderAppOptions> o = Parse({"--list-devices"});
  ASSERT_TRUE(o.ok());
  RunOutput r = RunApp(*o);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(r.out.rfind("0: ", 0), 0u) << r.out;  // at least lavapipe
  EXPECT_NE(r.out.find(", driver "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(", Vulkan 1."), std::string::npos) << r.out;

  TempDir dir;
  const std::string volume = WriteTestVolume(dir.path());
  for (const char* device : {"99", "no-such-gpu"}) {
    o = Parse({"--head", "0,0,0.6", "--volume", volume.c_str(), "--raw-dims", "16,16,16",
               "--device", device, "--out", dir.path().c_str()});
    ASSERT_TRUE(o.ok());
    r = RunApp(*o);
    EXPECT_EQ(r.rc, 1);
    EXPECT_EQ(
        r.err.rfind("cvbar-render: no Vulkan device with compute and Vulkan 1.2 (looked for ", 0),
        0u)
        << r.err;
    EXPECT_NE(r.err.find(device), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
}

}  // namespace
}  // namespace cvbar
