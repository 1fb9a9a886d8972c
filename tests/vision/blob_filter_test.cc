#include "server/vision/blob_filter.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <random>

#include "server/vision/colour_filter.h"
#include "server/vision/motion_filter.h"

namespace cvbar {
namespace {

cv::Vec3b HsvToBgr(double h, double s, double v) {
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(h, s, v)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  return bgr.at<cv::Vec3b>(0, 0);
}

// An anti-aliased ball (16x16 supersampling) centred at (cx, cy), pixel
// centres at integers; shaded: Lambert light from the top left, ambient 0.35.
void DrawBall(cv::Mat* img, double cx, double cy, double r, cv::Vec3b colour, bool shaded) {
  constexpr int kSs = 16;
  const double lx = -0.4, ly = -0.5, lz = std::sqrt(1.0 - lx * lx - ly * ly);
  for (int y = int(cy - r - 2); y <= int(cy + r + 2); ++y) {
    for (int x = int(cx - r - 2); x <= int(cx + r + 2); ++x) {
      double cover = 0.0, shade = 0.0;
      for (int j = 0; j < kSs; ++j) {
        for (int i = 0; i < kSs; ++i) {
          const double dx = (x - 0.5 + (i + 0.5) / kSs - cx) / r;
          const double dy = (y - 0.5 + (j + 0.5) / kSs - cy) / r;
          const double d2 = dx * dx + dy * dy;
          if (d2 > 1.0) continue;
          cover += 1.0;
          shade += shaded ? 0.35 + 0.65 * std::max(0.0, dx * lx + dy * ly + std::sqrt(1 - d2) * lz)
                          : 1.0;
        }
      }
      if (cover == 0.0) continue;
      shade /= cover;
      cover /= kSs * kSs;
      cv::Vec3b& p = img->at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c)
        p[c] = cv::saturate_cast<uint8_t>(cover * colour[c] * shade + (1.0 - cover) * p[c]);
    }
  }
}

// Smooth grey texture, 90..170.
cv::Mat Texture(int w, int h, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat small(h / 16 + 2, w / 16 + 2, CV_8UC1), grey, bgr;
  rng.fill(small, cv::RNG::UNIFORM, 90, 170);
  cv::resize(small, grey, cv::Size(w, h), 0, 0, cv::INTER_CUBIC);
  cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
  return bgr;
}

void AddNoise(cv::Mat* img, double sigma, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat noise(img->size(), CV_16SC3), wide;
  rng.fill(noise, cv::RNG::NORMAL, 0, sigma);
  img->convertTo(wide, CV_16SC3);
  wide += noise;
  wide.convertTo(*img, CV_8UC3);
}

struct Errors {
  double mean = 0.0, max = 0.0;
  int missed = 0;
};

// Centroid errors over random sub-pixel positions and radii 8..15 px.
// Classifies `roi` of img, finds the blobs and adds the centroid error of
// the single expected blob at (cx, cy) to e (a miss when there is not exactly
// one).
void AddCentroidError(const cv::Mat& img, const std::vector<MarkerColour>& markers,
                      const cv::Rect& roi, BlobFilter& filter, double cx, double cy, int trials,
                      Errors* e) {
  ColourFilter colour(ColourFilterOptions{}, markers);
  const std::vector<cv::Rect> rois = {roi};
  cv::Mat labels = cv::Mat::zeros(img.size(), CV_8UC1);
  colour.Classify(img, rois, &labels);
  std::vector<Blob> blobs;
  filter.Find(labels, img, rois, markers, &blobs);
  if (blobs.size() != 1) {
    ++e->missed;
    return;
  }
  const double err = std::hypot(blobs[0].centroid.x() - cx, blobs[0].centroid.y() - cy);
  e->mean += err / trials;
  e->max = std::max(e->max, err);
}

Errors CentroidErrors(bool subpixel, bool realistic, int trials) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const std::vector<MarkerColour> markers = {*NamedMarkerColour("green")};
  BlobFilterOptions options;
  options.subpixel = subpixel;
  BlobFilter filter(options);
  Errors e;
  for (int t = 0; t < trials; ++t) {
    const double r = 8.0 + 7.0 * u(rng), cx = 50.0 + u(rng), cy = 50.0 + u(rng);
    cv::Mat img =
        realistic ? Texture(100, 100, t) : cv::Mat(100, 100, CV_8UC3, cv::Scalar::all(120));
    DrawBall(&img, cx, cy, r, HsvToBgr(60, 200, 220), realistic);
    if (realistic) {
      cv::GaussianBlur(img, img, cv::Size(5, 5), 0.8);
      AddNoise(&img, 2.0, t);
    }
    AddCentroidError(img, markers, cv::Rect(0, 0, 100, 100), filter, cx, cy, trials, &e);
  }
  return e;
}

