// RenderStage: one GPU pass of a frame, run per viewport in stage order.
//
// The renderer owns one ViewportTarget per viewport (its RGBA8 storage image
// and the host-visible buffer it is read back into) and a list of stages.
// Today the list is {DvrStage}; a per-projector displacement-warp stage (the
// canvas calibration's displacement map) is appended later and rewrites
// `target.output` to the image it produces, without touching the DVR stage.
// The renderer records every stage once into a per-frame command buffer and
// replays it: stages get the frame's data only through Update(), which
// writes persistently mapped uniforms and must not allocate.
//
// Between two stages the renderer inserts a compute-to-compute barrier on
// every target image; a stage that needs more (several dispatches) records
// its own barriers.
#pragma once

#include <vulkan/vulkan.h>

#include <vector>

#include "client/render/viewport.h"
#include "client/render/volume_source.h"
#include "client/render/vulkan_buffer.h"
#include "client/render/vulkan_image.h"
#include "server/base/status.h"

namespace cvbar {

struct ViewportTarget {
  int width_px = 0;
  int height_px = 0;
  VulkanImage color;      // RGBA8 storage image, always VK_IMAGE_LAYOUT_GENERAL
  VulkanBuffer readback;  // width * height * 4 bytes, host-visible, mapped
  // The image read back at the end of the frame; a later stage that writes
  // elsewhere points this at its own image. Never null after set-up.
  VulkanImage* output = nullptr;
};

// Per-frame scene state beyond the viewer: where the volume sits.
struct SceneState {
  VolumePlacement volume;
};

class RenderStage {
 public:
  virtual ~RenderStage() = default;
  virtual const char* name() const = 0;
  // Once, after the targets exist (descriptor sets, per-viewport buffers).
  virtual Status Bind(std::vector<ViewportTarget>& targets) = 0;
  // Per frame, host side, before the submission. Must not allocate.
  virtual Status Update(const StereoFrame& frame, const SceneState& scene) = 0;
  // Records this stage's work for one viewport (at set-up).
  virtual void Record(VkCommandBuffer cmd, int viewport) const = 0;
};

}  // namespace cvbar
