// Synthetic marker images for the image-stage tests and benchmarks.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace cvbar::test {

// BGR of an OpenCV 8-bit HSV colour.
inline cv::Vec3b HsvToBgr(double h, double s, double v) {
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(h, s, v)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  return bgr.at<cv::Vec3b>(0, 0);
}

// A shaded, anti-aliased ball (supersampling^2 samples per pixel, Lambert
// light from the top left, ambient 0.35) centred at (cx, cy) with radius r
// pixels, blended over the image; pixel centres at integers.
inline void DrawBall(cv::Mat* img, double cx, double cy, double r, cv::Vec3b colour,
                     int supersampling = 8) {
  const int ss = supersampling;
  const double lx = -0.4, ly = -0.5, lz = std::sqrt(1.0 - lx * lx - ly * ly);
  for (int y = std::max(0, int(cy - r - 2)); y <= std::min(img->rows - 1, int(cy + r + 2)); ++y) {
    for (int x = std::max(0, int(cx - r - 2)); x <= std::min(img->cols - 1, int(cx + r + 2)); ++x) {
      double cover = 0.0, shade = 0.0;
      for (int j = 0; j < ss; ++j) {
        for (int i = 0; i < ss; ++i) {
          const double dx = (x - 0.5 + (i + 0.5) / ss - cx) / r;
          const double dy = (y - 0.5 + (j + 0.5) / ss - cy) / r;
          const double d2 = dx * dx + dy * dy;
          if (d2 > 1.0) continue;
          cover += 1.0;
          shade += 0.35 + 0.65 * std::max(0.0, dx * lx + dy * ly + std::sqrt(1.0 - d2) * lz);
        }
      }
      if (cover == 0.0) continue;
      shade /= cover;
      cover /= ss * ss;
      cv::Vec3b& p = img->at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c)
        p[c] = cv::saturate_cast<uint8_t>(cover * colour[c] * shade + (1.0 - cover) * p[c]);
    }
  }
}

}  // namespace cvbar::test
