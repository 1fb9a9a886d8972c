// The per-projector displacement warp on the local Vulkan device (Mesa
// lavapipe here): the GPU pass against the CPU reference warp of the same
// DVR image, for a synthetic canvas file with an analytic bend, and the
// canvas file of `cvbar-calib canvas --simulate`. Needs a Vulkan device:
// fails, never skips, without one.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "calib/canvas_file.h"
#include "client/render/output_sink.h"
#include "client/render/volume_renderer.h"
#include "client/render/warp_stage.h"
#include "tests/integration/process_util.h"
#include "tests/render/capture_sink.h"
#include "tests/render/golden.h"
#include "tests/render/render_fixture.h"

namespace cvbar {
namespace {

constexpr int kW = 160, kH = 120;   // DVR image per eye
constexpr int kPW = 96, kPH = 72;   // projector
constexpr int kInvalidColumns = 8;  // projector columns marked invalid

// A 32^3 checkerboard of 8-voxel cubes, two grey levels: sharp edges, so a
// misplaced sample shows.
Volume Checkerboard() {
  Volume v;
  v.dims = {32, 32, 32};
  v.spacing_m = Eigen::Vector3d::Constant(0.006);
  v.voxels.resize(v.voxel_count());
  for (int k = 0; k < 32; ++k)
    for (int j = 0; j < 32; ++j)
      for (int i = 0; i < 32; ++i)
        v.voxels[i + 32 * (j + 32 * k)] = ((i / 8 + j / 8 + k / 8) % 2) ? 230 : 90;
  return v;
}

TransferFunction Ramp() {
  return TransferFunction::FromPoints(
      {{0.0, {0, 0, 0, 0}}, {0.3, {0.2, 0.4, 1.0, 0.05}}, {1.0, {1.0, 0.8, 0.3, 0.3}}});
}

// The canvas file's usable rectangle (off-centre on purpose).
CanvasRect TestRect() { return {-0.18, -0.14, 0.22, 0.16}; }

// projector_to_canvas: a smooth bend that overshoots the rectangle a bit at
// the edges (those pixels must come out black), the first columns invalid.
CanvasCalibration SyntheticCanvas() {
  const CanvasRect r = TestRect();
  CanvasCalibration c;
  c.x0 = r.x0;
  c.y0 = r.y0;
  c.x1 = r.x1;
  c.y1 = r.y1;
  c.pixels_per_metre = 100;
  for (int p = 0; p < 2; ++p) {
    ProjectorCalibration pc;
    pc.name = "p" + std::to_string(p);
    pc.width = kPW;
    pc.height = kPH;
    const int rows = int(std::lround((r.y1 - r.y0) * 100)),
              cols = int(std::lround((r.x1 - r.x0) * 100));
    pc.canvas_to_projector = cv::Mat(rows, cols, CV_32FC2, cv::Scalar(0, 0));
    pc.canvas_valid = cv::Mat(rows, cols, CV_8U, cv::Scalar(0));
    pc.projector_to_canvas = cv::Mat(kPH, kPW, CV_32FC2);
    pc.projector_valid = cv::Mat(kPH, kPW, CV_8U, cv::Scalar(1));
    for (int v = 0; v < kPH; ++v)
      for (int u = 0; u < kPW; ++u) {
        const double s = (u + 0.5) / kPW, t = (v + 0.5) / kPH;
        const double x = r.x0 - 0.01 + (r.x1 - r.x0 + 0.02) * s + 0.01 * std::sin(3.0 * t + p);
        const double y = r.y1 + 0.005 - (r.y1 - r.y0 + 0.01) * t + 0.008 * std::cos(2.0 * s);
        pc.projector_to_canvas.at<cv::Vec2f>(v, u) = cv::Vec2f(float(x), float(y));
        if (u < kInvalidColumns) pc.projector_valid.at<uint8_t>(v, u) = 0;
      }
    c.projectors.push_back(std::move(pc));
  }
  return c;
}

// Jitter 0: the two renderers must produce the same DVR image.
std::unique_ptr<VolumeRenderer> CheckerRenderer() {
  return MakeRenderer(TestRendererOptions(kW, kH), Checkerboard(), Ramp());
}

StereoFrame MakeFrame(const CanvasRect& rect) {
  StereoRigOptions rig = TestRig(kW, kH);
  rig.canvas = rect.Geometry();
  return MakeStereoFrame(rig, {0.03, 0.02, 0.6});
}

SceneState Scene() {
  SceneState s;
  s.volume.center_in_world = {0.02, 0.01, 0};
  s.volume.scale = 1.0;
  return s;
}

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("cvbar_warp_test_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

// The GPU warp against the CPU reference: every channel within 2 levels.
::testing::AssertionResult MatchesReference(const std::string& name, const RgbaImageView& got,
                                            const std::vector<uint8_t>& want) {
  return ImagesMatch(name, got, ViewOf(want, got.width, got.height), {.max_diff = 2});
}

TEST(Warp, GpuPassEqualsCpuReferenceAndBlacksOutInvalidPixels) {
  const std::string path = TempPath("canvas.yml");
  ASSERT_TRUE(WriteCanvasCalibration(SyntheticCanvas(), path).ok());
  Result<CanvasCalibration> canvas = LoadCanvasCalibration(path);
  std::filesystem::remove(path);
  ASSERT_TRUE(canvas.ok()) << canvas.status().ToString();
  const CanvasRect rect = CanvasRect::Of(*canvas);
  std::vector<WarpMap> maps;
  for (const ProjectorCalibration& p : canvas->projectors) {
    Result<WarpMap> m = WarpMapFromProjector(p);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    maps.push_back(std::move(m).value());
  }

  const StereoFrame frame = MakeFrame(rect);
  std::unique_ptr<VolumeRenderer> plain = CheckerRenderer();
  std::unique_ptr<VolumeRenderer> warped = CheckerRenderer();
  ASSERT_TRUE(plain && warped);
  Result<std::unique_ptr<WarpStage>> stage = WarpStage::Create(warped->device(), maps, rect);
  ASSERT_TRUE(stage.ok()) << stage.status().ToString();
  WarpStage* warp = stage->get();
  ASSERT_TRUE(warped->AppendStage(std::move(stage).value()).ok());

  CaptureSink source, out;
  ASSERT_TRUE(plain->RenderFrame(frame, Scene(), &source).ok());
  Status s = warped->RenderFrame(frame, Scene(), &out);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_GE(warp->LastFrameNs(), 0);  // lavapipe has timestamps

  for (int v = 0; v < 2; ++v) {
    const RgbaImageView got = out.View(v);
    ASSERT_EQ(got.width, kPW);
    ASSERT_EQ(got.height, kPH);
    const std::vector<uint8_t> want = WarpReference(source.View(v), rect, maps[v]);
    EXPECT_TRUE(MatchesReference("projector" + std::to_string(v), got, want));
    int lit = 0, outside = 0;
    for (int y = 0; y < kPH; ++y)
      for (int x = 0; x < kPW; ++x) {
        const uint8_t* p = got.row(y) + 4 * x;
        const bool black = p[0] == 0 && p[1] == 0 && p[2] == 0;
        if (x < kInvalidColumns) {
          EXPECT_TRUE(black) << "invalid pixel " << x << "," << y;
        }
        const cv::Vec2f c = canvas->projectors[v].projector_to_canvas.at<cv::Vec2f>(y, x);
        if (c[0] < rect.x0 || c[0] > rect.x1 || c[1] < rect.y0 || c[1] > rect.y1) {
          ++outside;
          EXPECT_TRUE(black) << "pixel outside the canvas rectangle " << x << "," << y;
        }
        lit += black ? 0 : 1;
      }
    EXPECT_GT(outside, 0);  // the bend overshoots: the outside test is exercised
    EXPECT_GT(lit, kPW * kPH / 10) << "the volume shows through the warp";
  }
}

// The real file of `cvbar-calib canvas --simulate` (two projectors, a
// bent canvas): loads, the DVR renders its usable rectangle, the warp shows
// the volume on both projectors and still equals the CPU reference.
TEST(Warp, SimulatedCanvasFileLoadsAndWarps) {
  const std::string dir = TempPath("sim");
  const std::string file = dir + "/canvas.yml";
  testing_util::CommandResult r = testing_util::RunCommand(
      testing_util::BinDir() + "/cvbar-calib canvas --simulate --captures " + dir +
      "/caps --projector-size 128x96 --sim-camera-size 480x360 --out " + file);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  Result<CanvasCalibration> canvas = LoadCanvasCalibration(file);
  std::filesystem::remove_all(dir);
  ASSERT_TRUE(canvas.ok()) << canvas.status().ToString();
  ASSERT_EQ(canvas->projectors.size(), 2u);
  const CanvasRect rect = CanvasRect::Of(*canvas);
  std::vector<WarpMap> maps;
  for (const ProjectorCalibration& p : canvas->projectors) {
    Result<WarpMap> m = WarpMapFromProjector(p);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    maps.push_back(std::move(m).value());
  }
  std::unique_ptr<VolumeRenderer> plain = CheckerRenderer();
  std::unique_ptr<VolumeRenderer> warped = CheckerRenderer();
  ASSERT_TRUE(plain && warped);
  Result<std::unique_ptr<WarpStage>> stage = WarpStage::Create(warped->device(), maps, rect);
  ASSERT_TRUE(stage.ok()) << stage.status().ToString();
  ASSERT_TRUE(warped->AppendStage(std::move(stage).value()).ok());
  // The simulated canvas is about a metre wide: a head further back and a
  // volume scaled up to cover a good part of it.
  StereoRigOptions rig = TestRig(kW, kH);
  rig.canvas = rect.Geometry();
  const Eigen::Vector3d centre = rig.canvas.center();
  const StereoFrame frame = MakeStereoFrame(rig, centre + Eigen::Vector3d(0, 0, 1.5));
  ASSERT_EQ(frame.viewports.size(), 2u);
  SceneState scene;
  scene.volume.center_in_world = centre;
  scene.volume.scale = 4.0;
  CaptureSink source, out;
  ASSERT_TRUE(plain->RenderFrame(frame, scene, &source).ok());
  ASSERT_TRUE(warped->RenderFrame(frame, scene, &out).ok());
  for (int v = 0; v < 2; ++v) {
    const RgbaImageView got = out.View(v);
    ASSERT_EQ(got.width, 128);
    ASSERT_EQ(got.height, 96);
    EXPECT_TRUE(MatchesReference("sim_projector" + std::to_string(v), got,
                                 WarpReference(source.View(v), rect, maps[v])));
    int lit = 0;
    for (int y = 0; y < got.height; ++y)
      for (int x = 0; x < got.width; ++x) {
        const uint8_t* p = got.row(y) + 4 * x;
        lit += (p[0] | p[1] | p[2]) != 0;
      }
    EXPECT_GT(lit, 0) << "projector " << v << ": coverage > 0";
  }
}

TEST(Warp, BadMapsAndRectanglesAreOneLineErrors) {
  ProjectorCalibration p;
  p.name = "p0";
  p.width = 32;
  p.height = 24;
  p.projector_to_canvas = cv::Mat(24, 31, CV_32FC2, cv::Scalar(0, 0));
  p.projector_valid = cv::Mat(24, 32, CV_8U, cv::Scalar(1));
  Result<WarpMap> m = WarpMapFromProjector(p);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().message(), "projector 'p0': projector_to_canvas is not 24x32 CV_32FC2");
  p.projector_to_canvas = cv::Mat(24, 32, CV_32FC2, cv::Scalar(0, 0));
  m = WarpMapFromProjector(p);
  ASSERT_TRUE(m.ok());

  WarpMap short_map = *m;
  short_map.point_in_canvas.pop_back();
  EXPECT_FALSE(short_map.Check().ok());
  EXPECT_FALSE((CanvasRect{0.1, 0, 0.1, 0.2}).Check().ok());

  std::unique_ptr<VolumeRenderer> r = CheckerRenderer();
  ASSERT_TRUE(r);
  Result<std::unique_ptr<WarpStage>> stage = WarpStage::Create(r->device(), {*m}, TestRect());
  ASSERT_TRUE(stage.ok()) << stage.status().ToString();
  Status s = r->AppendStage(std::move(stage).value());  // 1 map, 2 viewports
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), "warp: 1 projector maps for 2 viewports");

  // A frame whose viewports render another rectangle than the canvas file's.
  std::unique_ptr<VolumeRenderer> w = CheckerRenderer();
  ASSERT_TRUE(w);
  stage = WarpStage::Create(w->device(), {*m, *m}, TestRect());
  ASSERT_TRUE(stage.ok());
  ASSERT_TRUE(w->AppendStage(std::move(stage).value()).ok());
  const CanvasRect other{-0.2, -0.15, 0.2, 0.15};
  s = w->RenderFrame(MakeFrame(other), Scene(), nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(),
            "warp: viewport 0 renders another canvas rectangle than the canvas file's");
  EXPECT_TRUE(w->RenderFrame(MakeFrame(TestRect()), Scene(), nullptr).ok());
}

}  // namespace
}  // namespace cvbar