TEST(BlobFilter, AntiAliasedDiscCentroidIsSubPixel) {
  const Errors refined = CentroidErrors(true, false, 60);
  EXPECT_EQ(refined.missed, 0);
  EXPECT_LT(refined.max, 0.05);
  EXPECT_LT(refined.mean, 0.01);
  // The plain area centroid of the labels cannot do this (the test can fail).
  const Errors area = CentroidErrors(false, false, 60);
  EXPECT_GT(area.max, 0.05);
  std::printf("flat disc centroid error: refined mean %.4f max %.4f, area mean %.4f max %.4f px\n",
              refined.mean, refined.max, area.mean, area.max);
}

TEST(BlobFilter, ShadedBlurredNoisyBallCentroid) {
  const Errors refined = CentroidErrors(true, true, 60);
  EXPECT_EQ(refined.missed, 0);
  EXPECT_LT(refined.mean, 0.06);
  EXPECT_LT(refined.max, 0.2);
  // The dark limb drops out of the labels and drags the area centroid.
  const Errors area = CentroidErrors(false, true, 60);
  EXPECT_GT(area.mean, 0.1);
  std::printf(
      "shaded ball centroid error: refined mean %.4f max %.4f, area mean %.4f max %.4f px\n",
      refined.mean, refined.max, area.mean, area.max);
}

// Backgrounds with structure right at the ball's edge, as on a head: the
// ball over the boundary of two surfaces (a head's silhouette), next to a
// boundary 0.3-2 px outside its edge (a hairline, a door frame), and partly
// covered by a thin dark rod (a bar or stick the ball is mounted on).
enum class Clutter { kBehind, kBeside, kRod };

// Area coverage of the axis-aligned rectangle [x0, x1] x [y0, y1] over pixel (x, y).
double BoxCoverage(int x, int y, double x0, double y0, double x1, double y1) {
  const double cx = std::max(0.0, std::min(x + 0.5, x1) - std::max(x - 0.5, x0));
  const double cy = std::max(0.0, std::min(y + 0.5, y1) - std::max(y - 0.5, y0));
  return cx * cy;
}

Errors ClutterErrors(Clutter clutter, bool subpixel, int trials) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const std::vector<MarkerColour> markers = {*NamedMarkerColour("green")};
  BlobFilterOptions options;
  options.subpixel = subpixel;
  BlobFilter filter(options);
  const cv::Vec3b wall(150, 150, 150), skin(125, 155, 210), rod(55, 55, 58);
  Errors e;
  for (int t = 0; t < trials; ++t) {
    // Radius as the rig's markers at 1-2 m: 5.5-8 px.
    const double r = 5.5 + 2.5 * u(rng), cx = 40.0 + u(rng), cy = 40.0 + u(rng);
    // The boundary's x: behind the ball, or 0.3-2 px beyond its right edge.
    const double edge =
        clutter == Clutter::kBehind ? cx + r * (1.6 * u(rng) - 0.8) : cx + r + 0.3 + 1.7 * u(rng);
    cv::Mat img(80, 80, CV_8UC3);
    for (int y = 0; y < 80; ++y)
      for (int x = 0; x < 80; ++x) {
        const double a = clutter == Clutter::kRod ? 0.0 : BoxCoverage(x, y, edge, -1, 100, 100);
        for (int c = 0; c < 3; ++c)
          img.at<cv::Vec3b>(y, x)[c] = cv::saturate_cast<uint8_t>((1 - a) * wall[c] + a * skin[c]);
      }
    DrawBall(&img, cx, cy, r, HsvToBgr(60, 200, 220), true);
    if (clutter == Clutter::kRod) {
      // 2.5 px thick, from the left over the outer 20 % of the ball.
      const double y0 = cy + 3.0 * u(rng) - 2.75, x1 = cx - 0.8 * r;
      for (int y = 0; y < 80; ++y)
        for (int x = 0; x < 80; ++x) {
          const double a = BoxCoverage(x, y, -1, y0, x1, y0 + 2.5);
          cv::Vec3b& p = img.at<cv::Vec3b>(y, x);
          for (int c = 0; c < 3; ++c)
            p[c] = cv::saturate_cast<uint8_t>((1 - a) * p[c] + a * rod[c]);
        }
    }
    cv::GaussianBlur(img, img, cv::Size(5, 5), 0.7);
    AddNoise(&img, 2.0, 1000 + t);
    AddCentroidError(img, markers, cv::Rect(0, 0, 80, 80), filter, cx, cy, trials, &e);
  }
  return e;
}

