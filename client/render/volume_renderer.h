// VolumeRenderer: headless Vulkan stereo direct volume rendering of one volume.
//
// Owns the Vulkan instance and device, the volume (through a VolumeSource),
// the stage list ({DvrStage} today) and one ViewportTarget per viewport. The
// frame's command buffer is recorded once at creation; RenderFrame() writes
// the per-viewport uniforms, submits, waits on a fence and hands every
// viewport's image to an OutputSink. The per-frame path creates no Vulkan
// object and allocates nothing itself (a PNG sink allocates for encoding).
//
//   RendererOptions opt;  // 2 viewports, 640 x 480, 8^3 bricks, DvrOptions{}
//   Result<std::unique_ptr<VolumeRenderer>> r =
//       VolumeRenderer::Create(opt, std::move(volume), TransferFunction::MriHead());
//   Status s = (*r)->RenderFrame(frame, scene, &png_sink);
//
// Not thread-safe; one frame in flight.
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "client/render/dvr_stage.h"
#include "client/render/output_sink.h"
#include "client/render/render_stage.h"
#include "client/render/transfer_function.h"
#include "client/render/viewport.h"
#include "client/render/volume.h"
#include "client/render/volume_source.h"
#include "client/render/vulkan_device.h"
#include "client/render/vulkan_instance.h"
#include "server/base/status.h"

namespace cvbar {

struct RendererOptions {
  int viewports = 2;   // images per frame (stereo: 2)
  int width_px = 640;  // per viewport
  int height_px = 480;
  int brick_size = 8;  // empty-space grid brick edge, voxels
  DvrOptions dvr;
  // viewports in [1, 16], sizes in [1, 16384], brick_size in [2, 64], dvr.Check().
  Status Check() const;
};

class VolumeRenderer {
 public:
  // kUnavailable "no Vulkan device ..." without a usable device, kNotFound
  // when the shaders are missing, kResourceExhausted when the volume does not fit.
  static Result<std::unique_ptr<VolumeRenderer>> Create(const RendererOptions& options,
                                                        Volume volume, const TransferFunction& tf);
  ~VolumeRenderer();
  VolumeRenderer(const VolumeRenderer&) = delete;
  VolumeRenderer& operator=(const VolumeRenderer&) = delete;

  // Renders every viewport of `frame` and passes each to `sink` (may be
  // null). kInvalidArgument when the frame's viewport count or sizes differ
  // from the options; a sink's error is returned as is.
  Status RenderFrame(const StereoFrame& frame, const SceneState& scene, OutputSink* sink);

  // Appends a stage after the existing ones (binds it, re-records). Set-up only.
  Status AppendStage(std::unique_ptr<RenderStage> stage);

  // Adaptive sampling: the DVR stage's ray step in voxels from the next
  // frame on (see AdaptiveSampling). kInvalidArgument outside (0, 16].
  Status SetStepVoxels(double step_voxels) { return dvr_->SetStepVoxels(step_voxels); }
  double step_voxels() const { return dvr_->step_voxels(); }
  // One ray per stride x stride pixels (nearest upscaling); [1, 8].
  Status SetPixelStride(int stride) { return dvr_->SetPixelStride(stride); }
  int pixel_stride() const { return dvr_->pixel_stride(); }

  const std::string& device_name() const { return device_.name(); }
  const VolumeInfo& volume_info() const { return source_->info(); }
  double occupied_fraction() const { return source_->occupied_fraction(); }
  // Submit-to-fence time of the last frame, ns (GPU work incl. readback copy).
  int64_t last_gpu_ns() const { return last_gpu_ns_; }

 private:
  VolumeRenderer() = default;
  Status Record();

  RendererOptions options_;
  VulkanInstance instance_;
  VulkanDevice device_;
  std::unique_ptr<VolumeSource> source_;
  std::vector<std::unique_ptr<RenderStage>> stages_;
  DvrStage* dvr_ = nullptr;  // owned by stages_
  std::vector<ViewportTarget> targets_;
  VkCommandBuffer cmd_ = VK_NULL_HANDLE;
  VkFence fence_ = VK_NULL_HANDLE;
  int64_t last_gpu_ns_ = 0;
};

}  // namespace cvbar
