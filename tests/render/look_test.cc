// Golden images of the default look (ChooseLook) of both Colin27 volumes on
// the local Vulkan device (Mesa lavapipe here), and a check that the 0.5 mm
// volume is not washed out. Fails, never skips, without a Vulkan device or
// the volumes (scripts/setup installs both).
//
// Goldens: tests/data/look_<volume>_left.png, 160x120 RGB, left eye, head at
// (0, 0, 0.6) m, volume at the canvas centre, jitter 0. Tolerance: the mean
// absolute difference over all channels <= 3 levels and at most 2% of the
// pixels with a channel more than 40 levels off (driver and shader
// rounding). The comparison is tests/render/golden.h's, which says where it
// wrote the actual and diff images on failure. To approve new goldens:
//   CVBAR_UPDATE_GOLDENS=1 CVBAR_SOURCE_DIR=$PWD build/tests/test_render_look
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "client/render/output_sink.h"
#include "client/render/render_app.h"
#include "client/render/volume_renderer.h"
#include "client/render/volume_source.h"
#include "client/view/frustum.h"
#include "client/volume/transfer_function.h"
#include "client/volume/volume.h"
#include "tests/render/capture_sink.h"
#include "tests/render/golden.h"
#include "tests/render/render_fixture.h"

namespace cvbar {
namespace {

constexpr int kW = 160, kH = 120;
const char* const kBetter = "/usr/share/mricron/templates/ch2better.nii.gz";

// The golden tolerance (see the top of the file).
const ImageTolerance kGoldenTolerance = {
    .max_diff = 255, .mean = AtMost(3.0), .off_level = 40, .off_fraction = AtMost(0.02)};

// The left eye's image of `volume` under `tf`: head at (0, 0, 0.6) m, the
// volume at the canvas centre, jitter 0. Empty after a failure.
RgbaImage RenderVolumeLeft(Volume volume, const TransferFunction& tf) {
  std::unique_ptr<VolumeRenderer> r =
      MakeRenderer(TestRendererOptions(kW, kH), std::move(volume), tf);
  if (!r) return {};
  CaptureSink sink;
  Status s = r->RenderFrame(MakeStereoFrame(TestRig(kW, kH), {0, 0, 0.6}), SceneState{}, &sink);
  EXPECT_TRUE(s.ok()) << s.ToString();
  if (!s.ok()) return {};
  return RgbaImage{kW, kH, sink.images[0]};
}

// The left eye's image of `path` under `tf` (the default look when null).
RgbaImage RenderLeft(const std::string& path, const TransferFunction* tf = nullptr) {
  Result<Volume> volume = LoadVolume(path);
  EXPECT_TRUE(volume.ok()) << volume.status().ToString();
  if (!volume.ok()) return {};
  Result<Look> look = ChooseLook(*volume);
  EXPECT_TRUE(look.ok()) << look.status().ToString();
  if (!look.ok()) return {};
  return RenderVolumeLeft(std::move(volume).value(), tf ? *tf : look->tf);
}

// Over the covered pixels (accumulated opacity > 0.5): the fraction that is
// pale (bright, luma >= 160, and barely coloured, saturation (max - min) /
// max < 0.35: white to beige) and the standard deviation of luma (0..255).
struct Paleness {
  int covered = 0;
  double pale_fraction = 0;
  double luma_sd = 0;
};
Paleness Measure(const RgbaImage& rgba) {
  Paleness p;
  double sum = 0, sum2 = 0;
  int pale = 0;
  for (int y = 0; y < rgba.height; ++y) {
    for (int x = 0; x < rgba.width; ++x) {
      const uint8_t* c = &rgba.rgba[(size_t(y) * rgba.width + x) * 4];
      if (c[3] <= 127) continue;
      ++p.covered;
      const double l = 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2];
      const int hi = std::max({c[0], c[1], c[2]}), lo = std::min({c[0], c[1], c[2]});
      if (l >= 160 && hi - lo < 0.35 * hi) ++pale;
      sum += l;
      sum2 += l * l;
    }
  }
  if (p.covered == 0) return p;
  p.pale_fraction = pale / double(p.covered);
  const double m = sum / p.covered;
  p.luma_sd = std::sqrt(std::max(0.0, sum2 / p.covered - m * m));
  return p;
}

TEST(Look, Colin27OneMillimetreMatchesGolden) {
  const RgbaImage image = RenderLeft(kDefaultVolumePath);
  ASSERT_FALSE(image.rgba.empty());
  EXPECT_TRUE(MatchesGolden("look_ch2_left", image.View(), kGoldenTolerance));
}

TEST(Look, Colin27HalfMillimetreMatchesGolden) {
  const RgbaImage image = RenderLeft(kBetter);
  ASSERT_FALSE(image.rgba.empty());
  EXPECT_TRUE(MatchesGolden("look_ch2better_left", image.View(), kGoldenTolerance));
}

// The 1 mm preset (today's old default) on the 0.5 mm volume is the
// washed-out pale blob; the histogram default shows the folded surface.
TEST(Look, HalfMillimetreDefaultIsNotWashedOut) {
  const RgbaImage def = RenderLeft(kBetter);
  ASSERT_FALSE(def.rgba.empty());
  const TransferFunction old = TransferFunction::MriHead();
  const RgbaImage washed = RenderLeft(kBetter, &old);
  ASSERT_FALSE(washed.rgba.empty());
  const Paleness d = Measure(def), w = Measure(washed);
  std::printf("default: %d covered, %.1f%% pale, luma sd %.1f; mri-head: %d, %.1f%%, %.1f\n",
              d.covered, 100 * d.pale_fraction, d.luma_sd, w.covered, 100 * w.pale_fraction,
              w.luma_sd);
  // The brain covers a good part of the image either way.
  EXPECT_GT(d.covered, kW * kH / 10);
  EXPECT_LT(d.pale_fraction, 0.10);
  EXPECT_GT(d.luma_sd, 15);
  // The metric sees the old look as washed out.
  EXPECT_GT(w.pale_fraction, 0.5);
}

TEST(LookOptions, CommandLine) {
  const char* ok[] = {"cvbar-render", "--preset", "ct-bone", "--window",
                      "-100,300.5",   "--tf",     "a.tf"};
  Result<RenderAppOptions> o = ParseRenderAppArgs(7, ok);
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_EQ(o->look.preset, TfPreset::kCtBone);
  ASSERT_TRUE(o->look.window.has_value());
  EXPECT_EQ((*o->look.window)[0], -100);
  EXPECT_EQ((*o->look.window)[1], 300.5);
  EXPECT_EQ(o->look.tf_path, "a.tf");
  const char* defaults[] = {"cvbar-render"};
  EXPECT_EQ(ParseRenderAppArgs(1, defaults)->look.preset, TfPreset::kAuto);
  const char* bad_window[] = {"cvbar-render", "--window", "300,-100"};
  Result<RenderAppOptions> w = ParseRenderAppArgs(3, bad_window);
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.status().message().find("--window"), std::string::npos) << w.status().message();
  const char* not_pair[] = {"cvbar-render", "--window", "5"};
  EXPECT_FALSE(ParseRenderAppArgs(3, not_pair).ok());
  const char* bad_preset[] = {"cvbar-render", "--preset", "bone"};
  Result<RenderAppOptions> p = ParseRenderAppArgs(3, bad_preset);
  ASSERT_FALSE(p.ok());
  EXPECT_NE(p.status().message().find("'bone' is not auto|"), std::string::npos);
}

