// The renderer's tools on the local Vulkan device (Mesa lavapipe in CI): the
// clipping plane (fixed or carried by a tracked tool) in both DVR methods,
// and maximum intensity projection. Fails when no Vulkan device exists.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <set>

#include "client/render/pose_input.h"
#include "client/render/render_app.h"
#include "client/render/volume_renderer.h"
#include "tests/render/capture_sink.h"
#include "tests/render/golden.h"
#include "tests/render/render_fixture.h"

namespace cvbar {
namespace {

constexpr int kW = 160, kH = 120;

// A 32^3 volume of 5 mm voxels (16 cm box) filled with `fill`, holding a
// cube of 8^3 voxels of value `core` at its centre.
Volume BlockVolume(uint8_t fill, uint8_t core) {
  Volume v;
  v.dims = {32, 32, 32};
  v.spacing_m = Eigen::Vector3d::Constant(0.005);
  v.voxels.assign(v.voxel_count(), fill);
  for (int k = 12; k < 20; ++k)
    for (int j = 12; j < 20; ++j)
      for (int i = 12; i < 20; ++i) v.voxels[i + 32 * (j + 32 * k)] = core;
  return v;
}

std::unique_ptr<VolumeRenderer> ToolRenderer(Volume volume, const TransferFunction& tf,
                                             DvrMethod method, DvrMode mode = DvrMode::kComposite) {
  RendererOptions opt = TestRendererOptions(kW, kH);
  opt.method = method;
  opt.dvr.mode = mode;
  return MakeRenderer(opt, std::move(volume), tf);
}

// Both eyes at the head (ipd 0), 0.6 m in front of a 0.4 x 0.3 m canvas.
StereoFrame CentreFrame() {
  StereoRigOptions rig = TestRig(kW, kH);
  rig.ipd_m = 0;
  return MakeStereoFrame(rig, {0, 0, 0.6});
}

// Covered (alpha > 127) pixels left and right of column `split`.
std::array<int, 2> CoveredLeftRight(const RgbaImageView& im, int split) {
  std::array<int, 2> n = {0, 0};
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x)
      if (im.row(y)[4 * x + 3] > 127) ++n[x < split ? 0 : 1];
  return n;
}

double Luma(const RgbaImageView& im, int x, int y) {
  const uint8_t* p = im.row(y) + 4 * x;
  return 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
}

const TransferFunction kOpaqueAboveMid = TransferFunction::FromPoints(
    {{0.0, {1, 1, 1, 0}}, {0.3, {1, 1, 1, 0}}, {0.31, {1, 1, 1, 0.5}}, {1.0, {1, 1, 1, 0.5}}});

// The plane x = 0 (normal +x) contains the eye, so it projects onto the
// canvas' centre column: everything right of it is cut away, everything
// left of it stays, with either method.
TEST(RenderClip, PlaneThroughTheEyeCutsAtTheCentreColumn) {
  for (DvrMethod method : {DvrMethod::kRaymarch, DvrMethod::kSlices}) {
    SCOPED_TRACE(DvrMethodName(method));
    std::unique_ptr<VolumeRenderer> r =
        ToolRenderer(BlockVolume(200, 200), kOpaqueAboveMid, method);
    if (!r) GTEST_FAIL() << "no Vulkan device";
    SceneState whole, clipped;
    clipped.clip = ClipPlane{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX()};
    CaptureSink a, b;
    ASSERT_TRUE(r->RenderFrame(CentreFrame(), whole, &a).ok());
    ASSERT_TRUE(r->RenderFrame(CentreFrame(), clipped, &b).ok());
    const std::array<int, 2> full = CoveredLeftRight(a.View(0), kW / 2);
    const std::array<int, 2> cut = CoveredLeftRight(b.View(0), kW / 2);
    ASSERT_GT(full[0], 500);
    EXPECT_NEAR(full[1], full[0], 0.05 * full[0]);  // the box is centred
    EXPECT_EQ(cut[1], 0);                           // nothing right of the plane
    EXPECT_NEAR(cut[0], full[0], 0.02 * full[0]);   // the left half untouched
  }
}

// A plane behind the whole box facing the viewer cuts all of it; turned
// round it cuts nothing.
TEST(RenderClip, PlaneBehindTheBoxCutsAllOrNothing) {
  std::unique_ptr<VolumeRenderer> r =
      ToolRenderer(BlockVolume(200, 200), kOpaqueAboveMid, DvrMethod::kRaymarch);
  if (!r) GTEST_FAIL() << "no Vulkan device";
  SceneState all, none, whole;
  all.clip = ClipPlane{Eigen::Vector3d(0, 0, -0.5), Eigen::Vector3d::UnitZ()};
  none.clip = ClipPlane{Eigen::Vector3d(0, 0, -0.5), -Eigen::Vector3d::UnitZ()};
  CaptureSink a, n, w;
  ASSERT_TRUE(r->RenderFrame(CentreFrame(), all, &a).ok());
  ASSERT_TRUE(r->RenderFrame(CentreFrame(), none, &n).ok());
  ASSERT_TRUE(r->RenderFrame(CentreFrame(), whole, &w).ok());
  EXPECT_EQ(ComputeImageStats(a.View(0)).coverage, 0.0);
  EXPECT_GT(ComputeImageStats(w.View(0)).coverage, 0.05);
  EXPECT_TRUE(FramesMatch("plane_facing_away", n, w, {.max_diff = 0}));
}

// A dim shell round a bright core: compositing shows the shell (opaque at
// 0.5 per voxel), MIP the core's colour, which the transfer function makes
// white; outside the core both show the shell.
TEST(RenderMip, ShowsTheBrightestVisibleValue) {
  const TransferFunction grey = TransferFunction::FromPoints({{0.0, {0, 0, 0, 0}},
                                                              {0.1, {0, 0, 0, 0}},
                                                              {0.11, {0.3, 0.3, 0.3, 0.5}},
                                                              {1.0, {1, 1, 1, 0.5}}});
  std::unique_ptr<VolumeRenderer> comp =
      ToolRenderer(BlockVolume(64, 255), grey, DvrMethod::kRaymarch, DvrMode::kComposite);
  std::unique_ptr<VolumeRenderer> mip =
      ToolRenderer(BlockVolume(64, 255), grey, DvrMethod::kRaymarch, DvrMode::kMip);
  if (!comp || !mip) GTEST_FAIL() << "no Vulkan device";
  CaptureSink c, m;
  ASSERT_TRUE(comp->RenderFrame(CentreFrame(), {}, &c).ok());
  ASSERT_TRUE(mip->RenderFrame(CentreFrame(), {}, &m).ok());
  const int cx = kW / 2, cy = kH / 2;
  EXPECT_GT(Luma(m.View(0), cx, cy), 240);        // the core: value 1 -> white
  EXPECT_LT(Luma(c.View(0), cx, cy), 0.6 * 255);  // the shell in front hides it
  EXPECT_NEAR(Luma(m.View(0), cx + 25, cy), Luma(c.View(0), cx + 25, cy), 40);  // shell only
  EXPECT_EQ(m.View(0).row(cy)[4 * cx + 3], 255);  // opaque where something is shown
}

TEST(RenderMip, SlicesRefuseIt) {
  RendererOptions opt;
  opt.method = DvrMethod::kSlices;
  opt.dvr.mode = DvrMode::kMip;
  Result<std::unique_ptr<VolumeRenderer>> r =
      VolumeRenderer::Create(opt, BlockVolume(64, 255), kOpaqueAboveMid);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("ray marcher"), std::string::npos) << r.status().ToString();
}

