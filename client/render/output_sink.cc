#include "client/render/output_sink.h"

#include <sys/stat.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "client/render/shm_sink.h"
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

Status HeldFrameSink::Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) {
  if (images_.empty() || frame.index != frame_.index) images_.clear();
  frame_ = frame;
  if (viewport < 0) return InvalidArgument("viewport " + std::to_string(viewport));
  if (size_t(viewport) >= images_.size()) images_.resize(size_t(viewport) + 1);
  Image& held = images_[size_t(viewport)];
  held.width = image.width;
  held.height = image.height;
  const size_t row = size_t(image.width) * 4;
  held.pixels.resize(row * size_t(image.height));
  for (int y = 0; y < image.height; ++y)
    std::memcpy(&held.pixels[row * size_t(y)], image.row(y), row);
  return OkStatus();
}

Status HeldFrameSink::Forward(OutputSink* next, uint64_t index) const {
  if (images_.empty()) return FailedPrecondition("no frame held");
  StereoFrame frame = frame_;
  frame.index = index;
  for (size_t v = 0; v < images_.size(); ++v) {
    const Image& held = images_[v];
    if (held.width == 0) continue;
    const RgbaImageView view{held.width, held.height, size_t(held.width) * 4, held.pixels.data()};
    CVBAR_RETURN_IF_ERROR(next->Consume(frame, int(v), view));
  }
  return next->EndFrame(frame);
}

namespace {
void PutU32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = uint8_t(v >> (8 * i));
}
}  // namespace

Result<std::unique_ptr<RawSink>> RawSink::Create(const std::string& path) {
  if (path.empty()) return InvalidArgument("--out: the raw sink needs a file, pipe or FIFO path");
  std::FILE* f = path == "-" ? stdout : std::fopen(path.c_str(), "wb");
  if (f == nullptr) {
    const int e = errno;
    return Status(e == EACCES ? StatusCode::kPermissionDenied : StatusCode::kNotFound,
                  path + ": cannot open for raw frames: " + std::strerror(e));
  }
  struct stat st {};
  const bool regular = fstat(fileno(f), &st) == 0 && S_ISREG(st.st_mode);
  return std::unique_ptr<RawSink>(new RawSink(path, f, regular));
}

RawSink::~RawSink() {
  if (file_ != nullptr && file_ != stdout) std::fclose(file_);
}

Status RawSink::Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) {
  uint8_t h[kHeaderBytes] = {'C', 'V', 'B', 'F'};
  PutU32(h + 4, kHeaderBytes);
  PutU32(h + 8, uint32_t(frame.index));
  PutU32(h + 12, uint32_t(frame.index >> 32));
  PutU32(h + 16, uint32_t(viewport));
  PutU32(h + 20, uint32_t(image.width));
  PutU32(h + 24, uint32_t(image.height));
  const size_t row = size_t(image.width) * 4;
  PutU32(h + 28, uint32_t(row));
  bool ok = std::fwrite(h, 1, sizeof(h), file_) == sizeof(h);
  for (int y = 0; ok && y < image.height; ++y) {
    ok = std::fwrite(image.row(y), 1, row, file_) == row;
  }
  if (!ok) return Unavailable(path_ + ": writing raw frame failed: " + std::strerror(errno));
  return OkStatus();
}

Status RawSink::EndFrame(const StereoFrame&) {
  if (std::fflush(file_) != 0) {
    return Unavailable(path_ + ": flushing raw frame failed: " + std::strerror(errno));
  }
  return OkStatus();
}

Result<SinkKind> ParseSinkKind(const std::string& text) {
  if (text == "png") return SinkKind::kPng;
  if (text == "raw") return SinkKind::kRaw;
  if (text == "null") return SinkKind::kNull;
  if (text == "shm") return SinkKind::kShm;
  if (text == "display") return SinkKind::kDisplay;
  return InvalidArgument("--sink: '" + text + "' is not png, raw, shm or null");
}

Result<std::unique_ptr<OutputSink>> CreateSink(SinkKind kind, const std::string& out) {
  switch (kind) {
    case SinkKind::kPng: {
      CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<PngSink> s, PngSink::Create(out));
      return std::unique_ptr<OutputSink>(std::move(s));
    }
    case SinkKind::kRaw: {
      CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<RawSink> s, RawSink::Create(out));
      return std::unique_ptr<OutputSink>(std::move(s));
    }
    case SinkKind::kShm: {
      CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<ShmSink> s, ShmSink::Create(out));
      return std::unique_ptr<OutputSink>(std::move(s));
    }
    case SinkKind::kDisplay:
      return Internal("CreateSink: a display sink is opened with DisplaySink::Open");
    case SinkKind::kNull:
      return std::unique_ptr<OutputSink>(std::make_unique<NullSink>());
  }
  return InvalidArgument("unknown sink");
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