// A bad --tf file stops cvbar-render with exit 1 before it renders.
TEST(LookOptions, BadTableFileIsExitOne) {
  const std::string dir = ::testing::TempDir();
  const std::string tf = dir + "/bad_look.tf";
  std::ofstream(tf) << "0 0 0 0 0\n0.5 1 1\n";
  RenderAppOptions o;
  o.head = Eigen::Vector3d(0, 0, 0.6);
  o.out_dir = dir + "/bad_look_out";
  o.width = 32;
  o.height = 24;
  o.look.tf_path = tf;
  EXPECT_EQ(RunRenderApp(o), 1);
  EXPECT_FALSE(std::filesystem::exists(o.out_dir + "/frame_0000_left.png"));
}

// A 32^3 CT-like ball (i16 Hounsfield: air -1000, soft tissue 40, a bone
// shell 1200) of 4 mm voxels, kept 16 bits (voxels16) or not.
Volume CtBall(bool keep_16_bits) {
  const int n = 32;
  std::vector<float> hu(size_t(n) * n * n);
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const double r = std::hypot(i - 15.5, j - 15.5, k - 15.5);
        hu[i + n * (j + n * k)] = r < 10 ? 40.0f + float(r) : r < 13 ? 1200.0f : -1000.0f;
      }
  Volume v = NormaliseToU8(hu, {n, n, n}, Eigen::Vector3d::Constant(0.004), {}, keep_16_bits);
  v.source = "ct-ball";
  return v;
}

// 16-bit voxels go to the GPU as R16_UNORM and sample as the same
// normalised value as their 8-bit version: the two images agree.
TEST(Look, SixteenBitVolumeUploadsAsR16AndRendersLikeEightBit) {
  const Volume wide = CtBall(true);
  ASSERT_EQ(wide.voxels16.size(), wide.voxel_count());
  Result<Look> look = ChooseLook(wide);
  ASSERT_TRUE(look.ok());
  EXPECT_EQ(look->preset, TfPreset::kCtBone);
  const RgbaImage a = RenderVolumeLeft(wide, look->tf);
  ASSERT_FALSE(a.rgba.empty());
  Result<std::unique_ptr<VolumeRenderer>> r = VolumeRenderer::Create({}, CtBall(false), look->tf);
  ASSERT_TRUE(r.ok());
  Result<std::unique_ptr<TextureVolumeSource>> s16 =
      TextureVolumeSource::Create((*r)->device(), CtBall(true));
  Result<std::unique_ptr<TextureVolumeSource>> s8 =
      TextureVolumeSource::Create((*r)->device(), CtBall(false));
  ASSERT_TRUE(s16.ok() && s8.ok()) << s16.status().ToString();
  EXPECT_EQ((*s16)->texture_format(), VK_FORMAT_R16_UNORM);
  EXPECT_EQ((*s8)->texture_format(), VK_FORMAT_R8_UNORM);
  const RgbaImage b = RenderVolumeLeft(CtBall(false), look->tf);
  ASSERT_FALSE(b.rgba.empty());
  const Paleness pa = Measure(a);
  EXPECT_GT(pa.covered, 500);  // the bone shell is there
  EXPECT_TRUE(ImagesMatch(
      "ct_ball_16_vs_8", a.View(), b.View(),
      {.max_diff = 255, .mean = AtMost(2.0), .channels = ImageTolerance::Channels::kRgb}));
}

}  // namespace
}  // namespace cvbar