// A colour volume (rgba8): a cube whose left half is red and right half
// blue, opaque through the scalar in A. Both methods show the voxels'
// colours, not the transfer function's (white here).
TEST(RenderColour, VoxelColoursReachTheImage) {
  Volume v = BlockVolume(0, 255);
  v.rgba.assign(4 * v.voxel_count(), 0);
  for (size_t i = 0; i < v.voxel_count(); ++i) {
    const bool left = int(i % 32) < 16;
    v.rgba[4 * i] = left ? 255 : 0;
    v.rgba[4 * i + 2] = left ? 0 : 255;
    v.rgba[4 * i + 3] = v.voxels[i];
  }
  for (DvrMethod method : {DvrMethod::kRaymarch, DvrMethod::kSlices}) {
    SCOPED_TRACE(DvrMethodName(method));
    std::unique_ptr<VolumeRenderer> r = ToolRenderer(v, kOpaqueAboveMid, method);
    if (!r) GTEST_FAIL() << "no Vulkan device";
    CaptureSink c;
    ASSERT_TRUE(r->RenderFrame(CentreFrame(), {}, &c).ok());
    const uint8_t* left = c.View(0).row(kH / 2) + 4 * (kW / 2 - 4);
    const uint8_t* right = c.View(0).row(kH / 2) + 4 * (kW / 2 + 4);
    EXPECT_GT(left[0], 200);
    EXPECT_LT(left[2], 30);
    EXPECT_GT(right[2], 200);
    EXPECT_LT(right[0], 30);
    EXPECT_LT(left[1] + right[1], 30);  // no white from the transfer function
  }
}

