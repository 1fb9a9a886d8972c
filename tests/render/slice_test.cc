// The seed's texture-slicing DVR (SliceStage) against the compute ray
// marcher (DvrStage) on the local Vulkan device (Mesa lavapipe; these tests
// fail, not skip, without it): the same volume, transfer function, head and
// placement must give the same image within a measured tolerance, and more
// slices must bring the slices closer to a finely sampled ray marcher.
// The comparison is tests/render/golden.h's: on a failure it writes both
// images and their difference as PNGs and says where. The frame times of
// these scenes are render_bench's BM_SliceScene*.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <vector>

#include "client/render/output_sink.h"
#include "client/render/render_app.h"
#include "client/render/slice_stage.h"
#include "client/render/volume_renderer.h"
#include "client/volume/volume.h"
#include "tests/render/capture_sink.h"
#include "tests/render/golden.h"
#include "tests/render/render_fixture.h"
#include "tests/render/slice_scene.h"

namespace cvbar {
namespace {

constexpr int kW = kSliceSceneW, kH = kSliceSceneH;

RgbaImageView View(const std::vector<uint8_t>& im) { return ViewOf(im, kW, kH); }

struct Rendered {
  std::vector<std::vector<uint8_t>> images;  // left, right
  int slices = 0;                            // left viewport, slices only
};

// Renders a stereo pair from a head off the canvas axis (slice_scene.h).
// Fails the test when the renderer does not come up: no Vulkan device is a
// failure here.
Rendered Render(DvrMethod method, const Volume& volume, const DvrOptions& dvr,
                const Eigen::Vector3d& head = SliceSceneHead(),
                const SceneState& scene = SliceScene()) {
  RendererOptions opt = TestRendererOptions(kW, kH);
  opt.dvr = dvr;
  opt.method = method;
  Rendered out;
  std::unique_ptr<VolumeRenderer> r = MakeRenderer(opt, volume, TransferFunction::MriHead());
  if (!r) return out;
  CaptureSink sink;
  Status s = r->RenderFrame(MakeStereoFrame(TestRig(kW, kH), head), scene, &sink);
  EXPECT_TRUE(s.ok()) << s.ToString();
  out.images = sink.images;
  out.slices = r->last_slice_count(0);
  return out;
}

// Mean |a - b| and its 99th percentile per RGB channel over the pixels
// covered (alpha > 8) in either image.
ImageTolerance Covered(Limit mean, Limit p99) {
  return {.max_diff = 255,
          .mean = mean,
          .p99 = p99,
          .channels = ImageTolerance::Channels::kRgb,
          .covered_alpha = 8};
}

void ExpectAgree(const std::string& name, const Rendered& slices, const Rendered& ray,
                 double max_mean, double max_p99) {
  ASSERT_EQ(slices.images.size(), 2u);
  ASSERT_EQ(ray.images.size(), 2u);
  const ImageTolerance tolerance = Covered(Below(max_mean), AtMost(max_p99));
  for (int e = 0; e < 2; ++e) {
    const RgbaImageView a = View(slices.images[e]), b = View(ray.images[e]);
    const ImageDiff d = DiffImages(a, b, tolerance);
    const double coverage_a = ComputeImageStats(a).coverage;
    const double coverage_b = ComputeImageStats(b).coverage;
    std::printf(
        "%s eye %d: mean |diff| %.2f, p99 %.0f grey levels, coverage %.3f (slices) vs %.3f\n",
        name.c_str(), e, d.mean, d.p99, coverage_a, coverage_b);
    const std::string eye = name + "_eye" + std::to_string(e);
    EXPECT_GT(coverage_b, 0.05) << "the volume must be visible";
    const bool coverage_agrees = std::abs(coverage_a - coverage_b) <= 0.02 + 0.05 * coverage_b;
    EXPECT_NEAR(coverage_a, coverage_b, 0.02 + 0.05 * coverage_b)
        << eye << (coverage_agrees ? "" : "; " + WriteFailureImages(eye, a, b, tolerance));
    EXPECT_TRUE(ImagesMatch(eye, a, b, tolerance));
  }
}

TEST(SliceBox, CutsTheUnitCubeIntoOrderedPolygons) {
  const Eigen::Matrix4d unit = Eigen::Matrix4d::Identity();
  Eigen::Vector3d poly[6];
  // Axis-aligned plane: a square of area 1.
  ASSERT_EQ(SliceBox(unit, {0, 0, 1}, 0.5, poly), 4);
  // Through the centre perpendicular to the diagonal: a regular hexagon,
  // area (3 sqrt 3 / 2) s^2 with side s = sqrt(2) / 2.
  const Eigen::Vector3d diag = Eigen::Vector3d::Ones().normalized();
  ASSERT_EQ(SliceBox(unit, diag, diag.dot(Eigen::Vector3d::Constant(0.5)), poly), 6);
  Eigen::Vector3d area = Eigen::Vector3d::Zero();
  for (int i = 0; i < 6; ++i) area += poly[i].cross(poly[(i + 1) % 6]);
  EXPECT_NEAR(0.5 * area.norm(), 1.5 * std::sqrt(3.0) * 0.5, 1e-9) << "corners out of order";
  // Near a corner: a triangle; outside: nothing.
  EXPECT_EQ(SliceBox(unit, diag, 0.1, poly), 3);
  EXPECT_EQ(SliceBox(unit, diag, -0.1, poly), 0);
  EXPECT_EQ(SliceBox(unit, diag, 2.0, poly), 0);
}

TEST(SliceStage, VisibleBoxHoldsTheBallAndNoMoreThanABrickAround) {
  const Volume ball = GradientBall();
  const Eigen::AlignedBox3d box = VisibleTextureBox(ball, TransferFunction::MriHead(), 8);
  ASSERT_FALSE(box.isEmpty());
  for (int a = 0; a < 3; ++a) {
    // The ball (radius 7 cm, centred) in texture coordinates, and one brick
    // plus the one-voxel border as the most the box may add around it.
    const double r = 0.07 / ball.extent_m()[a];
    const double slack = (8.0 + 1.0) / ball.dims[a];
    EXPECT_LE(box.min()[a], 0.5 - r + 1e-9) << "axis " << a;
    EXPECT_GE(box.min()[a], std::max(0.0, 0.5 - r - slack)) << "axis " << a;
    EXPECT_GE(box.max()[a], 0.5 + r - 1e-9) << "axis " << a;
    EXPECT_LE(box.max()[a], std::min(1.0, 0.5 + r + slack)) << "axis " << a;
  }
  EXPECT_TRUE(VisibleTextureBox(ball, TransferFunction(), 8).isEmpty());
}

// Default options for both (the ray marcher jittered, stopping at alpha
// 0.95). Measured on lavapipe: mean |diff| 0.30, p99 2 grey levels, the same
// coverage; tolerances ~3x (planes and ray steps sample different points,
// which moves the dense shell's silhouette by a grey level or two).
TEST(SliceStage, AgreesWithTheRayMarcherOnAGradientBall) {
  const Volume ball = GradientBall();
  DvrOptions dvr;
  const Rendered ray = Render(DvrMethod::kRaymarch, ball, dvr);
  const Rendered slices = Render(DvrMethod::kSlices, ball, dvr);
  EXPECT_GT(slices.slices, 40);
  ExpectAgree("ball", slices, ray, 1.0, 5);
}

// Gradient headlight shading on both: the same normals and light.
TEST(SliceStage, AgreesWithTheRayMarcherWhenShaded) {
  const Volume ball = GradientBall();
  DvrOptions dvr;
  dvr.shading = true;
  const Rendered ray = Render(DvrMethod::kRaymarch, ball, dvr);
  const Rendered slices = Render(DvrMethod::kSlices, ball, dvr);
  DvrOptions flat;
  const Rendered unshaded = Render(DvrMethod::kSlices, ball, flat);
  ASSERT_EQ(unshaded.images.size(), 2u);
  const ImageDiff effect =
      DiffImages(View(slices.images[0]), View(unshaded.images[0]), Covered(Limit(), Limit()));
  std::printf("shading changes the slices' image by mean %.2f grey levels\n", effect.mean);
  EXPECT_GT(effect.mean, 3.0) << "shading must show";
  ExpectAgree("ball_shaded", slices, ray, 1.0, 5);
}

// A viewer 0.2 m from the canvas before the ball scaled 3x (radius 21 cm):
// rays cross the slices at up to ~45 degrees, where the spacing along a ray
// is 1.4 times the plane spacing. The per-fragment opacity correction keeps
// the agreement of the distant view (measured: mean 0.3, p99 2); without it
// mean 3.1, p99 7 and 2 % less coverage.
TEST(SliceStage, CorrectsOpacityForObliqueRays) {
  const Volume ball = GradientBall();
  DvrOptions dvr;
  const Eigen::Vector3d head(0.03, 0.02, 0.2), center(0, 0, -0.1);
  const Rendered ray = Render(DvrMethod::kRaymarch, ball, dvr, head, SliceScene(3.0, center));
  const Rendered slices = Render(DvrMethod::kSlices, ball, dvr, head, SliceScene(3.0, center));
  ExpectAgree("ball_oblique", slices, ray, 1.0, 5);
}

// Fewer slices, larger error: against a ray marcher at a quarter voxel
// (no jitter, no early stop), the error shrinks as the slice count grows,
// and halving the spacing doubles the count.
TEST(SliceStage, MoreSlicesConvergeToTheFineRayMarcher) {
  const Volume ball = GradientBall();
  DvrOptions fine;
  fine.step_voxels = 0.25;
  fine.jitter = 0;
  fine.termination_alpha = 1.0;
  const Rendered ref = Render(DvrMethod::kRaymarch, ball, fine);
  ASSERT_EQ(ref.images.size(), 2u);
  double last_error = 1e9;
  int last_slices = 0;
  for (double step : {4.0, 2.0, 1.0}) {
    DvrOptions dvr;
    dvr.step_voxels = step;
    const Rendered s = Render(DvrMethod::kSlices, ball, dvr);
    ASSERT_EQ(s.images.size(), 2u);
    const ImageDiff d =
        DiffImages(View(s.images[0]), View(ref.images[0]), Covered(Limit(), Limit()));
    std::printf("spacing %.1f voxels: %d slices, mean |diff| %.2f, p99 %.0f\n", step, s.slices,
                d.mean, d.p99);
    EXPECT_LT(d.mean, last_error) << "spacing " << step;
    if (last_slices > 0) {
      EXPECT_NEAR(s.slices, 2 * last_slices, 3) << "spacing " << step;
    }
    last_error = d.mean;
    last_slices = s.slices;
  }
}

// Colin27 at 1 mm is dense (many rays reach the ray marcher's early stop at
// alpha 0.95, which back-to-front slices cannot have: that alone is a mean of
// ~3.5 grey levels, so the comparison turns it off) and full of fine structure
// under MriHead's narrow white-matter peak, where planes and ray steps hit
// different points. Measured on lavapipe: at 1 voxel mean 2.5, p99 15-17;
// at half a voxel mean 0.84, p99 5 -- the difference is sampling error that
// shrinks with the step, not a systematic one. Tolerances ~1.3x those.
TEST(SliceStage, AgreesWithTheRayMarcherOnColin27) {
  ASSERT_TRUE(std::filesystem::exists(kDefaultVolumePath)) << kDefaultVolumePath << " missing";
  Result<Volume> v = LoadVolume(kDefaultVolumePath);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  for (double step : {1.0, 0.5}) {
    DvrOptions dvr;
    dvr.step_voxels = step;
    DvrOptions no_early_stop = dvr;
    no_early_stop.termination_alpha = 1.0;
    const Rendered ray = Render(DvrMethod::kRaymarch, *v, no_early_stop);
    const Rendered slices = Render(DvrMethod::kSlices, *v, dvr);
    if (step == 1.0) {
      ExpectAgree("colin27_step1", slices, ray, 3.3, 20);
    } else {
      ExpectAgree("colin27_step0.5", slices, ray, 1.2, 7);
    }
  }
}

// A volume whose spacing is very uneven (each value finite and positive, as
// a store or NIfTI header may say) needs more slices than a vertex buffer can
// hold: refused with one error, not an int overflow sizing the buffer.
TEST(SliceStage, RefusesAVolumeTooUnevenToSlice) {
  Volume v = GradientBall();
  v.spacing_m = Eigen::Vector3d(1e-12, 0.003, 0.003);
  RendererOptions opt;
  opt.width_px = kW;
  opt.height_px = kH;
  opt.method = DvrMethod::kSlices;
  Result<std::unique_ptr<VolumeRenderer>> r =
      VolumeRenderer::Create(opt, v, TransferFunction::MriHead());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("slices a view may draw"), std::string::npos)
      << r.status().ToString();
}

TEST(DvrMethod, ParsesItsNames) {
  EXPECT_EQ(*ParseDvrMethod("slices"), DvrMethod::kSlices);
  EXPECT_EQ(*ParseDvrMethod("raymarch"), DvrMethod::kRaymarch);
  EXPECT_STREQ(DvrMethodName(DvrMethod::kSlices), "slices");
  Result<DvrMethod> bad = ParseDvrMethod("rays");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("'rays'"), std::string::npos);
}

TEST(DvrMethod, IsChosenOnTheRenderCommandLine) {
  const char* slices[] = {"cvbar-render", "--method", "slices", "--head", "0,0,0.6"};
  Result<RenderAppOptions> o = ParseRenderAppArgs(5, slices);
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_EQ(o->method, DvrMethod::kSlices);
  const char* plain[] = {"cvbar-render", "--head", "0,0,0.6"};
  o = ParseRenderAppArgs(3, plain);
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_EQ(o->method, DvrMethod::kRaymarch);
  const char* bad[] = {"cvbar-render", "--method", "rays"};
  o = ParseRenderAppArgs(3, bad);
  ASSERT_FALSE(o.ok());
  EXPECT_NE(o.status().message().find("--method"), std::string::npos) << o.status().message();
}

}  // namespace
}  // namespace cvbar
