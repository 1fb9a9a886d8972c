// End-to-end stereo rendering on the local Vulkan device (Mesa lavapipe in
// CI): the Colin27 head and a synthetic opaque cube, checked against the
// off-axis geometry. Fails when no Vulkan device exists (setup installs lavapipe).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <vector>

#include "client/render/output_sink.h"
#include "client/render/volume_renderer.h"
#include "client/view/frustum.h"
#include "client/volume/volume.h"
#include "tests/render/capture_sink.h"
#include "tests/render/golden.h"
#include "tests/render/render_fixture.h"

namespace cvbar {
namespace {

constexpr int kW = 160, kH = 120;

// Pixel-edge bounding box of pixels with alpha > 127: {x0, x1, y0, y1}.
std::array<double, 4> CoveredBox(const RgbaImageView& im) {
  std::array<double, 4> b = {1e9, -1e9, 1e9, -1e9};
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x)
      if (im.row(y)[4 * x + 3] > 127) {
        b[0] = std::min<double>(b[0], x);
        b[1] = std::max<double>(b[1], x + 1);
        b[2] = std::min<double>(b[2], y);
        b[3] = std::max<double>(b[3], y + 1);
      }
  return b;
}

// Mean |luma(x+1) - luma(x)| over horizontally adjacent covered pixels.
double MeanHorizontalLumaStep(const RgbaImageView& im) {
  auto luma = [](const uint8_t* p) { return 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]; };
  double sum = 0;
  int n = 0;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x + 1 < im.width; ++x) {
      const uint8_t* p = im.row(y) + 4 * x;
      if (p[3] <= 8 || p[7] <= 8) continue;
      sum += std::abs(luma(p) - luma(p + 4));
      ++n;
    }
  return n > 0 ? sum / n : 0;
}

// With `dvr` as given (jittered by default); nullptr after a failure.
std::unique_ptr<VolumeRenderer> StereoRenderer(Volume volume, const TransferFunction& tf,
                                               const DvrOptions& dvr = {}) {
  RendererOptions opt = TestRendererOptions(kW, kH);
  opt.dvr = dvr;
  return MakeRenderer(opt, std::move(volume), tf);
}

class Colin27 : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!std::filesystem::exists(kDefaultVolumePath)) return;
    Result<Volume> v = LoadVolume(kDefaultVolumePath);
    ASSERT_TRUE(v.ok()) << v.status().ToString();
    volume_ = new Volume(std::move(v).value());
  }
  static void TearDownTestSuite() {
    delete volume_;
    volume_ = nullptr;
  }
  void SetUp() override {
    if (volume_ == nullptr) GTEST_FAIL() << kDefaultVolumePath << " missing";
  }
  static Volume* volume_;
};
Volume* Colin27::volume_ = nullptr;

// Horizontal disparity (right minus left, pixels) of a point at depth z
// on the canvas axis, eyes at (+-ipd/2, 0, d): c (-z) / (d - z).
double DisparityPx(double z, double d, double c, const StereoRigOptions& rig) {
  return c * (-z) / (d - z) * rig.width_px / rig.canvas.width();
}

