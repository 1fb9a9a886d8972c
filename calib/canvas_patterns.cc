// The projector patterns of the canvas calibration: Gray code and
// phase-shift images, their names, capture file names, and writing them.
#include "calib/canvas_patterns.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

namespace cvbar {
namespace {

std::string TwoDigits(int b) {
  char s[16];
  std::snprintf(s, sizeof s, "%02d", b);
  return s;
}

}  // namespace

int PatternSet::Bits(int extent) const {
  const int stripes = (extent + quantum_px() - 1) / quantum_px();
  int bits = 1;
  while ((1 << bits) < stripes) ++bits;
  return bits;
}

std::vector<std::string> PatternSet::Names() const {
  std::vector<std::string> n = {"white", "black"};
  for (const char* axis : {"col", "row"}) {
    const int bits = Bits(std::string(axis) == "col" ? width : height);
    for (int b = 0; b < bits; ++b) {
      n.push_back(std::string("gray_") + axis + "_" + TwoDigits(b));
      n.push_back(std::string("gray_") + axis + "_" + TwoDigits(b) + "_inv");
    }
    for (int k = 0; k < phase_steps; ++k)
      n.push_back(std::string("phase_") + axis + "_" + std::to_string(k));
  }
  return n;
}

std::vector<cv::Mat> PatternSet::Images() const {
  std::vector<cv::Mat> out;
  out.emplace_back(height, width, CV_8UC1, cv::Scalar(255));
  out.emplace_back(height, width, CV_8UC1, cv::Scalar(0));
  const int q = quantum_px();
  for (int axis = 0; axis < 2; ++axis) {
    const int extent = axis == 0 ? width : height;
    const int bits = Bits(extent);
    // One row (or column) of values along the axis, then broadcast.
    auto broadcast = [&](const std::vector<uchar>& line) {
      cv::Mat img(height, width, CV_8UC1);
      for (int y = 0; y < height; ++y)
        for (int x = 0; x < width; ++x) img.at<uchar>(y, x) = line[axis == 0 ? x : y];
      return img;
    };
    for (int b = 0; b < bits; ++b) {
      std::vector<uchar> on(extent), off(extent);
      for (int c = 0; c < extent; ++c) {
        const int i = c / q, gray = i ^ (i >> 1);
        const bool bit = (gray >> (bits - 1 - b)) & 1;
        on[c] = bit ? 255 : 0;
        off[c] = bit ? 0 : 255;
      }
      out.push_back(broadcast(on));
      out.push_back(broadcast(off));
    }
    for (int k = 0; k < phase_steps; ++k) {
      std::vector<uchar> line(extent);
      for (int c = 0; c < extent; ++c) {
        const double a = 2 * M_PI * c / period_px - 2 * M_PI * k / phase_steps;
        line[c] = cv::saturate_cast<uchar>(255.0 * (0.5 + 0.5 * std::cos(a)));
      }
      out.push_back(broadcast(line));
    }
  }
  return out;
}

Status PatternSet::Check() const {
  if (width < 16 || width > 16384 || height < 16 || height > 16384)
    return InvalidArgument("projector size: must be in [16, 16384] x [16, 16384]");
  if (period_px < 8 || period_px % 4 != 0 || period_px > 256)
    return InvalidArgument("period_px: must be a multiple of 4 in [8, 256]");
  if (phase_steps < 3 || phase_steps > 16)
    return InvalidArgument("phase_steps: must be in [3, 16]");
  return OkStatus();
}

std::string CaptureName(int projector, const std::string& pattern) {
  return "p" + std::to_string(projector) + "_" + pattern + ".png";
}

Status WritePatterns(const PatternSet& set, const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Unavailable(dir + ": cannot create the folder: " + ec.message());
  const std::vector<std::string> names = set.Names();
  const std::vector<cv::Mat> images = set.Images();
  for (size_t k = 0; k < names.size(); ++k) {
    const std::string p = (std::filesystem::path(dir) / (names[k] + ".png")).string();
    if (!cv::imwrite(p, images[k])) return Unavailable(p + ": cannot write the pattern");
  }
  return OkStatus();
}

}  // namespace cvbar
