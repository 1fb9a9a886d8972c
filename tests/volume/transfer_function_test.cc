// Transfer functions (client/volume/transfer_function.cc): table files,
// presets and the automatic look from the histogram, on synthetic volumes and
// Colin27.
#include "client/volume/transfer_function.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "client/volume/volume.h"
#include "tests/temp_dir.h"
#include "tests/volume/volume_files.h"

namespace cvbar {
namespace {

using cvbar::testing_util::TempDir;
using namespace volumetest;  // tests/volume/volume_files.h

Volume SyntheticVolume(const std::vector<uint8_t>& voxels, double lo, double hi) {
  Volume v;
  v.dims = {int(voxels.size()), 1, 1};
  v.voxels = voxels;
  v.window_low = lo;
  v.window_high = hi;
  v.source = "synthetic";
  return v;
}

TEST(TransferFunctionFile, NormalisedAndDataUnitsInterpolateLinearly) {
  const Volume v = SyntheticVolume({0, 255}, -1000, 1550);  // 10 data units per u8 step
  // Normalised 0..1 of the window -1000..1550: points at u8 entries 51 and 153.
  Result<TransferFunction> n = ParseTransferFunctionText(
      "# two points\n\n0.2 0 0 0 0\n0.6  1 0.5 0.25 0.4  # dense\n", "n.tf", v, -1000, 1550);
  ASSERT_TRUE(n.ok()) << n.status().ToString();
  EXPECT_FLOAT_EQ(n->entries()[51].w(), 0.0f);
  EXPECT_NEAR(n->entries()[102].w(), 0.2f, 1e-5);  // halfway
  EXPECT_NEAR(n->entries()[102].x(), 0.5f, 1e-5);
  EXPECT_FLOAT_EQ(n->entries()[200].w(), 0.4f);  // held after the last point
  // The same table in Hounsfield-like data units.
  Result<TransferFunction> d = ParseTransferFunctionText(
      "units data\n-490 0 0 0 0\n530 1 0.5 0.25 0.4\n", "d.tf", v, -1000, 1550);
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  for (int e : {40, 51, 80, 102, 130, 153, 220})
    EXPECT_NEAR(d->entries()[e].w(), n->entries()[e].w(), 1e-5) << "entry " << e;
  // Normalised values follow the window: [0, 1] of -490..530 is the same table.
  Result<TransferFunction> w =
      ParseTransferFunctionText("0 0 0 0 0\n1 1 0.5 0.25 0.4\n", "w.tf", v, -490, 530);
  ASSERT_TRUE(w.ok());
  EXPECT_NEAR(w->entries()[102].w(), n->entries()[102].w(), 1e-5);
}

TEST(TransferFunctionFile, BadLinesNameFileAndLine) {
  const Volume v = SyntheticVolume({0, 255}, 0, 255);
  auto error = [&](const std::string& text) {
    Result<TransferFunction> r = ParseTransferFunctionText(text, "x.tf", v, 0, 255);
    EXPECT_FALSE(r.ok()) << text;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    return r.ok() ? std::string() : r.status().message();
  };
  EXPECT_EQ(error("0 0 0 0 0\n# ok\n0.5 1 1\n"), "x.tf:3: expected 'value r g b a', got 3 fields");
  EXPECT_EQ(error("0 0 0 zero 0\n"), "x.tf:1: 'zero' is not a number");
  EXPECT_EQ(error("0.5 0 0 0 0\n0.4 0 0 0 0\n"),
            "x.tf:2: values must ascend ('0.4' after a larger one)");
  EXPECT_EQ(error("0 0 0 0 1.5\n"), "x.tf:1: '1.5': colour and opacity must be in [0, 1]");
  EXPECT_EQ(error("2 0 0 0 0\n"), "x.tf:1: '2': a normalised value must be in [0, 1]");
  EXPECT_EQ(error("units kelvin\n"), "x.tf:1: expected 'units data' or 'units normalised'");
  EXPECT_EQ(error("# nothing\n"), "x.tf: no points (want lines 'value r g b a')");
  LookOptions o;
  o.tf_path = "/nonexistent/look.tf";
  EXPECT_EQ(ChooseLook(v, o).status().code(), StatusCode::kNotFound);
}

// --tf /dev/zero (size 0, never ends) is refused after 1 MiB instead of
// being read until memory runs out.
TEST(TransferFunctionFile, EndlessFileIsRefusedAtTheLimit) {
  const Volume v = SyntheticVolume({0, 255}, 0, 255);
  LookOptions o;
  o.tf_path = "/dev/zero";
  const Result<Look> look = ChooseLook(v, o);
  ASSERT_FALSE(look.ok());
  EXPECT_EQ(look.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(look.status().message(), "/dev/zero: larger than 1048576 bytes");
}

TEST(Look, PresetNames) {
  for (TfPreset p : {TfPreset::kAuto, TfPreset::kMriHead, TfPreset::kMriBrain,
                     TfPreset::kCtSoftTissue, TfPreset::kCtBone})
    EXPECT_EQ(ParseTfPreset(TfPresetName(p)).value(), p);
  EXPECT_EQ(ParseTfPreset("bone").status().message(),
            "'bone' is not auto|mri-head|mri-brain|ct-soft-tissue|ct-bone");
}

// 60% background at 0 and 3, the rest uniform over u8 100..199: the window
// is the foreground's 1st..99.5th percentile, not the whole range.
TEST(Look, HistogramWindowSkipsTheBackgroundMode) {
  std::vector<uint8_t> voxels;
  for (int i = 0; i < 6000; ++i) voxels.push_back(i % 2 ? 0 : 3);
  for (int i = 0; i < 4000; ++i) voxels.push_back(uint8_t(100 + i % 100));
  const Volume v = SyntheticVolume(voxels, 0, 255);
  const HistogramWindow h = AnalyseHistogram(v);
  EXPECT_GE(h.background_max, 3 / 255.0);
  EXPECT_LT(h.background_max, 100 / 255.0);
  EXPECT_NEAR(h.foreground_fraction, 0.4, 1e-9);
  EXPECT_NEAR(h.low, 101 / 255.0, 1.5 / 255);
  EXPECT_NEAR(h.high, 199 / 255.0, 1.5 / 255);
  Result<Look> look = ChooseLook(v);
  ASSERT_TRUE(look.ok());
  EXPECT_EQ(look->preset, TfPreset::kMriBrain);
  EXPECT_EQ(look->modality, "MRI");
  EXPECT_NEAR(look->window_low, 101, 1.5);
  EXPECT_NEAR(look->window_high, 199, 1.5);
  // Clear below the window, opaque-ish at its top.
  EXPECT_EQ(look->tf.MaxAlpha(0, 100), 0.0f);
  EXPECT_GT(look->tf.entries()[199].w(), 0.1f);
}

TEST(Look, HounsfieldRangeIsCtWithKnownTissueWindows) {
  const Volume ct = SyntheticVolume({0, 128, 255}, -1024, 3071);
  Result<Look> look = ChooseLook(ct);
  ASSERT_TRUE(look.ok());
  EXPECT_EQ(look->modality, "CT");
  EXPECT_EQ(look->preset, TfPreset::kCtBone);
  EXPECT_EQ(look->window_low, 200);
  EXPECT_EQ(look->window_high, 2000);
  const auto entry = [&](double hu) { return int(std::lround((hu + 1024) / 4095 * 255)); };
  EXPECT_EQ(look->tf.MaxAlpha(0, entry(190)), 0.0f);  // soft tissue clear under bone
  EXPECT_GT(look->tf.entries()[entry(1500)].w(), 0.05f);
  LookOptions soft;
  soft.preset = TfPreset::kCtSoftTissue;
  look = ChooseLook(ct, soft);
  ASSERT_TRUE(look.ok());
  EXPECT_EQ(look->window_low, -100);
  EXPECT_EQ(look->window_high, 300);
  soft.window = std::array<double, 2>{5000, 6000};
  EXPECT_EQ(ChooseLook(ct, soft).status().message(),
            "--window: 5000,6000 lies outside synthetic's data range -1024..3071");
}

// Opacities are per millimetre: half-size voxels get the alpha that gives
// the same opacity over the same distance.
TEST(Look, PresetOpacityFollowsTheVoxelSize) {
  Volume mm = SyntheticVolume({0, 255}, 0, 255);
  Volume half = mm;
  half.spacing_m = Eigen::Vector3d::Constant(0.0005);
  LookOptions o;
  o.preset = TfPreset::kMriBrain;
  o.window = std::array<double, 2>{0, 255};
  const float a1 = ChooseLook(mm, o)->tf.entries()[255].w();
  const float a05 = ChooseLook(half, o)->tf.entries()[255].w();
  EXPECT_NEAR(1 - (1 - a05) * (1 - a05), a1, 1e-5);
}

// 16-bit sources keep a voxels16 copy that resolves steps 8 bits merge.

TEST(Look, Colin27DefaultWindows) {
  const std::string better = "/usr/share/mricron/templates/ch2better.nii.gz";
  for (const std::string& path : {std::string(kDefaultVolumePath), better}) {
    if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " missing";
  }
  Result<Volume> v1 = LoadVolume(kDefaultVolumePath);
  Result<Volume> v05 = LoadVolume(better);
  ASSERT_TRUE(v1.ok() && v05.ok());
  Result<Look> l1 = ChooseLook(*v1), l05 = ChooseLook(*v05);
  ASSERT_TRUE(l1.ok() && l05.ok());
  EXPECT_EQ(l1->preset, TfPreset::kMriBrain);
  EXPECT_NEAR(l1->window_low, 11, 3);
  EXPECT_NEAR(l1->window_high, 188, 5);
  EXPECT_NEAR(l05->window_low, 62, 3);
  EXPECT_NEAR(l05->window_high, 120, 3);
}

}  // namespace
}  // namespace cvbar
