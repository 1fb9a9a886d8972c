#include "client/render/warp_stage.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "client/gpu/vulkan_check.h"

namespace cvbar {
namespace {

// A canvas point far outside any canvas: what an invalid pixel samples.
constexpr float kOutside = 1e30f;
// Pixels per dimension of one workgroup (warp.comp's local size).
constexpr int kGroup = 8;

// Push constants, mirror of warp.comp's Params.
struct WarpParams {
  float rect[4];
  float rect_size[4];
  int32_t sizes[4];
  float late[4];
};
static_assert(sizeof(WarpParams) == 64, "push-constant layout of warp.comp");

float ToFloat(uint8_t v) { return v / 255.0f; }

}  // namespace

CanvasGeometry CanvasRect::Geometry() const {
  CanvasGeometry g;
  g.lower_left = {x0, y0, 0};
  g.lower_right = {x1, y0, 0};
  g.upper_left = {x0, y1, 0};
  return g;
}

Status CanvasRect::Check() const {
  if (!(std::isfinite(x0) && std::isfinite(x1) && std::isfinite(y0) && std::isfinite(y1)) ||
      !(x1 > x0 && y1 > y0))
    return InvalidArgument("canvas rectangle: needs x0 < x1 and y0 < y1 (metres)");
  return OkStatus();
}

Status WarpMap::Check() const {
  if (width_px < 1 || width_px > 16384 || height_px < 1 || height_px > 16384)
    return InvalidArgument("warp map: size " + std::to_string(width_px) + "x" +
                           std::to_string(height_px) + " outside [1, 16384]");
  if (point_in_canvas.size() != 2 * size_t(width_px) * size_t(height_px))
    return InvalidArgument("warp map: " + std::to_string(point_in_canvas.size() / 2) +
                           " points for " + std::to_string(width_px) + "x" +
                           std::to_string(height_px) + " pixels");
  return OkStatus();
}

Result<WarpMap> WarpMapFromProjector(const ProjectorCalibration& p) {
  const std::string at = "projector '" + p.name + "': ";
  if (p.projector_to_canvas.type() != CV_32FC2 || p.projector_to_canvas.rows != p.height ||
      p.projector_to_canvas.cols != p.width)
    return InvalidArgument(at + "projector_to_canvas is not " + std::to_string(p.height) + "x" +
                           std::to_string(p.width) + " CV_32FC2");
  if (p.projector_valid.type() != CV_8U || p.projector_valid.rows != p.height ||
      p.projector_valid.cols != p.width)
    return InvalidArgument(at + "projector_valid is not " + std::to_string(p.height) + "x" +
                           std::to_string(p.width) + " CV_8U");
  WarpMap m;
  m.width_px = p.width;
  m.height_px = p.height;
  m.point_in_canvas.resize(2 * size_t(p.width) * size_t(p.height));
  for (int r = 0; r < p.height; ++r) {
    const cv::Vec2f* src = p.projector_to_canvas.ptr<cv::Vec2f>(r);
    const uint8_t* valid = p.projector_valid.ptr<uint8_t>(r);
    float* dst = m.point_in_canvas.data() + 2 * size_t(r) * p.width;
    for (int c = 0; c < p.width; ++c) {
      const bool ok = valid[c] != 0 && std::isfinite(src[c][0]) && std::isfinite(src[c][1]);
      dst[2 * c] = ok ? src[c][0] : kOutside;
      dst[2 * c + 1] = ok ? src[c][1] : kOutside;
    }
  }
  return m;
}

WarpMap IdentityWarpMap(const CanvasRect& rect, int width_px, int height_px) {
  WarpMap m;
  m.width_px = width_px;
  m.height_px = height_px;
  m.point_in_canvas.resize(2 * size_t(width_px) * size_t(height_px));
  const double w_m = rect.x1 - rect.x0, h_m = rect.y1 - rect.y0;
  for (int v = 0; v < height_px; ++v) {
    for (int u = 0; u < width_px; ++u) {
      float* p = &m.point_in_canvas[2 * (size_t(v) * width_px + u)];
      p[0] = float(rect.x0 + (u + 0.5) * w_m / width_px);
      p[1] = float(rect.y1 - (v + 0.5) * h_m / height_px);
    }
  }
  return m;
}

std::vector<uint8_t> WarpReference(const RgbaImageView& source, const CanvasRect& rect,
                                   const WarpMap& map) {
  std::vector<uint8_t> out(size_t(map.width_px) * map.height_px * 4, 0);
  const float w_m = float(rect.x1 - rect.x0), h_m = float(rect.y1 - rect.y0);
  const float ppm_x = source.width / w_m, ppm_y = source.height / h_m;
  for (int v = 0; v < map.height_px; ++v) {
    for (int u = 0; u < map.width_px; ++u) {
      uint8_t* o = &out[(size_t(v) * map.width_px + u) * 4];
      o[3] = 255;
      const float x = map.point_in_canvas[2 * (size_t(v) * map.width_px + u)];
      const float y = map.point_in_canvas[2 * (size_t(v) * map.width_px + u) + 1];
      const float dx = x - float(rect.x0), dy = float(rect.y1) - y;
      if (!(std::isfinite(x) && std::isfinite(y)) ||
          !(dx >= 0 && dy >= 0 && dx <= w_m && dy <= h_m))
        continue;
      const float fx = dx * ppm_x - 0.5f, fy = dy * ppm_y - 0.5f;
      const float x0 = std::floor(fx), y0 = std::floor(fy);
      const float wx = fx - x0, wy = fy - y0;
      auto clampi = [](int i, int n) { return std::clamp(i, 0, n - 1); };
      const int ix0 = clampi(int(x0), source.width), ix1 = clampi(int(x0) + 1, source.width);
      const int iy0 = clampi(int(y0), source.height), iy1 = clampi(int(y0) + 1, source.height);
      for (int ch = 0; ch < 4; ++ch) {
        auto at = [&](int ix, int iy) { return ToFloat(source.row(iy)[4 * ix + ch]); };
        const float top = at(ix0, iy0) + (at(ix1, iy0) - at(ix0, iy0)) * wx;
        const float bottom = at(ix0, iy1) + (at(ix1, iy1) - at(ix0, iy1)) * wx;
        const float value = top + (bottom - top) * wy;
        o[ch] = static_cast<uint8_t>(std::lround(std::clamp(value, 0.0f, 1.0f) * 255.0f));
      }
    }
  }
  return out;
}

Result<std::unique_ptr<WarpStage>> WarpStage::Create(const VulkanDevice& device,
                                                     std::vector<WarpMap> maps,
                                                     const CanvasRect& rect) {
  CVBAR_RETURN_IF_ERROR(rect.Check());
  if (maps.empty()) return InvalidArgument("warp: no projector maps");
  for (const WarpMap& m : maps) CVBAR_RETURN_IF_ERROR(m.Check());
  std::unique_ptr<WarpStage> stage(new WarpStage(device, std::move(maps), rect));
  CVBAR_ASSIGN_OR_RETURN(stage->pipeline_, ComputePipelineBuilder(device)
                                               .ShaderFile(ShaderPath("warp.comp.spv"))
                                               .Binding(0, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE)
                                               .Binding(1, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE)
                                               .Binding(2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER)
                                               .PushConstantBytes(sizeof(WarpParams))
                                               .Build());
  return stage;
}

Status WarpStage::Bind(std::vector<ViewportTarget>& targets) {
  const uint32_t n = static_cast<uint32_t>(targets.size());
  if (n != maps_.size())
    return InvalidArgument("warp: " + std::to_string(maps_.size()) + " projector maps for " +
                           std::to_string(n) + " viewports");
  CVBAR_ASSIGN_OR_RETURN(pool_, VulkanDescriptorPoolBuilder(device_)
                                    .MaxSets(n)
                                    .Capacity(VK_DESCRIPTOR_TYPE_STORAGE_IMAGE, 2 * n)
                                    .Capacity(VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, n)
                                    .Build());
  viewports_.clear();
  viewports_.resize(n);
  for (uint32_t v = 0; v < n; ++v) {
    PerViewport& pv = viewports_[v];
    const WarpMap& m = maps_[v];
    CVBAR_CHECK(targets[v].output != nullptr);
    // The source is what the previous stage produced (the DVR image).
    pv.src_width = static_cast<int>(targets[v].output->extent().width);
    pv.src_height = static_cast<int>(targets[v].output->extent().height);
    CVBAR_ASSIGN_OR_RETURN(pv.output, VulkanImageBuilder(device_)
                                          .Extent2D(m.width_px, m.height_px)
                                          .Format(VK_FORMAT_R8G8B8A8_UNORM)
                                          .Usage(VK_IMAGE_USAGE_STORAGE_BIT)
                                          .Build());
    CVBAR_RETURN_IF_ERROR(pv.output.TransitionNow(device_, VK_IMAGE_LAYOUT_GENERAL));
    const size_t bytes = m.point_in_canvas.size() * sizeof(float);
    CVBAR_ASSIGN_OR_RETURN(
        pv.map,
        VulkanBufferBuilder(device_).Size(bytes).Usage(VK_BUFFER_USAGE_STORAGE_BUFFER_BIT).Build());
    CVBAR_RETURN_IF_ERROR(pv.map.Upload(device_, m.point_in_canvas.data(), bytes));
    CVBAR_ASSIGN_OR_RETURN(pv.set, pool_.Allocate(pipeline_.set_layout()));
    pv.src_view = targets[v].output->view();
    DescriptorWriter(pv.set)
        .StorageImage(0, pv.src_view)
        .StorageImage(1, pv.output.view())
        .StorageBuffer(2, pv.map.handle(), bytes)
        .Commit(device_);
    targets[v].output = &pv.output;
  }
  targets_.clear();
  for (const ViewportTarget& t : targets) targets_.push_back(&t);

  // Timestamps, when the queue family has them.
  uint32_t count = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(device_.physical(), &count, nullptr);
  std::vector<VkQueueFamilyProperties> families(count);
  vkGetPhysicalDeviceQueueFamilyProperties(device_.physical(), &count, families.data());
  const bool has_stamps = device_.queue_family() < count &&
                          families[device_.queue_family()].timestampValidBits > 0 &&
                          device_.properties().limits.timestampPeriod > 0;
  queries_.Reset();
  timestamp_ns_ = 0;
  if (has_stamps) {
    VkQueryPoolCreateInfo q{};
    q.sType = VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO;
    q.queryType = VK_QUERY_TYPE_TIMESTAMP;
    q.queryCount = 2 * n;
    CVBAR_VK_RETURN_IF_ERROR(
        vkCreateQueryPool(device_.handle(), &q, nullptr, queries_.Receive(device_.handle())));
    timestamp_ns_ = device_.properties().limits.timestampPeriod;
  }
  stamps_.assign(2 * n, 0);
  return OkStatus();
}

Status WarpStage::Update(const StereoFrame& frame, const SceneState&) {
  CVBAR_CHECK(frame.viewports.size() == viewports_.size());
  const CanvasGeometry want = rect_.Geometry();
  for (size_t v = 0; v < frame.viewports.size(); ++v) {
    const CanvasGeometry& c = frame.viewports[v].canvas;
    const double err = std::max({(c.lower_left - want.lower_left).norm(),
                                 (c.lower_right - want.lower_right).norm(),
                                 (c.upper_left - want.upper_left).norm()});
    if (err > 1e-6)
      return InvalidArgument("warp: viewport " + std::to_string(v) +
                             " renders another canvas rectangle than the canvas file's");
  }
  return OkStatus();
}

Status WarpStage::BindPresent(std::vector<ViewportTarget>& targets) {
  CVBAR_CHECK(targets.size() == viewports_.size());
  for (size_t v = 0; v < targets.size(); ++v) {
    for (const PresentImage& img : targets[v].present) {
      if (img.width_px != maps_[v].width_px || img.height_px != maps_[v].height_px)
        return InvalidArgument("warp: output " + std::to_string(v) + " shows " +
                               std::to_string(img.width_px) + "x" + std::to_string(img.height_px) +
                               " pixels, its map is " + std::to_string(maps_[v].width_px) + "x" +
                               std::to_string(maps_[v].height_px));
    }
  }
  return present_.Bind(
      device_, pipeline_.set_layout(),
      {{VK_DESCRIPTOR_TYPE_STORAGE_IMAGE, 2}, {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1}}, targets,
      [this](VkDescriptorSet set, int v, VkImageView dst) {
        const PerViewport& pv = viewports_[v];
        DescriptorWriter(set)
            .StorageImage(0, pv.src_view)
            .StorageImage(1, dst)
            .StorageBuffer(2, pv.map.handle(), pv.map.size())
            .Commit(device_);
      });
}

void WarpStage::SetLateCorrection(int viewport, double scale, double offset_x, double offset_y) {
  CVBAR_CHECK(viewport >= 0 && size_t(viewport) < viewports_.size());
  PerViewport& pv = viewports_[viewport];
  pv.late[0] = float(scale);
  pv.late[1] = float(offset_x);
  pv.late[2] = float(offset_y);
}

void WarpStage::Record(VkCommandBuffer cmd, int viewport) const {
  const PerViewport& pv = viewports_[viewport];
  const WarpMap& m = maps_[viewport];
  const VkDescriptorSet set = present_.For(*targets_[viewport], viewport, pv.set);
  if (queries_ && viewport == 0)
    vkCmdResetQueryPool(cmd, queries_.get(), 0, 2 * static_cast<uint32_t>(viewports_.size()));
  // The previous frame's readback of this image is done (the frame's fence);
  // order this frame's writes after it all the same. (A present image was
  // made ready for writing by the renderer.)
  if (set == pv.set)
    pv.output.RecordBarrier(cmd, VK_IMAGE_LAYOUT_GENERAL, VK_IMAGE_LAYOUT_GENERAL,
                            VK_PIPELINE_STAGE_TRANSFER_BIT, 0, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT,
                            VK_ACCESS_SHADER_WRITE_BIT);
  // A timestamp at the compute stage is written once earlier compute work
  // (this viewport's DVR) is done, so the pair brackets the warp alone.
  if (queries_)
    vkCmdWriteTimestamp(cmd, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, queries_.get(), 2 * viewport);
  WarpParams p{};
  p.rect[0] = float(rect_.x0);
  p.rect[1] = float(rect_.y1);
  p.rect[2] = float(pv.src_width / (rect_.x1 - rect_.x0));
  p.rect[3] = float(pv.src_height / (rect_.y1 - rect_.y0));
  p.rect_size[0] = float(rect_.x1 - rect_.x0);
  p.rect_size[1] = float(rect_.y1 - rect_.y0);
  p.sizes[0] = pv.src_width;
  p.sizes[1] = pv.src_height;
  p.sizes[2] = m.width_px;
  p.sizes[3] = m.height_px;
  p.late[0] = pv.late[0];
  p.late[1] = pv.late[1];
  p.late[2] = pv.late[2];
  vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, pipeline_.handle());
  vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, pipeline_.layout(), 0, 1, &set, 0,
                          nullptr);
  vkCmdPushConstants(cmd, pipeline_.layout(), VK_SHADER_STAGE_COMPUTE_BIT, 0, sizeof(p), &p);
  vkCmdDispatch(cmd, (m.width_px + kGroup - 1) / kGroup, (m.height_px + kGroup - 1) / kGroup, 1);
  if (queries_)
    vkCmdWriteTimestamp(cmd, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT, queries_.get(),
                        2 * viewport + 1);
}

int64_t WarpStage::LastFrameNs() const {
  if (!queries_) return -1;
  const uint32_t n = static_cast<uint32_t>(stamps_.size());
  if (vkGetQueryPoolResults(device_.handle(), queries_.get(), 0, n, n * sizeof(uint64_t),
                            stamps_.data(), sizeof(uint64_t), VK_QUERY_RESULT_64_BIT) != VK_SUCCESS)
    return -1;
  double ns = 0;
  for (uint32_t v = 0; v + 1 < n; v += 2) ns += double(stamps_[v + 1] - stamps_[v]) * timestamp_ns_;
  return static_cast<int64_t>(ns);
}

}  // namespace cvbar