TEST(BlobFilter, BallOverASilhouetteCentroid) {
  const Errors refined = ClutterErrors(Clutter::kBehind, true, 60);
  const Errors area = ClutterErrors(Clutter::kBehind, false, 60);
  std::printf(
      "ball over a two-tone boundary: refined mean %.4f max %.4f, area mean %.4f max %.4f px\n",
      refined.mean, refined.max, area.mean, area.max);
  EXPECT_EQ(refined.missed, 0);
  EXPECT_LT(refined.mean, 0.05);
  EXPECT_LT(refined.max, 0.1);
}

TEST(BlobFilter, BallNextToABackgroundEdgeCentroid) {
  const Errors refined = ClutterErrors(Clutter::kBeside, true, 60);
  const Errors area = ClutterErrors(Clutter::kBeside, false, 60);
  std::printf(
      "ball 0.3-2 px from a background edge: refined mean %.4f max %.4f, area mean %.4f "
      "max %.4f px\n",
      refined.mean, refined.max, area.mean, area.max);
  EXPECT_EQ(refined.missed, 0);
  EXPECT_LT(refined.mean, 0.05);
  EXPECT_LT(refined.max, 0.1);
}

TEST(BlobFilter, BallPartlyCoveredByARodCentroid) {
  const Errors refined = ClutterErrors(Clutter::kRod, true, 60);
  const Errors area = ClutterErrors(Clutter::kRod, false, 60);
  std::printf(
      "ball partly covered by a rod: refined mean %.4f max %.4f, area mean %.4f max %.4f px\n",
      refined.mean, refined.max, area.mean, area.max);
  EXPECT_EQ(refined.missed, 0);
  EXPECT_LT(refined.mean, 0.05);
  EXPECT_LT(refined.max, 0.1);
  EXPECT_GT(area.mean, 0.1);  // the covered edge drags the area centroid
}

void Disc(cv::Mat* labels, cv::Point c, int r, int label) {
  cv::circle(*labels, c, r, cv::Scalar(label), cv::FILLED, cv::LINE_8);
}

TEST(BlobFilter, GatesRemoveSpecksAndElongatedShapes) {
  cv::Mat labels = cv::Mat::zeros(200, 300, CV_8UC1);
  Disc(&labels, {50, 50}, 10, 1);                                          // kept
  labels(cv::Rect(100, 20, 2, 2)).setTo(1);                                // speck
  labels(cv::Rect(120, 100, 60, 3)).setTo(1);                              // line
  cv::ellipse(labels, {250, 50}, {30, 5}, 30, 0, 360, cv::Scalar(1), -1);  // elongated
  Disc(&labels, {60, 150}, 40, 1);                                         // too big
  BlobFilterOptions o;
  o.max_area = 3000;
  BlobFilter f(o);
  std::vector<Blob> blobs;
  f.Find(labels, cv::Mat(), {cv::Rect(0, 0, 300, 200)}, {*NamedMarkerColour("red")}, &blobs);
  ASSERT_EQ(blobs.size(), 1u);
  EXPECT_EQ(blobs[0].marker, 0);
  EXPECT_NEAR(blobs[0].centroid.x(), 50.0, 1e-9);
  EXPECT_NEAR(blobs[0].centroid.y(), 50.0, 1e-9);
  EXPECT_GT(blobs[0].roundness, 0.95);
  EXPECT_NEAR(blobs[0].area, CV_PI * 100, 0.1 * CV_PI * 100);
  EXPECT_EQ(blobs[0].bbox, cv::Rect(40, 40, 21, 21));

  // With the gates open everything is reported; the ellipse's roundness is
  // its squared axis ratio.
  o.min_area = 1;
  o.max_area = 1e6;
  o.min_roundness = 0;
  o.max_blobs_per_marker = 10;
  BlobFilter open(o);
  open.Find(labels, cv::Mat(), {cv::Rect(0, 0, 300, 200)}, {*NamedMarkerColour("red")}, &blobs);
  ASSERT_EQ(blobs.size(), 5u);
  for (const Blob& b : blobs) {
    if (std::abs(b.centroid.x() - 250) < 2) {
      EXPECT_NEAR(b.roundness, 1.0 / 36.0, 0.01);
    }
  }
}

