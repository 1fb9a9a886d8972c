// Golden images of the default look (ChooseLook) of both Colin27 volumes on
// the local Vulkan device (Mesa lavapipe here), and a check that the 0.5 mm
// volume is not washed out. Fails, never skips, without a Vulkan device or
// the volumes (scripts/setup installs both).
//
// Goldens: tests/data/look_<volume>_left.png, 160x120 RGB, left eye, head at
// (0, 0, 0.6) m, volume at the canvas centre, jitter 0. Tolerance: the mean
// absolute difference over all channels <= 3 levels and at most 2% of the
// pixels with a channel more than 40 levels off (driver and shader
// rounding). On failure the actual image and a diff (x4) are written to
// $CVBAR_LOOK_OUT (default /tmp/cvbar_look_test). To approve new goldens:
//   CVBAR_UPDATE_GOLDENS=1 CVBAR_SOURCE_DIR=$PWD build/tests/test_render_look
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "client/render/output_sink.h"
#include "client/render/render_app.h"
#include "client/render/volume_renderer.h"
#include "client/render/volume_source.h"
#include "client/view/frustum.h"
#include "client/volume/transfer_function.h"
#include "client/volume/volume.h"

namespace cvbar {
namespace {

constexpr int kW = 160, kH = 120;
const char* const kBetter = "/usr/share/mricron/templates/ch2better.nii.gz";

// Keeps the left eye's RGBA image.
class LeftSink : public OutputSink {
 public:
  Status Consume(const StereoFrame&, int viewport, const RgbaImageView& image) override {
    if (viewport != 0) return OkStatus();
    rgba = cv::Mat(image.height, image.width, CV_8UC4);
    for (int y = 0; y < image.height; ++y)
      std::copy(image.row(y), image.row(y) + image.width * 4, rgba.ptr<uint8_t>(y));
    return OkStatus();
  }
  cv::Mat rgba;
};

// The left eye's RGBA image of `path` under `tf` (the default look when null).
cv::Mat RenderLeft(const std::string& path, const TransferFunction* tf = nullptr) {
  Result<Volume> volume = LoadVolume(path);
  EXPECT_TRUE(volume.ok()) << volume.status().ToString();
  if (!volume.ok()) return {};
  Result<Look> look = ChooseLook(*volume);
  EXPECT_TRUE(look.ok()) << look.status().ToString();
  if (!look.ok()) return {};
  RendererOptions opt;
  opt.width_px = kW;
  opt.height_px = kH;
  opt.dvr.jitter = 0;
  Result<std::unique_ptr<VolumeRenderer>> r =
      VolumeRenderer::Create(opt, std::move(volume).value(), tf ? *tf : look->tf);
  EXPECT_TRUE(r.ok()) << "needs a Vulkan device (Mesa lavapipe): " << r.status().ToString();
  if (!r.ok()) return {};
  StereoRigOptions rig;
  rig.canvas = CanvasGeometry::Centered(0.4, 0.3);
  rig.width_px = kW;
  rig.height_px = kH;
  StereoFrame frame;
  EXPECT_TRUE(UpdateStereoFrame(rig, {0, 0, 0.6}, Eigen::Quaterniond::Identity(), &frame).ok());
  LeftSink sink;
  Status s = (*r)->RenderFrame(frame, SceneState{}, &sink);
  EXPECT_TRUE(s.ok()) << s.ToString();
  return sink.rgba;
}

// RGBA -> OpenCV's BGR (alpha dropped, as in the PNG sink).
cv::Mat Rgb(const cv::Mat& rgba) {
  cv::Mat bgr(rgba.rows, rgba.cols, CV_8UC3);
  for (int y = 0; y < rgba.rows; ++y)
    for (int x = 0; x < rgba.cols; ++x) {
      const cv::Vec4b c = rgba.at<cv::Vec4b>(y, x);
      bgr.at<cv::Vec3b>(y, x) = cv::Vec3b(c[2], c[1], c[0]);
    }
  return bgr;
}

void ExpectMatchesGolden(const cv::Mat& rgba, const std::string& name) {
  ASSERT_FALSE(rgba.empty());
  const cv::Mat actual = Rgb(rgba);
  const char* src = std::getenv("CVBAR_SOURCE_DIR");
  ASSERT_NE(src, nullptr) << "CVBAR_SOURCE_DIR unset (ctest sets it)";
  const std::string golden_path = std::string(src) + "/tests/data/" + name + ".png";
  if (std::getenv("CVBAR_UPDATE_GOLDENS") != nullptr) {
    ASSERT_TRUE(cv::imwrite(golden_path, actual, {cv::IMWRITE_PNG_COMPRESSION, 9}));
    GTEST_SUCCEED() << "wrote " << golden_path;
    return;
  }
  const cv::Mat golden = cv::imread(golden_path, cv::IMREAD_COLOR);
  ASSERT_FALSE(golden.empty()) << golden_path << ": missing or not a PNG";
  ASSERT_EQ(golden.size(), actual.size()) << golden_path;
  cv::Mat diff;
  cv::absdiff(golden, actual, diff);
  const double mean = cv::mean(diff.reshape(1))[0];
  cv::Mat worst;
  cv::reduce(diff.reshape(1, diff.rows * diff.cols), worst, 1, cv::REDUCE_MAX);
  const double off = cv::countNonZero(worst > 40) / double(worst.rows);
  EXPECT_LE(mean, 3.0) << name << ": mean |diff| " << mean;
  EXPECT_LE(off, 0.02) << name << ": " << 100 * off << "% of pixels off by > 40";
  if (mean > 3.0 || off > 0.02) {
    const char* out_env = std::getenv("CVBAR_LOOK_OUT");
    const std::string out = out_env ? out_env : "/tmp/cvbar_look_test";
    std::filesystem::create_directories(out);
    cv::imwrite(out + "/" + name + "_actual.png", actual);
    cv::imwrite(out + "/" + name + "_diff.png", diff * 4);
    ADD_FAILURE() << "actual and diff written to " << out << "/" << name << "_{actual,diff}.png";
  }
}

// Over the covered pixels (accumulated opacity > 0.5): the fraction that is
// pale (bright, luma >= 160, and barely coloured, saturation (max - min) /
// max < 0.35: white to beige) and the standard deviation of luma (0..255).
struct Paleness {
  int covered = 0;
  double pale_fraction = 0;
  double luma_sd = 0;
};
Paleness Measure(const cv::Mat& rgba) {
  Paleness p;
  double sum = 0, sum2 = 0;
  int pale = 0;
  for (int y = 0; y < rgba.rows; ++y) {
    for (int x = 0; x < rgba.cols; ++x) {
      const cv::Vec4b c = rgba.at<cv::Vec4b>(y, x);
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
  ExpectMatchesGolden(RenderLeft(kDefaultVolumePath), "look_ch2_left");
}

TEST(Look, Colin27HalfMillimetreMatchesGolden) {
  ExpectMatchesGolden(RenderLeft(kBetter), "look_ch2better_left");
}

// The 1 mm preset (today's old default) on the 0.5 mm volume is the
// washed-out pale blob; the histogram default shows the folded surface.
TEST(Look, HalfMillimetreDefaultIsNotWashedOut) {
  const cv::Mat def = RenderLeft(kBetter);
  ASSERT_FALSE(def.empty());
  const TransferFunction old = TransferFunction::MriHead();
  const cv::Mat washed = RenderLeft(kBetter, &old);
  ASSERT_FALSE(washed.empty());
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

cv::Mat RenderVolumeLeft(Volume volume, const TransferFunction& tf) {
  RendererOptions opt;
  opt.width_px = kW;
  opt.height_px = kH;
  opt.dvr.jitter = 0;
  Result<std::unique_ptr<VolumeRenderer>> r = VolumeRenderer::Create(opt, std::move(volume), tf);
  EXPECT_TRUE(r.ok()) << "needs a Vulkan device (Mesa lavapipe): " << r.status().ToString();
  if (!r.ok()) return {};
  StereoRigOptions rig;
  rig.canvas = CanvasGeometry::Centered(0.4, 0.3);
  rig.width_px = kW;
  rig.height_px = kH;
  StereoFrame frame;
  EXPECT_TRUE(UpdateStereoFrame(rig, {0, 0, 0.6}, Eigen::Quaterniond::Identity(), &frame).ok());
  LeftSink sink;
  EXPECT_TRUE((*r)->RenderFrame(frame, SceneState{}, &sink).ok());
  return sink.rgba;
}

// 16-bit voxels go to the GPU as R16_UNORM and sample as the same
// normalised value as their 8-bit version: the two images agree.
TEST(Look, SixteenBitVolumeUploadsAsR16AndRendersLikeEightBit) {
  const Volume wide = CtBall(true);
  ASSERT_EQ(wide.voxels16.size(), wide.voxel_count());
  Result<Look> look = ChooseLook(wide);
  ASSERT_TRUE(look.ok());
  EXPECT_EQ(look->preset, TfPreset::kCtBone);
  const cv::Mat a = RenderVolumeLeft(wide, look->tf);
  ASSERT_FALSE(a.empty());
  Result<std::unique_ptr<VolumeRenderer>> r = VolumeRenderer::Create({}, CtBall(false), look->tf);
  ASSERT_TRUE(r.ok());
  Result<std::unique_ptr<TextureVolumeSource>> s16 =
      TextureVolumeSource::Create((*r)->device(), CtBall(true));
  Result<std::unique_ptr<TextureVolumeSource>> s8 =
      TextureVolumeSource::Create((*r)->device(), CtBall(false));
  ASSERT_TRUE(s16.ok() && s8.ok()) << s16.status().ToString();
  EXPECT_EQ((*s16)->texture_format(), VK_FORMAT_R16_UNORM);
  EXPECT_EQ((*s8)->texture_format(), VK_FORMAT_R8_UNORM);
  const cv::Mat b = RenderVolumeLeft(CtBall(false), look->tf);
  ASSERT_FALSE(b.empty());
  const Paleness pa = Measure(a);
  EXPECT_GT(pa.covered, 500);  // the bone shell is there
  cv::Mat diff;
  cv::absdiff(Rgb(a), Rgb(b), diff);
  EXPECT_LE(cv::mean(diff.reshape(1))[0], 2.0);
}

}  // namespace
}  // namespace cvbar