void ExpectStereoHead(const Volume& volume, double center_z, bool behind) {
  std::unique_ptr<VolumeRenderer> r = StereoRenderer(volume, TransferFunction::MriHead());
  if (!r) GTEST_FAIL() << "no Vulkan device";
  const StereoRigOptions rig = TestRig(kW, kH);
  const double d = 0.6;
  const StereoFrame frame = MakeStereoFrame(rig, {0, 0, d});
  SceneState scene;
  scene.volume.center_in_world = {0, 0, center_z};
  CaptureSink sink;
  ASSERT_TRUE(r->RenderFrame(frame, scene, &sink).ok());
  ASSERT_EQ(sink.images.size(), 2u);

  const ImageStats left = ComputeImageStats(sink.View(0));
  const ImageStats right = ComputeImageStats(sink.View(1));
  // Not blank: the head covers a good part of the image and is lit.
  EXPECT_GT(left.coverage, 0.08);
  EXPECT_GT(right.coverage, 0.08);
  EXPECT_GT(left.mean_luma, 40);
  EXPECT_GT(right.mean_luma, 40);
  EXPECT_NE(sink.images[0], sink.images[1]);
  // Not noise: neighbouring pixels of the head are similar.
  for (int e = 0; e < 2; ++e) {
    const double roughness = MeanHorizontalLumaStep(sink.View(e));
    EXPECT_LT(roughness, 0.2 * (e == 0 ? left : right).mean_luma) << "eye " << e;
  }
  // The centroid shift is the mean disparity of what is drawn, which lies
  // between the disparities of the box's front and back faces.
  const auto corners = BoxCorners(r->volume_info(), scene.volume);
  double z_front = -1e9, z_back = 1e9;
  for (const auto& c : corners) {
    z_front = std::max(z_front, c.z());
    z_back = std::min(z_back, c.z());
  }
  const double shift = right.centroid_x - left.centroid_x;
  const double d_front = DisparityPx(z_front, d, rig.ipd_m, rig);
  const double d_back = DisparityPx(z_back, d, rig.ipd_m, rig);
  const double d_center = DisparityPx(center_z, d, rig.ipd_m, rig);
  EXPECT_GT(shift, d_front);
  EXPECT_LT(shift, d_back);
  // ... and near the disparity of the head's centre (the head fills its box).
  EXPECT_NEAR(shift, d_center, 0.35 * (d_back - d_front));
  if (behind) {
    EXPECT_GT(shift, 0.5) << "behind the canvas: uncrossed disparity";
  } else {
    EXPECT_LT(shift, -0.5) << "in front of the canvas: crossed disparity";
  }
  // Same vertical position in both eyes.
  EXPECT_NEAR(left.centroid_y, right.centroid_y, 0.5);
  std::printf(
      "head at z=%.2f: coverage %.2f/%.2f, luma %.0f, roughness %.1f, centroid shift "
      "%.2f px (front %.2f, centre %.2f, back %.2f)\n",
      center_z, left.coverage, right.coverage, left.mean_luma, MeanHorizontalLumaStep(sink.View(0)),
      shift, d_front, d_center, d_back);
  if (const char* dir = std::getenv("CVBAR_TEST_OUTPUT_DIR")) {
    // Keep the images for a look: CVBAR_TEST_OUTPUT_DIR=/tmp/x
    Result<std::unique_ptr<PngSink>> png = PngSink::Create(dir);
    ASSERT_TRUE(png.ok());
    StereoFrame named = frame;
    named.index = behind ? 0 : 1;
    for (int e = 0; e < 2; ++e) ASSERT_TRUE((*png)->Consume(named, e, sink.View(e)).ok());
  }
}

TEST_F(Colin27, StereoPairBehindCanvasHasUncrossedDisparity) {
  ExpectStereoHead(*volume_, -0.15, /*behind=*/true);
}

TEST_F(Colin27, StereoPairInFrontOfCanvasHasCrossedDisparity) {
  ExpectStereoHead(*volume_, 0.15, /*behind=*/false);
}

TEST_F(Colin27, EmptySpaceSkippingDoesNotChangeTheImage) {
  DvrOptions plain;
  plain.empty_space_skipping = false;
  std::unique_ptr<VolumeRenderer> a = StereoRenderer(*volume_, TransferFunction::MriHead(), plain);
  if (!a) GTEST_FAIL() << "no Vulkan device";
  std::unique_ptr<VolumeRenderer> b = StereoRenderer(*volume_, TransferFunction::MriHead());
  ASSERT_NE(b, nullptr);
  EXPECT_LT(b->occupied_fraction(), 0.9);
  const StereoFrame frame = MakeStereoFrame(TestRig(kW, kH), {0.12, 0.05, 0.55});
  SceneState scene;
  CaptureSink sa, sb;
  ASSERT_TRUE(a->RenderFrame(frame, scene, &sa).ok());
  ASSERT_TRUE(b->RenderFrame(frame, scene, &sb).ok());
  EXPECT_TRUE(FramesMatch("skipping", sb, sa, {.max_diff = 1}));
}

