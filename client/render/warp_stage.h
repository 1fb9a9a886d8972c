// WarpStage: the per-projector displacement warp (shaders/warp.comp.spv).
//
// Each viewport's DVR image is an off-axis view through the canvas
// rectangle, so its pixels are canvas points. A projector does not light
// that rectangle as a grid: the canvas calibration (calib/canvas_file.h)
// gives, per projector pixel, the canvas point (x, y) it lands on
// (projector_to_canvas). This stage runs after the DVR stage and, per
// viewport, writes an image of the projector's size whose pixel (u, v) is
// the DVR image sampled bilinearly at that canvas point; black (alpha 1)
// where projector_valid is 0 or the point lies outside the rendered
// rectangle. It then points `target.output` at that image, so the renderer
// reads back the projector's image instead of the canvas image.
//
// Design: the map is a storage buffer of float pairs (the bytes of an RG32F
// image) read once per pixel: no sampler, no storage-format feature needed,
// and the bilinear tap positions are exactly those of the CPU reference
// (WarpReference). The source is read with imageLoad (four taps), because
// the DVR target is a storage image.
//
//   Result<WarpMap> map = WarpMapFromProjector(canvas.projectors[0]);
//   Result<std::unique_ptr<WarpStage>> warp =
//       WarpStage::Create(device, {*map, *map}, CanvasRect::Of(canvas));
//   renderer->AppendStage(std::move(*warp));
//
// Its GPU time is measured with timestamp queries around its dispatches
// (LastFrameNs()). Presented (a display sink), it writes each projector's
// pixels straight into the acquired swapchain image (BindPresent), and it
// applies the late correction (SetLateCorrection) in the same sampling step.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <memory>
#include <vector>

#include "calib/canvas_file.h"
#include "client/gpu/compute_pipeline.h"
#include "client/gpu/vulkan_buffer.h"
#include "client/gpu/vulkan_descriptor_pool.h"
#include "client/gpu/vulkan_device.h"
#include "client/gpu/vulkan_handle.h"
#include "client/render/output_sink.h"
#include "client/render/present_sets.h"
#include "client/render/render_stage.h"
#include "client/view/frustum.h"

namespace cvbar {

// An axis-aligned canvas rectangle, metres, canvas frame (x right, y up).
struct CanvasRect {
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  static CanvasRect Of(const CanvasCalibration& c) { return {c.x0, c.y0, c.x1, c.y1}; }
  // The fronto-parallel CanvasGeometry (z = 0) the DVR renders for it.
  CanvasGeometry Geometry() const;
  // x1 > x0 and y1 > y0, finite.
  Status Check() const;
};

// One projector's projector_to_canvas map.
struct WarpMap {
  int width_px = 0, height_px = 0;
  // Row-major (x, y) per projector pixel, metres; a non-finite x or y marks
  // a pixel that shows black.
  std::vector<float> point_in_canvas;
  // Sizes in [1, 16384], point_in_canvas.size() == 2 * width * height.
  Status Check() const;
};

// Copies projector_to_canvas (CV_32FC2) and marks pixels with
// projector_valid 0 as black. kInvalidArgument naming the projector when the
// matrices are not height x width of the right types.
Result<WarpMap> WarpMapFromProjector(const ProjectorCalibration& p);

// A map that shows the rendered rectangle 1:1 on a width x height output
// (pixel centres on pixel centres): a display window without a canvas file.
WarpMap IdentityWarpMap(const CanvasRect& rect, int width_px, int height_px);

// The warp on the CPU, same taps and weights as warp.comp; the reference of
// the tests. Returns width x height x 4 bytes (RGBA).
std::vector<uint8_t> WarpReference(const RgbaImageView& source, const CanvasRect& rect,
                                   const WarpMap& map);

class WarpStage : public RenderStage {
 public:
  // maps[v] is viewport v's projector (one per viewport; Bind fails when
  // the counts differ). rect: the canvas rectangle every viewport renders
  // (Update fails when a frame's viewport shows another). kNotFound when
  // warp.comp.spv is missing, kInvalidArgument on a bad map or rect.
  static Result<std::unique_ptr<WarpStage>> Create(const VulkanDevice& device,
                                                   std::vector<WarpMap> maps,
                                                   const CanvasRect& rect);
  const char* name() const override { return "warp"; }
  Status Bind(std::vector<ViewportTarget>& targets) override;
  Status Update(const StereoFrame& frame, const SceneState& scene) override;
  void Record(VkCommandBuffer cmd, int viewport) const override;
  Status BindPresent(std::vector<ViewportTarget>& targets) override;
  bool writes_present() const override { return true; }

  // Late correction of viewport v from the next recorded frame on: the
  // pixel at canvas point c samples the rendered image at scale * c +
  // offset (metres; client/view/late_correction.h). Identity by default.
  void SetLateCorrection(int viewport, double scale, double offset_x, double offset_y);

  // GPU time of this stage's dispatches in the last frame, ns (all
  // viewports); -1 when the queue has no timestamps. Call after RenderFrame.
  int64_t LastFrameNs() const;

 private:
  WarpStage(const VulkanDevice& device, std::vector<WarpMap> maps, const CanvasRect& rect)
      : device_(device), maps_(std::move(maps)), rect_(rect) {}
  const VulkanDevice& device_;
  std::vector<WarpMap> maps_;
  CanvasRect rect_;
  ComputePipeline pipeline_;
  VulkanDescriptorPool pool_;
  VkOwned<VkQueryPool, vkDestroyQueryPool> queries_;  // empty: no timestamps
  double timestamp_ns_ = 0;                           // ns per timestamp tick; 0: no timestamps
  struct PerViewport {
    VulkanImage output;  // projector size, RGBA8 storage
    VulkanBuffer map;    // point_in_canvas, device-local
    VkDescriptorSet set = VK_NULL_HANDLE;
    VkImageView src_view = VK_NULL_HANDLE;  // the DVR image
    int src_width = 0, src_height = 0;
    float late[3] = {1, 0, 0};  // scale, offset x, offset y
  };
  std::vector<PerViewport> viewports_;
  std::vector<const ViewportTarget*> targets_;  // for the present index at Record
  PresentSets present_;
  mutable std::vector<uint64_t> stamps_;  // 2 per viewport, read back by LastFrameNs()
};

}  // namespace cvbar
