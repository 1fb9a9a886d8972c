// DvrStage: the direct-volume-rendering pass (shaders/dvr.comp.spv).
//
// Per viewport: one uniform buffer of ViewParams (eye, canvas pixel grid,
// texture_from_world, march parameters) and one descriptor set binding the
// viewport's output image, that buffer, the VolumeSource's 3D texture and
// empty-space grid, and the transfer function (an SSBO of 256 RGBA unorm16
// entries, alpha already corrected for the step, looked up at the nearest
// entry). One 8x8 workgroup per 8x8 pixels.
// Empty-space skipping and gradient shading are specialization constants,
// fixed when the pipeline is built.
//
//   DvrOptions dvr;  // 1 voxel steps, stop at alpha 0.95, skipping on
//   Result<std::unique_ptr<DvrStage>> stage = DvrStage::Create(device, source, tf, dvr);
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

#include "client/render/compute_pipeline.h"
#include "client/render/render_stage.h"
#include "client/render/transfer_function.h"
#include "client/render/volume_source.h"
#include "client/render/vulkan_buffer.h"
#include "client/render/vulkan_descriptor_pool.h"
#include "client/render/vulkan_device.h"

namespace cvbar {

struct DvrOptions {
  double step_voxels = 1.0;         // ray step in units of the smallest voxel edge
  double termination_alpha = 0.95;  // early ray termination
  bool empty_space_skipping = true;
  bool shading = false;  // gradient (6 extra samples) headlight shading
  double jitter = 1.0;   // per-pixel start offset, fraction of a step (hides ring artefacts)
  Eigen::Vector3f background = Eigen::Vector3f::Zero();  // linear RGB 0..1
  // step in (0, 16], termination in (0, 1], jitter in [0, 1], background in [0, 1].
  Status Check() const;
};

class DvrStage : public RenderStage {
 public:
  // Builds the pipeline and uploads the transfer function (corrected for the
  // step); calls source->SetTransferFunction(tf). kNotFound when
  // dvr.comp.spv is missing (names the path).
  static Result<std::unique_ptr<DvrStage>> Create(const VulkanDevice& device, VolumeSource* source,
                                                  const TransferFunction& tf,
                                                  const DvrOptions& options);

  const char* name() const override { return "dvr"; }
  Status Bind(std::vector<ViewportTarget>& targets) override;
  Status Update(const StereoFrame& frame, const SceneState& scene) override;
  void Record(VkCommandBuffer cmd, int viewport) const override;

  // Step length in metres for a placement (the smallest voxel edge times scale times step).
  double StepMetres(const VolumePlacement& placement) const;

 private:
  DvrStage(const VulkanDevice& device, VolumeSource* source, const DvrOptions& options)
      : device_(device), source_(source), options_(options) {}
  const VulkanDevice& device_;
  VolumeSource* source_;
  DvrOptions options_;
  // Workgroup shape in pixels. Measured on llvmpipe (2x800x600, ch2better):
  // 8x8 ahead of 16x4, 8x1 and 32x1 (square groups keep a SIMD row's rays coherent).
  int group_w_ = 8, group_h_ = 8;
  ComputePipeline pipeline_;
  VulkanBuffer tf_buffer_;
  VulkanDescriptorPool pool_;
  struct PerViewport {
    VulkanBuffer params;
    VkDescriptorSet set = VK_NULL_HANDLE;
    int width = 0, height = 0;
  };
  std::vector<PerViewport> viewports_;
};

}  // namespace cvbar