TEST(BlobFilter, TouchingRoisDoNotDoubleCountABlob) {
  cv::Mat labels = cv::Mat::zeros(120, 160, CV_8UC1);
  Disc(&labels, {80, 60}, 12, 1);
  const std::vector<MarkerColour> markers = {*NamedMarkerColour("red")};
  // Two windows meeting at x = 80, through the blob.
  std::vector<cv::Rect> rois = {cv::Rect(40, 30, 40, 60), cv::Rect(80, 30, 40, 60)};
  BlobFilterOptions o;
  o.min_roundness = 0.0;
  BlobFilter f(o);
  std::vector<Blob> blobs;
  f.Find(labels, cv::Mat(), rois, markers, &blobs);
  EXPECT_EQ(blobs.size(), 2u);  // the invariant broken on purpose: two halves
  MergeTouchingRects(&rois, cv::Rect(0, 0, 160, 120));
  ASSERT_EQ(rois.size(), 1u);
  f.Find(labels, cv::Mat(), rois, markers, &blobs);
  ASSERT_EQ(blobs.size(), 1u);
  EXPECT_NEAR(blobs[0].centroid.x(), 80.0, 1e-9);
  EXPECT_NEAR(blobs[0].centroid.y(), 60.0, 1e-9);
  // Overlapping and diagonally touching rectangles merge too; separated ones stay.
  std::vector<cv::Rect> r = {cv::Rect(0, 0, 10, 10), cv::Rect(10, 10, 5, 5), cv::Rect(5, 5, 2, 2),
                             cv::Rect(30, 0, 5, 5), cv::Rect(150, 110, 50, 50)};
  MergeTouchingRects(&r, cv::Rect(0, 0, 160, 120));
  ASSERT_EQ(r.size(), 3u);
  std::sort(r.begin(), r.end(), [](const cv::Rect& a, const cv::Rect& b) { return a.x < b.x; });
  EXPECT_EQ(r[0], cv::Rect(0, 0, 15, 15));
  EXPECT_EQ(r[1], cv::Rect(30, 0, 5, 5));
  EXPECT_EQ(r[2], cv::Rect(150, 110, 10, 10));  // clipped
}

TEST(BlobFilter, ReportsBlobsCutByAnRoi) {
  cv::Mat labels = cv::Mat::zeros(120, 160, CV_8UC1);
  Disc(&labels, {80, 60}, 12, 1);
  Disc(&labels, {10, 10}, 6, 1);  // touches only the image border side of its roi
  BlobFilter f(BlobFilterOptions{});
  std::vector<Blob> blobs;
  std::vector<cv::Rect> cut;
  f.Find(labels, cv::Mat(), {cv::Rect(0, 0, 30, 30), cv::Rect(50, 30, 35, 60)},
         {*NamedMarkerColour("red")}, &blobs, &cut);
  ASSERT_EQ(cut.size(), 1u);
  EXPECT_EQ(cut[0].br().x, 85);
}

TEST(BlobFilter, KeepsTheLargestBlobsPerMarker) {
  cv::Mat labels = cv::Mat::zeros(200, 400, CV_8UC1);
  for (int i = 0; i < 6; ++i) Disc(&labels, {30 + 60 * i, 50}, 5 + i, 1);
  Disc(&labels, {100, 150}, 8, 2);
  Disc(&labels, {200, 150}, 9, 2);
  labels(cv::Rect(300, 150, 10, 10)).setTo(3);  // a label without a marker: ignored
  BlobFilter f(BlobFilterOptions{});
  std::vector<Blob> blobs;
  f.Find(labels, cv::Mat(), {cv::Rect(0, 0, 400, 200)},
         {*NamedMarkerColour("red"), *NamedMarkerColour("blue")}, &blobs);
  ASSERT_EQ(blobs.size(), 6u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(blobs[i].marker, 0);
    EXPECT_NEAR(blobs[i].centroid.x(), 30 + 60 * (5 - i), 1e-9);  // largest first
  }
  EXPECT_EQ(blobs[4].marker, 1);
  EXPECT_NEAR(blobs[4].centroid.x(), 200, 1e-9);
  EXPECT_EQ(blobs[5].marker, 1);
}

