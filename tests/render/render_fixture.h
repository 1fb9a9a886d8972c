// The set-up the renderer tests share: renderer options, a renderer that
// fails the test (never skips) without a Vulkan device, the default stereo
// rig and its frame for a head, and views of captured images.
//
//   std::unique_ptr<VolumeRenderer> r =
//       MakeRenderer(TestRendererOptions(160, 120), Block(), TransferFunction::MriHead());
//   ASSERT_TRUE(r);
//   const StereoFrame frame = MakeStereoFrame(TestRig(160, 120), {0, 0, 0.6});
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "client/render/output_sink.h"
#include "client/render/volume_renderer.h"
#include "client/view/viewport.h"
#include "client/volume/transfer_function.h"
#include "client/volume/volume.h"

namespace cvbar {

// width x height per eye, jitter 0: two renderers (or two frames) of the
// same scene draw the same image.
inline RendererOptions TestRendererOptions(int width, int height) {
  RendererOptions opt;
  opt.width_px = width;
  opt.height_px = height;
  opt.dvr.jitter = 0;
  return opt;
}

// The renderer, or nullptr after a failure that names the missing device
// (Mesa lavapipe, which scripts/setup installs) or whatever else went wrong.
inline std::unique_ptr<VolumeRenderer> MakeRenderer(const RendererOptions& options, Volume volume,
                                                    const TransferFunction& tf) {
  Result<std::unique_ptr<VolumeRenderer>> r =
      VolumeRenderer::Create(options, std::move(volume), tf);
  EXPECT_TRUE(r.ok()) << "needs a Vulkan device (Mesa lavapipe, installed by scripts/setup): "
                      << r.status().ToString();
  return r.ok() ? std::move(r).value() : nullptr;
}

// The default rig (a 0.4 x 0.3 m canvas centred on the origin, ipd 64 mm)
// at width x height per eye.
inline StereoRigOptions TestRig(int width, int height) {
  StereoRigOptions rig;
  rig.width_px = width;
  rig.height_px = height;
  return rig;
}

// The frame of a head at `head` facing the canvas (identity orientation);
// fails the test when an eye is not in front of the canvas.
inline StereoFrame MakeStereoFrame(const StereoRigOptions& rig, const Eigen::Vector3d& head) {
  StereoFrame frame;
  Status s = UpdateStereoFrame(rig, head, Eigen::Quaterniond::Identity(), &frame);
  EXPECT_TRUE(s.ok()) << s.ToString();
  return frame;
}

// A captured RGBA image of width x height as a view; an empty (0 x 0) view
// when the buffer does not hold that many pixels, which the comparator
// reports as a size mismatch.
inline RgbaImageView ViewOf(const std::vector<uint8_t>& rgba, int width, int height) {
  if (rgba.size() != size_t(width) * height * 4) return {};
  return {width, height, size_t(width) * 4, rgba.data()};
}

}  // namespace cvbar
