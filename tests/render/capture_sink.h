// An OutputSink that keeps a copy of every viewport's image of the last
// frame, for tests that compare rendered pixels.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#include "client/render/output_sink.h"

namespace cvbar {

class CaptureSink : public OutputSink {
 public:
  Status Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) override {
    images.resize(frame.viewports.size());
    sizes.resize(frame.viewports.size());
    std::vector<uint8_t>& dst = images[viewport];
    dst.resize(size_t(image.width) * image.height * 4);
    for (int y = 0; y < image.height; ++y)
      std::copy(image.row(y), image.row(y) + image.width * 4, &dst[size_t(y) * image.width * 4]);
    sizes[viewport] = {image.width, image.height};
    return OkStatus();
  }
  RgbaImageView View(int v) const {
    return RgbaImageView{sizes[v][0], sizes[v][1], size_t(sizes[v][0]) * 4, images[v].data()};
  }
  std::vector<std::vector<uint8_t>> images;  // RGBA8 rows, per viewport
  std::vector<std::array<int, 2>> sizes;     // width, height per viewport
};

}  // namespace cvbar
