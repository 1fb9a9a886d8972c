#include "client/render/overlay_stage.h"

#include <algorithm>
#include <cctype>
#include <cstring>

namespace cvbar {
namespace {

struct Glyph {
  char c;
  uint8_t rows[7];
};

// 5x7 glyphs, rows top to bottom, bit 4 the leftmost pixel.
constexpr Glyph kFont[] = {
    {'%', {0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03}},
    {'\'', {0x04, 0x04, 0x08, 0x00, 0x00, 0x00, 0x00}},
    {'(', {0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02}},
    {')', {0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08}},
    {'+', {0x00, 0x04, 0x04, 0x1f, 0x04, 0x04, 0x00}},
    {',', {0x00, 0x00, 0x00, 0x00, 0x0c, 0x04, 0x08}},
    {'-', {0x00, 0x00, 0x00, 0x1f, 0x00, 0x00, 0x00}},
    {'.', {0x00, 0x00, 0x00, 0x00, 0x00, 0x0c, 0x0c}},
    {'/', {0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00}},
    {'0', {0x0e, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0e}},
    {'1', {0x04, 0x0c, 0x04, 0x04, 0x04, 0x04, 0x0e}},
    {'2', {0x0e, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1f}},
    {'3', {0x1f, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0e}},
    {'4', {0x02, 0x06, 0x0a, 0x12, 0x1f, 0x02, 0x02}},
    {'5', {0x1f, 0x10, 0x1e, 0x01, 0x01, 0x11, 0x0e}},
    {'6', {0x06, 0x08, 0x10, 0x1e, 0x11, 0x11, 0x0e}},
    {'7', {0x1f, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08}},
    {'8', {0x0e, 0x11, 0x11, 0x0e, 0x11, 0x11, 0x0e}},
    {'9', {0x0e, 0x11, 0x11, 0x0f, 0x01, 0x02, 0x0c}},
    {':', {0x00, 0x0c, 0x0c, 0x00, 0x0c, 0x0c, 0x00}},
    {'=', {0x00, 0x00, 0x1f, 0x00, 0x1f, 0x00, 0x00}},
    {'A', {0x0e, 0x11, 0x11, 0x1f, 0x11, 0x11, 0x11}},
    {'B', {0x1e, 0x11, 0x11, 0x1e, 0x11, 0x11, 0x1e}},
    {'C', {0x0e, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0e}},
    {'D', {0x1c, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1c}},
    {'E', {0x1f, 0x10, 0x10, 0x1e, 0x10, 0x10, 0x1f}},
    {'F', {0x1f, 0x10, 0x10, 0x1e, 0x10, 0x10, 0x10}},
    {'G', {0x0e, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0f}},
    {'H', {0x11, 0x11, 0x11, 0x1f, 0x11, 0x11, 0x11}},
    {'I', {0x0e, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0e}},
    {'J', {0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0c}},
    {'K', {0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11}},
    {'L', {0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1f}},
    {'M', {0x11, 0x1b, 0x15, 0x15, 0x11, 0x11, 0x11}},
    {'N', {0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11}},
    {'O', {0x0e, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0e}},
    {'P', {0x1e, 0x11, 0x11, 0x1e, 0x10, 0x10, 0x10}},
    {'Q', {0x0e, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0d}},
    {'R', {0x1e, 0x11, 0x11, 0x1e, 0x14, 0x12, 0x11}},
    {'S', {0x0f, 0x10, 0x10, 0x0e, 0x01, 0x01, 0x1e}},
    {'T', {0x1f, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}},
    {'U', {0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0e}},
    {'V', {0x11, 0x11, 0x11, 0x11, 0x11, 0x0a, 0x04}},
    {'W', {0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0a}},
    {'X', {0x11, 0x11, 0x0a, 0x04, 0x0a, 0x11, 0x11}},
    {'Y', {0x11, 0x11, 0x0a, 0x04, 0x04, 0x04, 0x04}},
    {'Z', {0x1f, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1f}},

};

constexpr uint8_t kBlank[7] = {};
constexpr int kGroup = 8;  // overlay.comp's local size

struct OverlayParams {
  int32_t sizes[4];  // panel w, h; image w, h
};

}  // namespace

const uint8_t* OverlayGlyph(char c) {
  const char u = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  for (const Glyph& g : kFont)
    if (g.c == u) return g.rows;
  return kBlank;
}

Result<std::unique_ptr<OverlayStage>> OverlayStage::Create(const VulkanDevice& device) {
  std::unique_ptr<OverlayStage> stage(new OverlayStage(device));
  CVBAR_ASSIGN_OR_RETURN(stage->pipeline_, ComputePipelineBuilder(device)
                                               .ShaderFile(ShaderPath("overlay.comp.spv"))
                                               .Binding(0, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE)
                                               .Binding(1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER)
                                               .PushConstantBytes(sizeof(OverlayParams))
                                               .Build());
  CVBAR_ASSIGN_OR_RETURN(stage->mask_, VulkanBufferBuilder(device)
                                           .Size(sizeof(uint32_t) * kPanelW * kPanelH)
                                           .Usage(VK_BUFFER_USAGE_STORAGE_BUFFER_BIT)
                                           .HostVisible()
                                           .Build());
  stage->SetLines({});
  return stage;
}

Status OverlayStage::Bind(std::vector<ViewportTarget>& targets) {
  const uint32_t n = static_cast<uint32_t>(targets.size());
  CVBAR_ASSIGN_OR_RETURN(pool_, VulkanDescriptorPoolBuilder(device_)
                                    .MaxSets(n)
                                    .Capacity(VK_DESCRIPTOR_TYPE_STORAGE_IMAGE, n)
                                    .Capacity(VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, n)
                                    .Build());
  viewports_.assign(n, PerViewport{});
  for (uint32_t v = 0; v < n; ++v) {
    PerViewport& pv = viewports_[v];
    CVBAR_CHECK(targets[v].output != nullptr);
    // Drawn into what the previous stage produced (the DVR or warp image).
    pv.image = targets[v].output;
    pv.width = static_cast<int>(pv.image->extent().width);
    pv.height = static_cast<int>(pv.image->extent().height);
    CVBAR_ASSIGN_OR_RETURN(pv.set, pool_.Allocate(pipeline_.set_layout()));
    DescriptorWriter(pv.set)
        .StorageImage(0, pv.image->view())
        .StorageBuffer(1, mask_.handle(), mask_.size())
        .Commit(device_);
  }
  targets_.clear();
  for (const ViewportTarget& t : targets) targets_.push_back(&t);
  return OkStatus();
}

Status OverlayStage::BindPresent(std::vector<ViewportTarget>& targets) {
  return present_.Bind(
      device_, pipeline_.set_layout(),
      {{VK_DESCRIPTOR_TYPE_STORAGE_IMAGE, 1}, {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1}}, targets,
      [this](VkDescriptorSet set, int, VkImageView dst) {
        DescriptorWriter(set)
            .StorageImage(0, dst)
            .StorageBuffer(1, mask_.handle(), mask_.size())
            .Commit(device_);
      });
}

Status OverlayStage::Update(const StereoFrame&, const SceneState&) {
  return mask_.FlushForDevice();
}

void OverlayStage::Record(VkCommandBuffer cmd, int viewport) const {
  const PerViewport& pv = viewports_[viewport];
  const ViewportTarget& t = *targets_[viewport];
  const VkDescriptorSet set = present_.For(t, viewport, pv.set);
  const int w = set == pv.set ? pv.width : t.present[t.present_index].width_px;
  const int h = set == pv.set ? pv.height : t.present[t.present_index].height_px;
  OverlayParams p{{kPanelW, kPanelH, w, h}};
  vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, pipeline_.handle());
  vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, pipeline_.layout(), 0, 1, &set, 0,
                          nullptr);
  vkCmdPushConstants(cmd, pipeline_.layout(), VK_SHADER_STAGE_COMPUTE_BIT, 0, sizeof(p), &p);
  vkCmdDispatch(cmd, (kPanelW + kGroup - 1) / kGroup, (kPanelH + kGroup - 1) / kGroup, 1);
}

void OverlayStage::SetLines(std::initializer_list<std::string_view> lines) {
  uint32_t* m = static_cast<uint32_t*>(mask_.mapped());
  std::memset(m, 0, sizeof(uint32_t) * kPanelW * kPanelH);
  int line = 0;
  for (std::string_view text : lines) {
    if (line >= kLines) break;
    const int columns = std::min<int>(kColumns, static_cast<int>(text.size()));
    for (int col = 0; col < columns; ++col) {
      const uint8_t* g = OverlayGlyph(text[col]);
      const int x0 = kMargin + col * kCellW, y0 = kMargin + line * kCellH;
      for (int r = 0; r < 7; ++r)
        for (int b = 0; b < 5; ++b)
          if (g[r] & (0x10 >> b)) m[(y0 + r) * kPanelW + x0 + b] = 1;
    }
    ++line;
  }
}

}  // namespace cvbar
