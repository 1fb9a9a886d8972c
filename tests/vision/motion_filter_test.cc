#include "server/vision/motion_filter.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

namespace cvbar {
namespace {

constexpr int kW = 320, kH = 240;

// Smooth grey texture (70..190).
cv::Mat Texture(uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat small(kH / 12 + 2, kW / 12 + 2, CV_8UC1), grey, bgr;
  rng.fill(small, cv::RNG::UNIFORM, 70, 190);
  cv::resize(small, grey, cv::Size(kW, kH), 0, 0, cv::INTER_CUBIC);
  cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
  return bgr;
}

cv::Mat Noisy(const cv::Mat& img, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat noise(img.size(), CV_16SC3), wide, out;
  rng.fill(noise, cv::RNG::NORMAL, 0, 2.0);
  img.convertTo(wide, CV_16SC3);
  wide += noise;
  wide.convertTo(out, CV_8UC3);
  return out;
}

// A frame with a homogeneous (flat orange) disc of radius r at (x, y).
cv::Mat WithDisc(const cv::Mat& background, double x, double y, int r, uint64_t seed) {
  cv::Mat img = background.clone();
  cv::circle(img, cv::Point(int(std::lround(x * 16)), int(std::lround(y * 16))), r * 16,
             cv::Scalar(40, 120, 230), cv::FILLED, cv::LINE_AA, 4);
  return Noisy(img, seed);
}

// Fraction of the disc's pixels (inset by 1 px) that the mask calls moving.
double MovingFraction(const MotionFilter& m, double x, double y, int r) {
  const int s = m.options().subsample;
  int n = 0, moving = 0;
  for (int v = 0; v < m.subsampled_height(); ++v) {
    for (int u = 0; u < m.subsampled_width(); ++u) {
      if (std::hypot(u * s - x, v * s - y) > r - 1) continue;
      ++n;
      moving += m.moving_mask().at<uint8_t>(v, u) != 0;
    }
  }
  return n > 0 ? double(moving) / n : 0.0;
}

TEST(MotionFilter, StaticSceneHasNoMotion) {
  const cv::Mat bg = Texture(1);
  MotionFilter m(MotionFilterOptions{}, kW, kH);
  for (int i = 0; i < 20; ++i) {
    m.Process(WithDisc(bg, 100, 100, 15, 100 + i));  // a disc that never moves
    EXPECT_EQ(m.moving_pixel_count(), 0) << "frame " << i;
    EXPECT_TRUE(m.regions().empty());
  }
}

// Moves a disc right by `speed` px per frame for `frames` frames; returns its
// last position.
double MoveDisc(MotionFilter* m, const cv::Mat& bg, int frames, double speed, int r) {
  double x = 60;
  for (int i = 0; i < frames; ++i) {
    x = 60 + speed * i;
    m->Process(WithDisc(bg, x, 120.3, r, 200 + i));
  }
  return x;
}

TEST(MotionFilter, MovingDiscIsFilledByTheRunFill) {
  const cv::Mat bg = Texture(2);
  MotionFilter filled(MotionFilterOptions{}, kW, kH);
  const double x = MoveDisc(&filled, bg, 20, 2.0, 20);
  EXPECT_GT(MovingFraction(filled, x, 120.3, 20), 0.95);
  // The disc lies inside one region, padded.
  ASSERT_EQ(filled.regions().size(), 1u);
  const cv::Rect region = filled.regions()[0];
  const cv::Rect disc(int(x) - 20, 100, 41, 41);
  EXPECT_EQ(region & disc, disc);
  EXPECT_LT(region.width, 41 + 2 * 8 + 2 * 16);  // disc + padding + the trail it left

  // Without the run fill the homogeneous interior joins the background and
  // only the contours (leading and trailing bands) move.
  MotionFilterOptions o;
  o.max_run_px = 0;
  MotionFilter contours(o, kW, kH);
  MoveDisc(&contours, bg, 20, 2.0, 20);
  const double f = MovingFraction(contours, x, 120.3, 20);
  EXPECT_GT(f, 0.05);
  EXPECT_LT(f, 0.6);
}

// Grey frames of constant 100 with bright squares at (x, y), full resolution.
cv::Mat Squares(const std::vector<cv::Point>& at) {
  cv::Mat img(kH, kW, CV_8UC1, cv::Scalar(100));
  for (const cv::Point& p : at) img(cv::Rect(p.x, p.y, 2, 2)).setTo(220);
  return img;
}

TEST(MotionFilter, RunsBetweenMovingPixelsFillAndRunsToTheMarginDrop) {
  MotionFilterOptions o;
  o.subsample = 1;
  o.max_run_px = 40;
  MotionFilter m(o, kW, kH);
  m.Process(Squares({}));
  m.Process(Squares({{20, 10},
                     {50, 10},  // gap of 28 px: filled
                     {20, 30},  // nothing after it: the run reaches the edge
                     {20, 50},
                     {100, 50}}));  // gap of 78 > 40: dropped
  const cv::Mat& mask = m.moving_mask();
  EXPECT_EQ(cv::countNonZero(mask.row(10).colRange(20, 52)), 32);
  EXPECT_EQ(cv::countNonZero(mask.row(30)), 2);
  EXPECT_EQ(cv::countNonZero(mask.row(30).colRange(22, kW)), 0);
  EXPECT_EQ(cv::countNonZero(mask.row(50)), 4);
  EXPECT_EQ(cv::countNonZero(mask.row(50).colRange(22, 100)), 0);
  // Also the left margin: nothing before the first moving pixel.
  EXPECT_EQ(cv::countNonZero(mask.row(10).colRange(0, 20)), 0);
  // Regions: the filled row -> one, the other specks -> one each.
  EXPECT_EQ(m.regions().size(), 4u);
}

TEST(MotionFilter, StoppedObjectJoinsTheBackground) {
  const cv::Mat bg = Texture(3);
  MotionFilterOptions o;
  MotionFilter m(o, kW, kH);
  const double x = MoveDisc(&m, bg, 12, 3.0, 15);
  ASSERT_GT(m.moving_pixel_count(), 0);
  // It stops: still_y still frames renew the background, one more clears the mask.
  int frames_to_clear = -1;
  for (int i = 0; i < 10; ++i) {
    m.Process(WithDisc(bg, x, 120.3, 15, 400 + i));
    if (m.moving_pixel_count() == 0) {
      frames_to_clear = i + 1;
      break;
    }
  }
  // still_y + 1 frames, or a little more where noise broke a pixel's still run.
  EXPECT_GE(frames_to_clear, o.still_y + 1);
  EXPECT_LE(frames_to_clear, o.still_y + 3);
  EXPECT_TRUE(m.regions().empty());
  // The background now holds the disc (B, G, R = 40, 120, 230).
  EXPECT_NEAR(m.background(0).at<uint8_t>(60, int(x) / 2), 40, 8);
  EXPECT_NEAR(m.background(1).at<uint8_t>(60, int(x) / 2), 120, 8);
  EXPECT_NEAR(m.background(2).at<uint8_t>(60, int(x) / 2), 230, 8);
}

TEST(MotionFilter, PlanesMatchTheScalarDefinitionAtAllWidths) {
  cv::RNG rng(9);
  for (int s : {1, 2, 3}) {
    for (int w : {100, 101, 37}) {
      cv::Mat bgr(29, w, CV_8UC3), grey(29, w, CV_8UC1);
      rng.fill(bgr, cv::RNG::UNIFORM, 0, 256);
      rng.fill(grey, cv::RNG::UNIFORM, 0, 256);
      MotionFilterOptions o;
      o.subsample = s;
      MotionFilter colour(o, w, 29), mono(o, w, 29);
      o.colour = false;
      MotionFilter luma(o, w, 29);
      colour.Process(bgr);
      luma.Process(bgr);
      mono.Process(grey);
      ASSERT_EQ(colour.planes(), 3);
      ASSERT_EQ(luma.planes(), 1);
      ASSERT_EQ(mono.planes(), 1);
      ASSERT_EQ(colour.background().cols, w / s);
      ASSERT_EQ(colour.background().rows, 29 / s);
      int wrong = 0;
      for (int v = 0; v < 29 / s; ++v) {
        for (int u = 0; u < w / s; ++u) {
          const cv::Vec3b p = bgr.at<cv::Vec3b>(v * s, u * s);
          for (int c = 0; c < 3; ++c) wrong += colour.background(c).at<uint8_t>(v, u) != p[c];
          wrong += luma.background().at<uint8_t>(v, u) != (p[0] + 2 * p[1] + p[2] + 2) / 4;
          wrong += mono.background().at<uint8_t>(v, u) != grey.at<uint8_t>(v * s, u * s);
        }
      }
      EXPECT_EQ(wrong, 0) << "s=" << s << " w=" << w;
    }
  }
}

TEST(MotionFilter, ColourDifferenceSeesAnIsoluminantMarker) {
  // An orange disc with the luma of the mid-grey background: luma alone
  // misses most of its edge, the colour difference does not.
  const cv::Mat bg(kH, kW, CV_8UC3, cv::Scalar::all(127));
  MotionFilterOptions o;
  MotionFilter colour(o, kW, kH);
  o.colour = false;
  MotionFilter luma(o, kW, kH);
  double x = 0;
  for (int i = 0; i < 10; ++i) {
    x = 60 + 2.0 * i;
    const cv::Mat frame = WithDisc(bg, x, 120.3, 20, 500 + i);
    colour.Process(frame);
    luma.Process(frame);
  }
  EXPECT_GT(MovingFraction(colour, x, 120.3, 20), 0.95);
  EXPECT_LT(MovingFraction(luma, x, 120.3, 20), 0.2);
}

TEST(MotionFilter, SimdAndScalarTailsAgree) {
  // A width whose subsampled rows end in a scalar tail: the moving disc near
  // the right edge must be filled the same way as anywhere else.
  const int w = 2 * (16 * 9 + 7), h = 120;
  cv::Mat bg(h, w, CV_8UC3, cv::Scalar(90, 90, 90));
  MotionFilter m(MotionFilterOptions{}, w, h);
  for (int i = 0; i < 12; ++i) {
    cv::Mat img = bg.clone();
    cv::circle(img, cv::Point(w - 40 + i, 60), 14, cv::Scalar(40, 120, 230), cv::FILLED);
    m.Process(img);
  }
  int moving = 0, n = 0;
  for (int v = 0; v < m.subsampled_height(); ++v) {
    for (int u = 0; u < m.subsampled_width(); ++u) {
      if (std::hypot(2 * u - (w - 29), 2 * v - 60) > 12) continue;
      ++n;
      moving += m.moving_mask().at<uint8_t>(v, u) != 0;
    }
  }
  EXPECT_GT(double(moving) / n, 0.95);
}

TEST(MotionFilter, ResetRelearnsTheBackground) {
  const cv::Mat bg = Texture(4);
  MotionFilter m(MotionFilterOptions{}, kW, kH);
  m.Process(Noisy(bg, 1));
  m.Process(WithDisc(bg, 100, 100, 20, 2));
  EXPECT_GT(m.moving_pixel_count(), 0);
  m.Reset();
  m.Process(WithDisc(bg, 100, 100, 20, 3));
  EXPECT_EQ(m.moving_pixel_count(), 0);
}

TEST(MotionFilter, OptionsCheckNamesTheField) {
  EXPECT_TRUE(MotionFilterOptions{}.Check().ok());
  auto message = [](auto mutate) {
    MotionFilterOptions o;
    mutate(o);
    return o.Check().message();
  };
  EXPECT_EQ(message([](MotionFilterOptions& o) { o.still_y = 5; }),
            "motion.still_y: must be <= motion.history_x");
  EXPECT_NE(message([](MotionFilterOptions& o) { o.history_x = 9; }).find("motion.history_x"),
            std::string::npos);
  EXPECT_NE(message([](MotionFilterOptions& o) { o.delta1 = 0; }).find("motion.delta1"),
            std::string::npos);
  EXPECT_NE(message([](MotionFilterOptions& o) { o.delta2 = -1; }).find("motion.delta2"),
            std::string::npos);
  EXPECT_NE(message([](MotionFilterOptions& o) { o.subsample = 0; }).find("motion.subsample"),
            std::string::npos);
  EXPECT_NE(message([](MotionFilterOptions& o) { o.max_run_px = -1; }).find("motion.max_run_px"),
            std::string::npos);
  EXPECT_NE(
      message([](MotionFilterOptions& o) { o.region_pad_px = -1; }).find("motion.region_pad_px"),
      std::string::npos);
}

}  // namespace
}  // namespace cvbar