// Adaptive sampling changes the step of a running renderer: the image must
// be the one a renderer built with that step draws.
TEST_F(Colin27, ChangingTheStepMatchesARendererBuiltWithIt) {
  DvrOptions coarse;
  coarse.step_voxels = 2.0;
  std::unique_ptr<VolumeRenderer> a = StereoRenderer(*volume_, TransferFunction::MriHead(), coarse);
  if (!a) GTEST_FAIL() << "no Vulkan device";
  std::unique_ptr<VolumeRenderer> b = StereoRenderer(*volume_, TransferFunction::MriHead());
  ASSERT_NE(b, nullptr);
  const StereoFrame frame = MakeStereoFrame(TestRig(kW, kH), {0.05, 0.02, 0.6});
  SceneState scene;
  CaptureSink sa, fine, sb;
  ASSERT_TRUE(a->RenderFrame(frame, scene, &sa).ok());
  ASSERT_TRUE(b->RenderFrame(frame, scene, &fine).ok());
  ASSERT_TRUE(b->SetStepVoxels(2.0).ok());
  EXPECT_EQ(b->step_voxels(), 2.0);
  ASSERT_TRUE(b->RenderFrame(frame, scene, &sb).ok());
  EXPECT_NE(fine.images[0], sb.images[0]) << "the step change must reach the shader";
  EXPECT_TRUE(FramesMatch("step_changed", sb, sa, {.max_diff = 1}));
  EXPECT_EQ(b->SetStepVoxels(0).code(), StatusCode::kInvalidArgument);
}

// Lower internal resolution: one ray per 2x2 block, every pixel of the
// block the same, and the image close to the full-resolution one.
TEST_F(Colin27, PixelStrideRendersBlocksCloseToTheFullImage) {
  std::unique_ptr<VolumeRenderer> r = StereoRenderer(*volume_, TransferFunction::MriHead());
  if (!r) GTEST_FAIL() << "no Vulkan device";
  const StereoFrame frame = MakeStereoFrame(TestRig(kW, kH), {0.0, 0.0, 0.6});
  SceneState scene;
  CaptureSink full, half;
  ASSERT_TRUE(r->RenderFrame(frame, scene, &full).ok());
  ASSERT_TRUE(r->SetPixelStride(2).ok());
  ASSERT_TRUE(r->RenderFrame(frame, scene, &half).ok());
  const RgbaImageView h = half.View(0);
  int blocks_uniform = 0, blocks = 0;
  for (int y = 0; y + 1 < h.height; y += 2)
    for (int x = 0; x + 1 < h.width; x += 2) {
      ++blocks;
      const uint8_t* p = h.row(y) + 4 * x;
      // (x+1, y) equals (x, y), and row y+1's two pixels equal row y's.
      blocks_uniform += std::equal(p, p + 4, p + 4) && std::equal(p, p + 8, h.row(y + 1) + 4 * x);
    }
  EXPECT_EQ(blocks_uniform, blocks);
  const ImageStats a = ComputeImageStats(full.View(0)), b = ComputeImageStats(h);
  EXPECT_NEAR(a.coverage, b.coverage, 0.02);
  EXPECT_NEAR(a.centroid_x, b.centroid_x, 1.0);
  EXPECT_NEAR(a.centroid_y, b.centroid_y, 1.0);
  EXPECT_NEAR(a.mean_luma, b.mean_luma, 0.05 * a.mean_luma);
  EXPECT_EQ(r->SetPixelStride(0).code(), StatusCode::kInvalidArgument);
  // Back to full resolution (its pipeline kept): the very same image.
  CaptureSink again;
  ASSERT_TRUE(r->SetPixelStride(1).ok());
  ASSERT_TRUE(r->RenderFrame(frame, scene, &again).ok());
  EXPECT_TRUE(ImagesMatch("stride_back_to_1", again.View(0), full.View(0), {.max_diff = 0}));
}

TEST_F(Colin27, RejectsMismatchedFrames) {
  std::unique_ptr<VolumeRenderer> r = StereoRenderer(*volume_, TransferFunction::MriHead());
  if (!r) GTEST_FAIL() << "no Vulkan device";
  StereoFrame frame = MakeStereoFrame(TestRig(kW, kH), {0, 0, 0.6});
  frame.viewports.pop_back();
  EXPECT_EQ(r->RenderFrame(frame, {}, nullptr).code(), StatusCode::kInvalidArgument);
  frame = MakeStereoFrame(TestRig(kW, kH), {0, 0, 0.6});
  frame.viewports[1].width_px = 100;
  EXPECT_EQ(r->RenderFrame(frame, {}, nullptr).code(), StatusCode::kInvalidArgument);
  SceneState bad;
  bad.volume.scale = 0;
  EXPECT_EQ(r->RenderFrame(MakeStereoFrame(TestRig(kW, kH), {0, 0, 0.6}), bad, nullptr).code(),
            StatusCode::kInvalidArgument);
}

