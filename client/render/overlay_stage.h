// OverlayStage: the Viewport2D status overlay (shaders/overlay.comp.spv).
//
// A panel of up to kLines lines of kColumns characters in the top-left
// corner of every output (after the warp, so it shows on the projector's
// pixels): frame rate, pose age, tracked flag, warnings. The text is drawn on
// the CPU with a built-in 5x7 bitmap font (upper case, digits and . : - % /
// ' ( ) = , +; lower case is shown as upper case, anything else as a blank)
// into a host-visible mask buffer; the compute pass fills the panel with
// dark grey (kPanelGrey) and writes its text pixels white, writing only (so
// it draws into a display's swapchain image too, BindPresent). Pixels
// outside the panel are left unchanged.
// Off by default (`--overlay`) so golden images stay clean.
//
//   Result<std::unique_ptr<OverlayStage>> o = OverlayStage::Create(renderer->device());
//   OverlayStage* overlay = o->get();
//   renderer->AppendStage(std::move(*o));
//   overlay->SetLines({"20.0 FPS", "POSE 12 MS TRACKED"});  // before RenderFrame
#pragma once

#include <vulkan/vulkan.h>

#include <cstdint>
#include <initializer_list>
#include <memory>
#include <string_view>
#include <vector>

#include "client/gpu/compute_pipeline.h"
#include "client/gpu/vulkan_buffer.h"
#include "client/gpu/vulkan_descriptor_pool.h"
#include "client/gpu/vulkan_device.h"
#include "client/render/present_sets.h"
#include "client/render/render_stage.h"

namespace cvbar {

class OverlayStage : public RenderStage {
 public:
  static constexpr int kLines = 4;
  static constexpr int kColumns = 40;
  static constexpr int kCellW = 6, kCellH = 9;  // px per character: 5x7 glyph + spacing
  static constexpr int kMargin = 3;             // px around the text
  static constexpr int kPanelW = 2 * kMargin + kColumns * kCellW - 1;
  static constexpr int kPanelH = 2 * kMargin + kLines * kCellH - 2;
  static constexpr int kPanelGrey = 24;  // the panel's background, 0..255 (overlay.comp)

  // kNotFound when overlay.comp.spv is missing.
  static Result<std::unique_ptr<OverlayStage>> Create(const VulkanDevice& device);
  const char* name() const override { return "overlay"; }
  Status Bind(std::vector<ViewportTarget>& targets) override;
  Status Update(const StereoFrame& frame, const SceneState& scene) override;
  void Record(VkCommandBuffer cmd, int viewport) const override;
  Status BindPresent(std::vector<ViewportTarget>& targets) override;
  bool writes_present() const override { return true; }

  // Replaces the text (lines past kLines and characters past kColumns are
  // cut). Call between frames; does not allocate.
  void SetLines(std::initializer_list<std::string_view> lines);
  // The panel mask, row-major kPanelW x kPanelH, 1 = text pixel (tests).
  const uint32_t* mask() const { return static_cast<const uint32_t*>(mask_.mapped()); }

 private:
  explicit OverlayStage(const VulkanDevice& device) : device_(device) {}
  const VulkanDevice& device_;
  ComputePipeline pipeline_;
  VulkanBuffer mask_;  // host-visible, kPanelW * kPanelH uints
  VulkanDescriptorPool pool_;
  struct PerViewport {
    VkDescriptorSet set = VK_NULL_HANDLE;
    const VulkanImage* image = nullptr;
    int width = 0, height = 0;
  };
  std::vector<PerViewport> viewports_;
  std::vector<const ViewportTarget*> targets_;  // for the present index at Record
  PresentSets present_;
};

// The 5x7 glyph of c: 7 rows, bit 4 the leftmost pixel. Blank for
// characters the font lacks.
const uint8_t* OverlayGlyph(char c);

}  // namespace cvbar