TEST(BlobFilter, Connectivity) {
  cv::Mat labels = cv::Mat::zeros(60, 60, CV_8UC1);
  labels(cv::Rect(10, 10, 6, 6)).setTo(1);
  labels(cv::Rect(16, 16, 6, 6)).setTo(1);  // touches the first at a corner
  labels(cv::Rect(30, 30, 6, 6)).setTo(1);
  labels(cv::Rect(36, 30, 6, 6)).setTo(2);  // other marker, edge-adjacent: separate
  BlobFilterOptions o;
  o.min_roundness = 0.0;
  o.min_area = 1.0;
  const std::vector<MarkerColour> markers = {*NamedMarkerColour("red"), *NamedMarkerColour("blue")};
  std::vector<Blob> blobs;
  BlobFilter eight(o);
  eight.Find(labels, cv::Mat(), {cv::Rect(0, 0, 60, 60)}, markers, &blobs);
  EXPECT_EQ(blobs.size(), 3u);
  o.eight_connected = false;
  BlobFilter four(o);
  four.Find(labels, cv::Mat(), {cv::Rect(0, 0, 60, 60)}, markers, &blobs);
  EXPECT_EQ(blobs.size(), 4u);
}

TEST(BlobFilter, FillRowsClosesHighlights) {
  cv::Mat labels = cv::Mat::zeros(100, 100, CV_8UC1);
  Disc(&labels, {50, 50}, 15, 1);
  Disc(&labels, {44, 44}, 5, 0);  // an unlabelled highlight off-centre
  const std::vector<MarkerColour> markers = {*NamedMarkerColour("red")};
  std::vector<Blob> blobs;
  BlobFilter filled(BlobFilterOptions{});
  filled.Find(labels, cv::Mat(), {cv::Rect(0, 0, 100, 100)}, markers, &blobs);
  ASSERT_EQ(blobs.size(), 1u);
  EXPECT_NEAR(blobs[0].centroid.x(), 50.0, 1e-9);
  EXPECT_NEAR(blobs[0].centroid.y(), 50.0, 1e-9);
  BlobFilterOptions o;
  o.fill_rows = false;
  BlobFilter holes(o);
  holes.Find(labels, cv::Mat(), {cv::Rect(0, 0, 100, 100)}, markers, &blobs);
  ASSERT_EQ(blobs.size(), 1u);
  EXPECT_GT(blobs[0].centroid.x(), 50.5);  // pushed away from the hole
}

TEST(BlobFilter, FillGateDropsSpeckle) {
  // A weakly coloured surface (a bluish shirt) that crosses the colour
  // threshold here and there: a large, round, sparse blob once its rows are
  // filled. A marker next to it is solid.
  cv::Mat labels = cv::Mat::zeros(120, 200, CV_8UC1);
  std::mt19937 rng(3);
  std::bernoulli_distribution speck(0.5);
  for (int y = 20; y < 100; ++y)
    for (int x = 20; x < 100; ++x)
      if (std::hypot(x - 60, y - 60) < 40 && speck(rng)) labels.at<uint8_t>(y, x) = 1;
  Disc(&labels, {150, 60}, 8, 1);
  const std::vector<MarkerColour> markers = {*NamedMarkerColour("blue")};
  std::vector<Blob> blobs;
  BlobFilter gated(BlobFilterOptions{});
  gated.Find(labels, cv::Mat(), {cv::Rect(0, 0, 200, 120)}, markers, &blobs);
  ASSERT_EQ(blobs.size(), 1u);
  EXPECT_NEAR(blobs[0].centroid.x(), 150.0, 1e-9);
  EXPECT_DOUBLE_EQ(blobs[0].fill, 1.0);
  BlobFilterOptions o;
  o.min_fill = 0.0;
  BlobFilter open(o);
  open.Find(labels, cv::Mat(), {cv::Rect(0, 0, 200, 120)}, markers, &blobs);
  ASSERT_GE(blobs.size(), 2u);
  EXPECT_NEAR(blobs[0].centroid.x(), 60.0, 2.0);  // the speckle, largest first
  EXPECT_LT(blobs[0].fill, 0.6);
}

TEST(BlobFilter, OptionsCheck) {
  EXPECT_TRUE(BlobFilterOptions{}.Check().ok());
  BlobFilterOptions o;
  o.min_area = 0;
  EXPECT_NE(o.Check().message().find("blobs.min_area"), std::string::npos);
  o = {};
  o.max_area = 1;
  EXPECT_NE(o.Check().message().find("blobs.max_area"), std::string::npos);
  o = {};
  o.min_roundness = 1.5;
  EXPECT_NE(o.Check().message().find("blobs.min_roundness"), std::string::npos);
  o = {};
  o.min_fill = -0.1;
  EXPECT_NE(o.Check().message().find("blobs.min_fill"), std::string::npos);
  o = {};
  o.max_blobs_per_marker = 0;
  EXPECT_NE(o.Check().message().find("blobs.max_blobs_per_marker"), std::string::npos);
}

}  // namespace
}  // namespace cvbar