// A 32^3 volume (5 mm voxels) holding an opaque cube of 8^3 voxels in its
// middle, with a hard transfer function: the silhouette must land where the
// frustum projects the cube's corners, in both eyes.
TEST(RenderGeometry, OpaqueCubeLandsWhereTheFrustumProjectsIt) {
  Volume v;
  v.dims = {32, 32, 32};
  v.spacing_m = Eigen::Vector3d::Constant(0.005);
  v.voxels.assign(v.voxel_count(), 0);
  for (int k = 12; k < 20; ++k)
    for (int j = 12; j < 20; ++j)
      for (int i = 12; i < 20; ++i) v.voxels[i + 32 * (j + 32 * k)] = 255;
  const TransferFunction hard = TransferFunction::FromPoints({{0.0, {1, 1, 1, 0}},
                                                              {127 / 255.0, {1, 1, 1, 0}},
                                                              {128 / 255.0, {1, 1, 1, 1}},
                                                              {1.0, {1, 1, 1, 1}}});
  DvrOptions dvr;
  dvr.step_voxels = 0.25;
  dvr.jitter = 0;
  std::unique_ptr<VolumeRenderer> r = StereoRenderer(v, hard, dvr);
  if (!r) GTEST_FAIL() << "no Vulkan device";
  const StereoRigOptions rig = TestRig(kW, kH);
  const StereoFrame frame = MakeStereoFrame(rig, {0.05, 0.03, 0.6});
  SceneState scene;
  scene.volume.center_in_world = {0.03, -0.02, -0.1};
  CaptureSink sink;
  ASSERT_TRUE(r->RenderFrame(frame, scene, &sink).ok());

  std::array<double, 4> boxes[2];
  for (int e = 0; e < 2; ++e) {
    // Predicted: the projected corners of the cube (side 0.04 m) through this eye.
    std::array<double, 4> want = {1e9, -1e9, 1e9, -1e9};
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3d corner =
          scene.volume.center_in_world +
          0.02 * Eigen::Vector3d(c & 1 ? 1 : -1, c & 2 ? 1 : -1, c & 4 ? 1 : -1);
      const Eigen::Vector2d px =
          NdcToPixel(ProjectToNdc(frame.viewports[e].frustum, corner), kW, kH);
      want = {std::min(want[0], px.x()), std::max(want[1], px.x()), std::min(want[2], px.y()),
              std::max(want[3], px.y())};
    }
    boxes[e] = CoveredBox(sink.View(e));
    for (int s = 0; s < 4; ++s) {
      EXPECT_NEAR(boxes[e][s], want[s], 1.0) << "eye " << e << " side " << s;
    }
  }
  // The cube is behind the canvas: the right eye sees it further right.
  EXPECT_GT(boxes[1][0], boxes[0][0]);
  // Outside the cube's silhouette nothing is drawn.
  const ImageStats s = ComputeImageStats(sink.View(0), 0);
  const double box_area = (boxes[0][1] - boxes[0][0]) * (boxes[0][3] - boxes[0][2]);
  EXPECT_LE(s.coverage * kW * kH, box_area + 1e-9);
}

TEST(RenderSetup, MissingShadersAreNamed) {
  const char* old = std::getenv("CVBAR_SHADER_DIR");
  const std::string saved = old ? old : "";
  setenv("CVBAR_SHADER_DIR", "/nonexistent/shaders", 1);
  Volume v;
  v.dims = {8, 8, 8};
  v.voxels.assign(512, 0);
  RendererOptions opt;
  opt.width_px = 16;
  opt.height_px = 16;
  Result<std::unique_ptr<VolumeRenderer>> r =
      VolumeRenderer::Create(opt, std::move(v), TransferFunction::MriHead());
  if (old) {
    setenv("CVBAR_SHADER_DIR", saved.c_str(), 1);
  } else {
    unsetenv("CVBAR_SHADER_DIR");
  }
  if (!r.ok() && r.status().code() == StatusCode::kUnavailable) GTEST_FAIL() << "no Vulkan device";
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
  EXPECT_NE(r.status().message().find("/nonexistent/shaders/dvr.comp.spv"), std::string::npos);
}

}  // namespace
}  // namespace cvbar
