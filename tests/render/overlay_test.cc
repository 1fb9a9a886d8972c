// The status overlay on the local Vulkan device (Mesa lavapipe here): the
// same DVR frame with and without OverlayStage must differ exactly in the
// top-left panel, text pixels white, the rest of the panel dark grey. Needs a
// Vulkan device: fails, never skips, without one.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdlib>
#include <vector>

#include "client/render/output_sink.h"
#include "client/render/overlay_stage.h"
#include "client/render/volume_renderer.h"
#include "tests/render/capture_sink.h"
#include "tests/render/golden.h"
#include "tests/render/render_fixture.h"

namespace cvbar {
namespace {

constexpr int kW = 320, kH = 120;  // wider than the panel, taller than it

// A bright 32^3 block filling most of the view, so the panel lies on volume.
Volume Block() {
  Volume v;
  v.dims = {32, 32, 32};
  v.spacing_m = Eigen::Vector3d::Constant(0.012);
  v.voxels.assign(v.voxel_count(), 200);
  return v;
}

// Jitter 0: both renderers produce the same DVR image.
std::unique_ptr<VolumeRenderer> BlockRenderer() {
  return MakeRenderer(TestRendererOptions(kW, kH), Block(), TransferFunction::MriHead());
}

TEST(OverlayTest, FontMapsLowerCaseAndBlanksUnknownCharacters) {
  EXPECT_EQ(OverlayGlyph('a'), OverlayGlyph('A'));
  const uint8_t* blank = OverlayGlyph('~');
  EXPECT_TRUE(std::all_of(blank, blank + 7, [](uint8_t r) { return r == 0; }));
  const uint8_t* one = OverlayGlyph('1');
  EXPECT_EQ(one[6], 0x0e);  // the foot of the 1
}

TEST(OverlayTest, DrawsTheTextInTheTopLeftCornerAndNothingElsewhere) {
  std::unique_ptr<VolumeRenderer> plain = BlockRenderer();
  std::unique_ptr<VolumeRenderer> with = BlockRenderer();
  ASSERT_TRUE(plain && with);
  Result<std::unique_ptr<OverlayStage>> stage = OverlayStage::Create(with->device());
  ASSERT_TRUE(stage.ok()) << stage.status().ToString();
  OverlayStage* overlay = stage->get();
  ASSERT_TRUE(with->AppendStage(std::move(stage).value()).ok());
  overlay->SetLines({"20.0 fps", "pose 12 ms tracked", "STALE: connection lost"});

  const StereoFrame frame = MakeStereoFrame(TestRig(kW, kH), {0, 0, 0.6});
  ASSERT_EQ(frame.viewports.size(), 2u);
  SceneState scene;
  CaptureSink a, b;
  ASSERT_TRUE(plain->RenderFrame(frame, scene, &a).ok());
  Status s = with->RenderFrame(frame, scene, &b);
  ASSERT_TRUE(s.ok()) << s.ToString();
  ASSERT_EQ(b.images.size(), 2u);
  // Outside the panel the very same pixels.
  EXPECT_TRUE(FramesMatch("outside_panel", b, a,
                          {.exclude = {0, 0, OverlayStage::kPanelW, OverlayStage::kPanelH}}));

  const uint32_t* mask = overlay->mask();
  for (int v = 0; v < 2; ++v) {
    int text = 0, bad_text = 0, bad_background = 0, lit_background = 0;
    for (int y = 0; y < OverlayStage::kPanelH; ++y)
      for (int x = 0; x < OverlayStage::kPanelW; ++x) {
        const uint8_t* p = &a.images[v][(size_t(y) * kW + x) * 4];
        const uint8_t* q = &b.images[v][(size_t(y) * kW + x) * 4];
        if (mask[y * OverlayStage::kPanelW + x]) {
          ++text;
          bad_text += !(q[0] == 255 && q[1] == 255 && q[2] == 255);
        } else {
          lit_background += p[0] > 40;
          for (int c = 0; c < 3; ++c) bad_background += q[c] != OverlayStage::kPanelGrey;
        }
      }
    EXPECT_GT(text, 200) << "viewport " << v;  // three lines of 5x7 glyphs
    EXPECT_EQ(bad_text, 0) << "viewport " << v;
    EXPECT_EQ(bad_background, 0) << "viewport " << v;
    EXPECT_GT(lit_background, 100) << "the panel should lie on the volume";
  }

  // New text: the next frame shows it (and only it).
  overlay->SetLines({});
  CaptureSink c;
  ASSERT_TRUE(with->RenderFrame(frame, scene, &c).ok());
  for (int y = 0; y < OverlayStage::kPanelH; ++y)
    for (int x = 0; x < OverlayStage::kPanelW; ++x)
      ASSERT_LT(c.images[0][(size_t(y) * kW + x) * 4], 250) << x << "," << y;
}

}  // namespace
}  // namespace cvbar
