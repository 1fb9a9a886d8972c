#include "client/render/output_sink.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "server/base/file_util.h"

namespace cvbar {

Result<std::unique_ptr<PngSink>> PngSink::Create(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir, ec)) {
    return Status(
        ec == std::errc::permission_denied ? StatusCode::kPermissionDenied : StatusCode::kNotFound,
        dir + ": cannot create output directory: " +
            (ec ? ec.message() : std::string("not a directory")));
  }
  return std::unique_ptr<PngSink>(new PngSink(dir));
}

std::string PngSink::PathFor(const StereoFrame& frame, int viewport) const {
  const Viewport& vp = frame.viewports[viewport];
  char name[96];
  if (vp.projector == 0) {
    std::snprintf(name, sizeof(name), "frame_%04llu_%s.png",
                  static_cast<unsigned long long>(frame.index), vp.name());
  } else {
    std::snprintf(name, sizeof(name), "frame_%04llu_p%d_%s.png",
                  static_cast<unsigned long long>(frame.index), vp.projector, vp.name());
  }
  return dir_ + "/" + name;
}

Status PngSink::Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) {
  bgr_.resize(size_t(image.width) * image.height * 3);
  for (int y = 0; y < image.height; ++y) {
    const uint8_t* src = image.row(y);
    uint8_t* dst = &bgr_[size_t(y) * image.width * 3];
    for (int x = 0; x < image.width; ++x) {
      dst[3 * x + 0] = src[4 * x + 2];
      dst[3 * x + 1] = src[4 * x + 1];
      dst[3 * x + 2] = src[4 * x + 0];
    }
  }
  const std::string path = PathFor(frame, viewport);
  try {
    cv::Mat mat(image.height, image.width, CV_8UC3, bgr_.data());
    if (!cv::imencode(".png", mat, encoded_, {cv::IMWRITE_PNG_COMPRESSION, 1})) {
      return Internal(path + ": PNG encoding failed");
    }
  } catch (const cv::Exception& e) {
    return Internal(path + ": PNG encoding failed: " + e.what());
  }
  return WriteFileAtomic(
      path, std::string_view(reinterpret_cast<const char*>(encoded_.data()), encoded_.size()));
}

ImageStats ComputeImageStats(const RgbaImageView& image, int alpha_threshold) {
  ImageStats s;
  double covered = 0, wsum = 0, wx = 0, wy = 0, luma = 0;
  for (int y = 0; y < image.height; ++y) {
    const uint8_t* p = image.row(y);
    for (int x = 0; x < image.width; ++x, p += 4) {
      const int a = p[3];
      if (a <= alpha_threshold) continue;
      covered += 1;
      wsum += a;
      wx += a * (x + 0.5);
      wy += a * (y + 0.5);
      luma += 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
    }
  }
  const double n = double(image.width) * image.height;
  s.coverage = n > 0 ? covered / n : 0;
  if (wsum > 0) {
    s.centroid_x = wx / wsum;
    s.centroid_y = wy / wsum;
    s.mean_luma = luma / covered;
  } else {
    s.centroid_x = s.centroid_y = std::numeric_limits<double>::quiet_NaN();
  }
  return s;
}

}  // namespace cvbar
