// Decoding the canvas calibration's captures: per camera pixel, the
// projector pixel from the Gray code and the phase; loading the captures.
#include "calib/canvas_decode.h"

#include <cmath>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>

#include "calib/opencv_error.h"

namespace cvbar {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Gray-code stripe index -> binary.
int FromGray(int g) {
  for (int shift = 1; shift < 32; shift <<= 1) g ^= g >> shift;
  return g;
}

}  // namespace

DecodedProjector DecodePatterns(const std::vector<cv::Mat>& captures, const PatternSet& set,
                                const DecodeOptions& options) {
  CVBAR_CHECK(captures.size() == set.Names().size());
  const cv::Size size = captures[0].size();
  for (const cv::Mat& m : captures) CVBAR_CHECK(m.type() == CV_8UC1 && m.size() == size);
  DecodedProjector d;
  d.uv = cv::Mat(size, CV_32FC2, cv::Scalar(kNaN, kNaN));
  d.valid = cv::Mat::zeros(size, CV_8U);
  const int bits[2] = {set.Bits(set.width), set.Bits(set.height)};
  const int extent[2] = {set.width, set.height};
  const int q = set.quantum_px(), period = set.period_px, steps = set.phase_steps;
  std::vector<double> cs(steps), sn(steps);
  for (int k = 0; k < steps; ++k) {
    cs[k] = std::cos(2 * M_PI * k / steps);
    sn[k] = std::sin(2 * M_PI * k / steps);
  }
  // Index of the first capture of each axis' block.
  const int first[2] = {2, 2 + 2 * bits[0] + steps};
  cv::parallel_for_(cv::Range(0, size.height), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y) {
      for (int x = 0; x < size.width; ++x) {
        const double white = captures[0].at<uchar>(y, x), black = captures[1].at<uchar>(y, x);
        const double contrast = white - black;
        if (contrast < options.min_contrast) continue;
        float pos[2];
        bool ok = true;
        for (int axis = 0; axis < 2 && ok; ++axis) {
          int gray = 0;
          const int base = first[axis];
          for (int b = 0; b < bits[axis]; ++b) {
            const int on = captures[base + 2 * b].at<uchar>(y, x);
            const int off = captures[base + 2 * b + 1].at<uchar>(y, x);
            gray = (gray << 1) | (on > off ? 1 : 0);
          }
          const double coarse = FromGray(gray) * q + q / 2.0 - 0.5;
          double S = 0, C = 0;
          const int pb = base + 2 * bits[axis];
          for (int k = 0; k < steps; ++k) {
            const double v = captures[pb + k].at<uchar>(y, x);
            S += v * sn[k];
            C += v * cs[k];
          }
          const double modulation = 2.0 / steps * std::sqrt(S * S + C * C);
          if (modulation < options.min_modulation * contrast) {
            ok = false;
            break;
          }
          double p = std::atan2(S, C) / (2 * M_PI) * period;
          if (p < 0) p += period;
          const double u = p + period * std::round((coarse - p) / period);
          if (u < -0.5 || u > extent[axis] - 0.5) ok = false;
          pos[axis] = static_cast<float>(u);
        }
        if (!ok) continue;
        d.uv.at<cv::Vec2f>(y, x) = cv::Vec2f(pos[0], pos[1]);
        d.valid.at<uchar>(y, x) = 1;
      }
    }
  });
  return d;
}

Result<std::vector<cv::Mat>> LoadCaptures(const std::string& dir, int projector,
                                          const PatternSet& set, cv::Size camera_size) {
  std::vector<cv::Mat> out;
  for (const std::string& name : set.Names()) {
    const std::string path = (std::filesystem::path(dir) / CaptureName(projector, name)).string();
    if (!std::filesystem::exists(path))
      return NotFound(path + ": missing capture of pattern " + name);
    cv::Mat img;
    try {
      img = cv::imread(path, cv::IMREAD_GRAYSCALE);
    } catch (const cv::Exception& e) {
      return InvalidArgument(path + ": cannot read the image: " + OpenCvErrorLine(e));
    }
    if (img.empty()) return InvalidArgument(path + ": cannot read the image");
    if (img.size() != camera_size)
      return InvalidArgument(path + ": image is " + std::to_string(img.cols) + "x" +
                             std::to_string(img.rows) + ", the camera is " +
                             std::to_string(camera_size.width) + "x" +
                             std::to_string(camera_size.height));
    out.push_back(img);
  }
  return out;
}

}  // namespace cvbar
