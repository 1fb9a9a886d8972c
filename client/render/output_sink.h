// OutputSink: where rendered viewports go.
//
// The renderer hands each viewport's image to the sink right after the
// frame's fence, as a view into the persistently mapped readback buffer:
// the pixels are valid only during Consume(). Images are RGBA8, row 0 at the
// top, RGB premultiplied by coverage and composited over the background,
// alpha = accumulated opacity. PngSink writes files; the display sink
// (display_sink.h) is one too, but is handed no pixels: the renderer
// presents its swapchain images instead of reading them back.
//
//   Result<std::unique_ptr<PngSink>> sink = PngSink::Create("out");
//   // frame 3 -> out/frame_0003_left.png, out/frame_0003_right.png
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "client/view/viewport.h"
#include "server/base/status.h"

namespace cvbar {

struct RgbaImageView {
  int width = 0;
  int height = 0;
  size_t stride_bytes = 0;
  const uint8_t* pixels = nullptr;
  const uint8_t* row(int y) const { return pixels + size_t(y) * stride_bytes; }
};

class OutputSink {
 public:
  virtual ~OutputSink() = default;
  // One viewport of `frame`; `viewport` indexes frame.viewports.
  virtual Status Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) = 0;
  // After the last viewport of a frame.
  virtual Status EndFrame(const StereoFrame& frame) { return OkStatus(); }
  // True for a sink that keeps its frames (PNG files, a raw regular file)
  // rather than showing them live: a still picture is worth waiting for
  // there (cvbar-render waits for a brick store's complete view). Default false.
  virtual bool keeps_frames() const { return false; }
};

// Holds a copy of the last frame it was given (every viewport), to hand it
// on later: a still picture renders until its view is complete and then
// writes only that frame. A Consume() for a new frame index drops the old one.
class HeldFrameSink : public OutputSink {
 public:
  Status Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) override;
  bool empty() const { return images_.empty(); }
  // Gives the held frame to `next` as frame `index` (Consume per viewport,
  // then EndFrame); next's errors. kFailedPrecondition when nothing is held.
  Status Forward(OutputSink* next, uint64_t index) const;

 private:
  struct Image {
    int width = 0, height = 0;
    std::vector<uint8_t> pixels;  // tightly packed RGBA8
  };
  StereoFrame frame_;
  std::vector<Image> images_;  // per viewport index (width 0: not given)
};

// Discards everything (benchmarks).
class NullSink : public OutputSink {
 public:
  Status Consume(const StereoFrame&, int, const RgbaImageView&) override { return OkStatus(); }
};

// Writes DIR/frame_NNNN_<eye>.png (RGB, PNG compression level 1), each file
// atomically (temporary name, then rename). Viewports of projector p > 0 are
// named frame_NNNN_p<p>_<eye>.png.
class PngSink : public OutputSink {
 public:
  // Creates `dir` if needed. kPermissionDenied/kNotFound naming it otherwise.
  static Result<std::unique_ptr<PngSink>> Create(const std::string& dir);
  Status Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) override;
  bool keeps_frames() const override { return true; }
  // Path of the file a viewport of a frame goes to.
  std::string PathFor(const StereoFrame& frame, int viewport) const;

 private:
  explicit PngSink(std::string dir) : dir_(std::move(dir)) {}
  std::string dir_;
  std::vector<uint8_t> bgr_;      // reused conversion buffer
  std::vector<uint8_t> encoded_;  // reused PNG bytes
};

// Writes every viewport as one raw RGBA8 record to a file, pipe or FIFO
// (a projector display process reads it). Record layout, little-endian:
//   offset 0  char[4]  magic "CVBF"
//          4  uint32   header bytes (32)
//          8  uint64   frame index
//         16  uint32   viewport index (0 left, 1 right, ...)
//         20  uint32   width px
//         24  uint32   height px
//         28  uint32   stride bytes (= 4 * width)
//         32  height * stride bytes of RGBA8, row 0 at the top
// "-" is stdout. A FIFO blocks at Create() until a reader opens it.
class RawSink : public OutputSink {
 public:
  static constexpr uint32_t kHeaderBytes = 32;
  // Opens (creates or truncates) `path`. kNotFound/kPermissionDenied naming it.
  static Result<std::unique_ptr<RawSink>> Create(const std::string& path);
  ~RawSink() override;
  Status Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) override;
  // Flushes the frame's records (a reader sees whole frames).
  Status EndFrame(const StereoFrame& frame) override;
  // A regular file keeps its frames; stdout, a pipe or a FIFO feeds a live reader.
  bool keeps_frames() const override { return regular_file_; }

 private:
  RawSink(std::string path, std::FILE* file, bool regular_file)
      : path_(std::move(path)), file_(file), regular_file_(regular_file) {}
  std::string path_;
  std::FILE* file_;
  bool regular_file_ = false;
};

enum class SinkKind { kPng, kRaw, kShm, kNull, kDisplay };
// "png" | "raw" | "shm" | "null" | "display"; kInvalidArgument naming the text otherwise.
Result<SinkKind> ParseSinkKind(const std::string& text);
// png: `out` is a directory; raw: a file, pipe or FIFO ("-" = stdout); shm:
// a shared-memory name (shm_sink.h); null: unused. Not kDisplay: a display
// sink is opened with its windows' options (display_sink.h).
Result<std::unique_ptr<OutputSink>> CreateSink(SinkKind kind, const std::string& out);

// Coverage and the alpha-weighted centroid of an image (pixels whose alpha
// exceeds alpha_threshold count as covered; centroid in pixel coordinates,
// pixel centres at +0.5; NaN when nothing is covered).
struct ImageStats {
  double coverage = 0;  // fraction of covered pixels
  double centroid_x = 0, centroid_y = 0;
  double mean_luma = 0;  // over covered pixels, 0..255
};
ImageStats ComputeImageStats(const RgbaImageView& image, int alpha_threshold = 8);

}  // namespace cvbar