// 16-bit voxels keep their precision through the transfer function: a
// ramp of values that all lie between two of the table's 256 entries, from
// black (entry 127) to white (entry 128), renders as a smooth ramp, not as
// the two colours of the nearest entries.
TEST(Render16Bit, ValuesBetweenTwoEntriesStayDistinct) {
  Volume v = BlockVolume(255, 255);
  v.voxels16.resize(v.voxel_count());
  for (size_t i = 0; i < v.voxel_count(); ++i) {
    const double x = (int(i % 32) + 0.5) / 32.0;  // 0..1 across the box
    const double value = (127.0 + x) / 255.0;     // between entries 127 and 128
    v.voxels16[i] = static_cast<uint16_t>(std::lround(value * 65535));
  }
  std::vector<TransferFunction::Point> points = {{0.0, {0, 0, 0, 1}},
                                                 {127 / 255.0, {0, 0, 0, 1}},
                                                 {128 / 255.0, {1, 1, 1, 1}},
                                                 {1.0, {1, 1, 1, 1}}};
  std::unique_ptr<VolumeRenderer> r =
      ToolRenderer(v, TransferFunction::FromPoints(points), DvrMethod::kRaymarch);
  if (!r) GTEST_FAIL() << "no Vulkan device";
  CaptureSink c;
  ASSERT_TRUE(r->RenderFrame(CentreFrame(), {}, &c).ok());
  std::set<int> levels;
  double previous = -1;
  int rising = 0, steps = 0;
  for (int x = 0; x < kW; ++x) {
    if (c.View(0).row(kH / 2)[4 * x + 3] < 250) continue;  // outside the box
    const double luma = Luma(c.View(0), x, kH / 2);
    levels.insert(int(luma));
    if (previous >= 0) {
      ++steps;
      if (luma >= previous) ++rising;
    }
    previous = luma;
  }
  EXPECT_GT(levels.size(), 20u);  // nearest entries would give 2
  EXPECT_EQ(rising, steps);       // and it rises left to right
}

TEST(ClipTool, RigidToolCutsAlongItsZAxisAPointToolFacesTheViewer) {
  ToolPose rigid;
  rigid.dof = 6;
  rigid.position_in_world = {0.1, 0, 0};
  rigid.world_from_tool = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY());  // z -> x
  const ClipPlane a = ClipPlaneFromTool(rigid, {0, 0, 0.6});
  EXPECT_TRUE(a.normal_in_world.isApprox(Eigen::Vector3d::UnitX(), 1e-12));
  EXPECT_TRUE(a.point_in_world.isApprox(rigid.position_in_world));

  ToolPose point;
  point.position_in_world = {0, 0, 0.2};
  const ClipPlane b = ClipPlaneFromTool(point, {0, 0.3, 0.6});
  EXPECT_TRUE(b.normal_in_world.isApprox(Eigen::Vector3d(0, 0.3, 0.4).normalized(), 1e-12));
  // The viewer's side is cut: the viewer is beyond the plane, the canvas not.
  const Eigen::Vector4d k = b.Coefficients();
  EXPECT_GT(k.head<3>().dot(Eigen::Vector3d(0, 0.3, 0.6)) + k[3], 0);
  EXPECT_LT(k.head<3>().dot(Eigen::Vector3d(0, 0, 0)) + k[3], 0);
}

TEST(ClipTool, ViewerFromFramePredictsTheTool) {
  PoseFrame f;
  f.t_capture_ns = 1'000'000'000;
  ObjectPose head;
  head.name = "head";
  head.world_from_object.translation = {0, 0, 0.6};
  head.tracked = true;
  ObjectPose wand;
  wand.name = "wand";
  wand.world_from_object.translation = {0.05, 0, 0.1};
  wand.velocity_in_world = {1, 0, 0};
  wand.tracked = true;
  f.objects = {head, wand};
  PoseInputOptions o;
  o.tool = "wand";
  Result<ViewerPose> v = ViewerFromFrame(f, o, 0.01);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  ASSERT_TRUE(v->tool.has_value());
  EXPECT_TRUE(v->tool->position_in_world.isApprox(Eigen::Vector3d(0.06, 0, 0.1), 1e-12));
  o.tool = "missing";
  EXPECT_FALSE(ViewerFromFrame(f, o, 0.01)->tool.has_value());
}

TEST(ClipTool, CommandLine) {
  const char* ok[] = {"cvbar-render", "--clip-plane", "0,0,0.1,0,0,2", "--mode", "mip"};
  Result<RenderAppOptions> o = ParseRenderAppArgs(5, ok);
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  ASSERT_TRUE(o->clip_plane.has_value());
  EXPECT_TRUE(o->clip_plane->normal_in_world.isApprox(Eigen::Vector3d::UnitZ()));
  EXPECT_EQ(o->dvr.mode, DvrMode::kMip);
  const char* zero[] = {"cvbar-render", "--clip-plane", "0,0,0,0,0,0"};
  EXPECT_FALSE(ParseRenderAppArgs(3, zero).ok());
  const char* short_plane[] = {"cvbar-render", "--clip-plane", "0,0,1"};
  EXPECT_FALSE(ParseRenderAppArgs(3, short_plane).ok());
  const char* slices[] = {"cvbar-render", "--mode", "mip", "--method", "slices"};
  EXPECT_FALSE(ParseRenderAppArgs(5, slices).ok());
  const char* fixed_tool[] = {"cvbar-render", "--head", "0,0,0.6", "--clip-object", "wand"};
  EXPECT_FALSE(ParseRenderAppArgs(5, fixed_tool).ok());
}

}  // namespace
}  // namespace cvbar
