#include "server/vision/camera_front_end.h"

#include <algorithm>
#include <cmath>

#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

double MsSince(int64_t t0_ns, int64_t t1_ns) { return static_cast<double>(t1_ns - t0_ns) * 1e-6; }

}  // namespace

Status FrontEndOptions::Check() const {
  CVBAR_RETURN_IF_ERROR(motion.Check());
  CVBAR_RETURN_IF_ERROR(colour.Check());
  CVBAR_RETURN_IF_ERROR(blobs.Check());
  if (window_px < 1 || window_px > 4096)
    return InvalidArgument("front_end.window_px: must be in [1, 4096]");
  if (full_scan_every < 0 || full_scan_every > 1000000)
    return InvalidArgument("front_end.full_scan_every: must be in [0, 1000000]");
  return OkStatus();
}

CameraFrontEnd::CameraFrontEnd(const FrontEndOptions& options, std::vector<MarkerColour> markers,
                               int width, int height)
    : options_(options),
      width_(width),
      height_(height),
      motion_(options.motion, width, height),
      colour_(options.colour, std::move(markers)),
      blobs_(options.blobs),
      labels_(cv::Mat::zeros(height, width, CV_8UC1)) {
  CVBAR_CHECK(options_.Check().ok());
}

void CameraFrontEnd::SetMarkers(std::vector<MarkerColour> markers) {
  colour_.SetMarkers(std::move(markers));
}

void CameraFrontEnd::Reset() {
  motion_.Reset();
  colour_.ResetIllumination();
  frame_count_ = 0;
}

std::vector<Blob> CameraFrontEnd::Process(const cv::Mat& bgr,
                                          const std::vector<Eigen::Vector2d>& hint_px) {
  std::vector<Blob> blobs;
  Process(bgr, hint_px, &blobs);
  return blobs;
}

void CameraFrontEnd::Process(const cv::Mat& bgr, const std::vector<Eigen::Vector2d>& hint_px,
                             std::vector<Blob>* blobs) {
  blobs->clear();
  timings_ = FrontEndTimings{};
  if (!Accepts(bgr)) {
    if (!warned_bad_frame_) {
      CVBAR_LOG(kWarn, "vision",
                "front end: frame %dx%d type %d, expected %dx%d BGR; skipping such frames",
                bgr.cols, bgr.rows, bgr.type(), width_, height_);
      warned_bad_frame_ = true;
    }
    return;
  }
  const cv::Rect bounds(0, 0, width_, height_);
  const int64_t t0 = MonotonicNowNs();
  rois_.clear();
  if (options_.use_motion_filter) {
    motion_.Process(bgr);
    rois_ = motion_.regions();
  }
  const int64_t t1 = MonotonicNowNs();

  const int w = options_.window_px;
  for (const Eigen::Vector2d& h : hint_px) {
    if (!std::isfinite(h.x()) || !std::isfinite(h.y())) continue;
    if (h.x() < -w || h.y() < -w || h.x() > width_ + w || h.y() > height_ + w) continue;
    const int cx = static_cast<int>(std::lround(h.x())), cy = static_cast<int>(std::lround(h.y()));
    rois_.emplace_back(cx - w, cy - w, 2 * w + 1, 2 * w + 1);
  }
  ++frame_count_;
  const bool periodic =
      options_.full_scan_every > 0 && frame_count_ % options_.full_scan_every == 0;
  MergeTouchingRects(&rois_, bounds);
  if (rois_.empty() || periodic) rois_.assign(1, bounds);
  colour_.UpdateIllumination(bgr);
  colour_.Classify(bgr, rois_, &labels_);
  const int64_t t2 = MonotonicNowNs();

  blobs_.Find(labels_, bgr, rois_, colour_.markers(), blobs,
              options_.regrow_cut_blobs ? &cut_ : nullptr);
  const int64_t t3 = MonotonicNowNs();
  timings_.motion_ms = options_.use_motion_filter ? MsSince(t0, t1) : 0.0;
  timings_.colour_ms = MsSince(t1, t2);
  timings_.blob_ms = MsSince(t2, t3);
  if (!options_.regrow_cut_blobs || cut_.empty()) return;

  // Some blob touches an inner ROI edge: grow the ROI around it by its own
  // size, merge and look again (once).
  for (const cv::Rect& b : cut_) {
    const int grow = std::max(b.width, b.height) + 2;
    rois_.emplace_back(b.x - grow, b.y - grow, b.width + 2 * grow, b.height + 2 * grow);
  }
  MergeTouchingRects(&rois_, bounds);
  colour_.Classify(bgr, rois_, &labels_);
  const int64_t t4 = MonotonicNowNs();
  blobs_.Find(labels_, bgr, rois_, colour_.markers(), blobs);
  const int64_t t5 = MonotonicNowNs();
  timings_.colour_ms += MsSince(t3, t4);
  timings_.blob_ms += MsSince(t4, t5);
}

Result<MarkerColour> CameraFrontEnd::Teach(const cv::Mat& bgr, cv::Rect rect,
                                           const std::string& name) {
  const IlluminationGains gains =
      options_.colour.grey_world
          ? ColourFilter::EstimateGains(bgr, options_.colour.grey_world_step_px,
                                        options_.colour.max_gain)
          : IlluminationGains{};
  CVBAR_ASSIGN_OR_RETURN(MarkerColour fitted, FitMarkerColour(bgr, rect, name, gains));
  std::vector<MarkerColour> markers = colour_.markers();
  auto it = std::find_if(markers.begin(), markers.end(),
                         [&](const MarkerColour& m) { return m.name == name; });
  if (it != markers.end()) {
    *it = fitted;
  } else {
    if (markers.size() >= 254) return ResourceExhausted("Teach: at most 254 markers");
    markers.push_back(fitted);
  }
  colour_.SetMarkers(std::move(markers));
  return fitted;
}

}  // namespace cvbar
