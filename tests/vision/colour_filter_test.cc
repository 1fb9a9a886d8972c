#include "server/vision/colour_filter.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <random>

#include "tests/vision/test_balls.h"

namespace cvbar {
namespace {

using test::DrawBall;
using test::HsvToBgr;

// Smooth grey texture (90..170) with a light-skin patch on the left.
cv::Mat Background(int w, int h, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat small(h / 16 + 1, w / 16 + 1, CV_8UC1), grey, bgr;
  rng.fill(small, cv::RNG::UNIFORM, 90, 170);
  cv::resize(small, grey, cv::Size(w, h), 0, 0, cv::INTER_CUBIC);
  cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
  cv::rectangle(bgr, cv::Rect(10, h / 3, w / 6, h / 3), cv::Scalar(150, 175, 225), cv::FILLED);
  return bgr;
}

void AddNoise(cv::Mat* img, double sigma, uint64_t seed) {
  cv::RNG rng(seed);
  cv::Mat noise(img->size(), CV_16SC3);
  rng.fill(noise, cv::RNG::NORMAL, 0, sigma);
  cv::Mat wide;
  img->convertTo(wide, CV_16SC3);
  wide += noise;
  wide.convertTo(*img, CV_8UC3);
}

struct Scene {
  cv::Mat bgr;
  std::vector<cv::Point2d> centres;  // one per preset, in MarkerColourNames order
  double radius = 14.0;
};

double PresetHue(const MarkerColour& m) {
  double hi = m.hue_max < m.hue_min ? m.hue_max + 180.0 : m.hue_max;
  return std::fmod(0.5 * (m.hue_min + hi), 180.0);
}

std::vector<MarkerColour> Presets() {
  std::vector<MarkerColour> out;
  for (const std::string& n : MarkerColourNames()) out.push_back(*NamedMarkerColour(n));
  return out;
}

// Every preset's ball on one textured, noisy 640x480 frame.
Scene PresetScene(uint64_t seed) {
  Scene s;
  s.bgr = Background(640, 480, seed);
  const std::vector<MarkerColour> presets = Presets();
  for (size_t k = 0; k < presets.size(); ++k) {
    cv::Point2d c(180.0 + 60.0 * k + 0.3 * k, 150.0 + 120.0 * (k % 2) + 0.17 * k);
    DrawBall(&s.bgr, c.x, c.y, s.radius, HsvToBgr(PresetHue(presets[k]), 215, 230));
    s.centres.push_back(c);
  }
  cv::GaussianBlur(s.bgr, s.bgr, cv::Size(3, 3), 0.6);
  AddNoise(&s.bgr, 2.0, seed + 1);
  return s;
}

void ApplyIllumination(cv::Mat* bgr, double b, double g, double r) {
  std::vector<cv::Mat> ch;
  cv::split(*bgr, ch);
  ch[0].convertTo(ch[0], CV_8U, b);
  ch[1].convertTo(ch[1], CV_8U, g);
  ch[2].convertTo(ch[2], CV_8U, r);
  cv::merge(ch, *bgr);
}

struct BallStats {
  double own = 0.0;    // fraction of the inner disc (r - 2) labelled as the ball's marker
  double other = 0.0;  // fraction of the inner disc labelled as another marker
};

BallStats Stats(const cv::Mat& labels, cv::Point2d c, double r, int marker) {
  int n = 0, own = 0, other = 0;
  for (int y = int(c.y - r); y <= int(c.y + r); ++y) {
    for (int x = int(c.x - r); x <= int(c.x + r); ++x) {
      if (std::hypot(x - c.x, y - c.y) > r - 2.0) continue;
      ++n;
      const int l = labels.at<uint8_t>(y, x);
      own += l == marker + 1;
      other += l != 0 && l != marker + 1;
    }
  }
  return {double(own) / n, double(other) / n};
}

// Labelled pixels farther than r + 2 from every ball.
int BackgroundHits(const cv::Mat& labels, const Scene& s) {
  int hits = 0;
  for (int y = 0; y < labels.rows; ++y) {
    for (int x = 0; x < labels.cols; ++x) {
      if (labels.at<uint8_t>(y, x) == 0) continue;
      bool near = false;
      for (const cv::Point2d& c : s.centres) near |= std::hypot(x - c.x, y - c.y) <= s.radius + 2;
      hits += !near;
    }
  }
  return hits;
}

cv::Mat ClassifyAll(ColourFilter* f, const cv::Mat& bgr) {
  cv::Mat labels = cv::Mat::zeros(bgr.size(), CV_8UC1);
  f->Classify(bgr, {cv::Rect(0, 0, bgr.cols, bgr.rows)}, &labels);
  return labels;
}

TEST(ColourFilter, EachPresetClassifiesItsBallOnly) {
  const Scene s = PresetScene(7);
  ColourFilter f(ColourFilterOptions{}, Presets());
  f.UpdateIllumination(s.bgr);
  const cv::Mat labels = ClassifyAll(&f, s.bgr);
  for (size_t k = 0; k < s.centres.size(); ++k) {
    const BallStats st = Stats(labels, s.centres[k], s.radius, int(k));
    EXPECT_GT(st.own, 0.95) << MarkerColourNames()[k];
    EXPECT_LT(st.other, 0.01) << MarkerColourNames()[k];
  }
  EXPECT_EQ(BackgroundHits(labels, s), 0);  // grey texture and skin stay unlabelled
}

// A blue-grey shirt (BGR 120, 100, 88: hue in the blue range, saturation 68)
// shaded from full light to ambient, under the slightly warm grey-world gains
// of a room (blue x1.09, red x0.93): corrected, its saturation reaches ~95
// and, with sensor noise, up to ~125, while a blue marker's stays above ~170
// but for its mixed edge pixels.
TEST(ColourFilter, BluePresetLeavesBlueGreyClothOut) {
  // A warm room around it sets the gains.
  cv::Mat img(480, 640, CV_8UC3, cv::Scalar(143, 159, 173));
  const cv::Rect shirt(40, 40, 160, 200);
  for (int y = shirt.y; y < shirt.br().y; ++y) {
    const double shade = 0.45 + 0.55 * (y - shirt.y) / shirt.height;
    for (int x = shirt.x; x < shirt.br().x; ++x)
      img.at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uint8_t>(120 * shade),
                                          cv::saturate_cast<uint8_t>(100 * shade),
                                          cv::saturate_cast<uint8_t>(88 * shade));
  }
  const cv::Point2d ball(500.3, 240.6);
  DrawBall(&img, ball.x, ball.y, 8.0, cv::Vec3b(210, 90, 30));
  AddNoise(&img, 2.0, 5);
  auto leak = [&](const MarkerColour& blue) {
    ColourFilter f(ColourFilterOptions{}, {blue});
    f.UpdateIllumination(img);
    EXPECT_NEAR(f.gains().b, 1.09, 0.03);
    EXPECT_NEAR(f.gains().r, 0.93, 0.03);
    const cv::Mat labels = ClassifyAll(&f, img);
    EXPECT_GT(Stats(labels, ball, 8.0, 0).own, 0.95);
    return cv::countNonZero(labels(shirt)) / static_cast<double>(shirt.area());
  };
  const double with_preset = leak(*NamedMarkerColour("blue"));
  MarkerColour loose = *NamedMarkerColour("blue");
  loose.sat_min = 100.0;
  const double with_loose = leak(loose);
  std::printf("blue-grey shirt labelled blue: preset %.4f %%, sat_min 100 %.2f %%\n",
              100 * with_preset, 100 * with_loose);
  EXPECT_LT(with_preset, 1e-3);  // isolated pixels, far below any blob
  EXPECT_GT(with_loose, 0.05);   // what the preset avoids: blobs of speckle
}

TEST(ColourFilter, GreyWorldHandlesDropAndCastWithoutItTheCastBreaks) {
  Scene s = PresetScene(11);
  ApplyIllumination(&s.bgr, 0.75 * 0.7, 1.0 * 0.7, 1.15 * 0.7);  // cast and a 30 % drop
  ColourFilterOptions on;
  ColourFilter with_gw(on, Presets());
  for (int i = 0; i < 3; ++i) with_gw.UpdateIllumination(s.bgr);
  EXPECT_GT(with_gw.gains().b, 1.2);
  EXPECT_LT(with_gw.gains().r, 0.9);
  const cv::Mat labels = ClassifyAll(&with_gw, s.bgr);
  for (size_t k = 0; k < s.centres.size(); ++k) {
    const BallStats st = Stats(labels, s.centres[k], s.radius, int(k));
    EXPECT_GT(st.own, 0.9) << MarkerColourNames()[k];
    EXPECT_LT(st.other, 0.02) << MarkerColourNames()[k];
  }
  EXPECT_EQ(BackgroundHits(labels, s), 0);

  ColourFilterOptions off;
  off.grey_world = false;
  ColourFilter without(off, Presets());
  without.UpdateIllumination(s.bgr);
  const cv::Mat raw = ClassifyAll(&without, s.bgr);
  int broken = 0;
  for (size_t k = 0; k < s.centres.size(); ++k) {
    broken += Stats(raw, s.centres[k], s.radius, int(k)).own < 0.5;
  }
  EXPECT_GE(broken, 1) << "the cast should break some preset without grey world";
}

TEST(ColourFilter, PureDropNeedsNoCorrection) {
  Scene s = PresetScene(13);
  ApplyIllumination(&s.bgr, 0.7, 0.7, 0.7);
  ColourFilter f(ColourFilterOptions{}, Presets());
  f.UpdateIllumination(s.bgr);
  EXPECT_NEAR(f.gains().b, 1.0, 0.05);
  EXPECT_NEAR(f.gains().r, 1.0, 0.05);
  const cv::Mat labels = ClassifyAll(&f, s.bgr);
  for (size_t k = 0; k < s.centres.size(); ++k)
    EXPECT_GT(Stats(labels, s.centres[k], s.radius, int(k)).own, 0.9) << MarkerColourNames()[k];
}

TEST(ColourFilter, GainsAreSmoothedAndTheTableRebuiltOnlyOnChange) {
  Scene s = PresetScene(17);
  ColourFilterOptions o;
  o.grey_world_smoothing = 0.25;
  ColourFilter f(o, Presets());
  f.UpdateIllumination(s.bgr);
  cv::Mat labels = ClassifyAll(&f, s.bgr);
  const double b0 = f.gains().b;
  EXPECT_EQ(f.lut_builds(), 1);
  for (int i = 0; i < 5; ++i) {
    f.UpdateIllumination(s.bgr);
    f.Classify(s.bgr, {cv::Rect(0, 0, 64, 64)}, &labels);
  }
  EXPECT_EQ(f.lut_builds(), 1);  // same illumination: no rebuild
  cv::Mat cast = s.bgr.clone();
  ApplyIllumination(&cast, 0.75, 1.0, 1.15);
  f.UpdateIllumination(cast);
  const double b1 = f.gains().b;
  EXPECT_GT(b1, b0);  // moves towards the new estimate ...
  EXPECT_LT(b1, ColourFilter::EstimateGains(cast, 8, 2.0).b - 0.05);  // ... but not all the way
  f.Classify(s.bgr, {cv::Rect(0, 0, 64, 64)}, &labels);
  EXPECT_EQ(f.lut_builds(), 2);
}

TEST(ColourFilter, TableMatchesExactClassification) {
  ColourFilter f(ColourFilterOptions{}, Presets());
  const std::vector<MarkerColour> presets = Presets();
  auto exact = [&](double b, double g, double r) {
    double h, s, v;
    CorrectedHsv(b, g, r, {}, &h, &s, &v);
    for (size_t k = 0; k < presets.size(); ++k)
      if (presets[k].Contains(h, s, v)) return int(k) + 1;
    return 0;
  };
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> u(0, 255);
  int agree = 0, clear = 0, clear_agree = 0;
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    const int b = u(rng), g = u(rng), r = u(rng);
    const int want = exact(b, g, r);
    const bool ok = f.Label(uint8_t(b), uint8_t(g), uint8_t(r)) == want;
    agree += ok;
    // Colours whose whole 8x8x8 table cell has one exact label must agree.
    bool uniform = true;
    for (int corner = 0; corner < 8 && uniform; ++corner) {
      uniform = exact((b & ~7) + (corner & 1 ? 7 : 0), (g & ~7) + (corner & 2 ? 7 : 0),
                      (r & ~7) + (corner & 4 ? 7 : 0)) == want;
    }
    clear += uniform;
    clear_agree += uniform && ok;
  }
  EXPECT_GT(double(agree) / n, 0.94);  // uniform random colours: many lie on box edges
  EXPECT_GT(clear, n / 2);
  EXPECT_EQ(clear_agree, clear);
}

TEST(ColourFilter, BlockSkipGivesTheSameLabelsAsTheTable) {
  Scene s = PresetScene(19);
  ColourFilter f(ColourFilterOptions{}, Presets());
  f.UpdateIllumination(s.bgr);
  cv::Mat labels = cv::Mat::zeros(s.bgr.size(), CV_8UC1);
  // Odd-sized, odd-placed rois exercise the SIMD tails.
  const std::vector<cv::Rect> rois = {cv::Rect(3, 5, 633, 470)};
  f.Classify(s.bgr, rois, &labels);
  int mismatches = 0;
  for (int y = 5; y < 475; ++y) {
    for (int x = 3; x < 636; ++x) {
      const cv::Vec3b p = s.bgr.at<cv::Vec3b>(y, x);
      mismatches += labels.at<uint8_t>(y, x) != f.Label(p[0], p[1], p[2]);
    }
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_EQ(labels.at<uint8_t>(0, 0), 0);  // outside the roi: untouched
}

TEST(ColourFilter, OnlyRoisAreWritten) {
  const Scene s = PresetScene(23);
  ColourFilter f(ColourFilterOptions{}, Presets());
  cv::Mat labels(s.bgr.size(), CV_8UC1, cv::Scalar(77));
  const cv::Rect roi(int(s.centres[0].x) - 20, int(s.centres[0].y) - 20, 41, 41);
  f.Classify(s.bgr, {roi}, &labels);
  cv::Mat outside = labels.clone();
  outside(roi).setTo(77);
  EXPECT_EQ(cv::countNonZero(outside != 77), 0);
  EXPECT_GT(Stats(labels, s.centres[0], s.radius, 0).own, 0.95);
}

TEST(ColourFilter, RedWrapsThroughZero) {
  cv::Mat img = Background(320, 240, 3);
  DrawBall(&img, 100.2, 120.4, 15, HsvToBgr(176, 220, 230));  // hue just below 180
  DrawBall(&img, 220.7, 120.1, 15, HsvToBgr(3, 220, 230));    // just above 0
  AddNoise(&img, 2.0, 4);
  ColourFilter f(ColourFilterOptions{}, {*NamedMarkerColour("red")});
  const cv::Mat labels = ClassifyAll(&f, img);
  EXPECT_GT(Stats(labels, {100.2, 120.4}, 15, 0).own, 0.95);
  EXPECT_GT(Stats(labels, {220.7, 120.1}, 15, 0).own, 0.95);

  // Teaching a red ball whose hues straddle 0 gives a wrapping range.
  cv::Mat straddle = Background(320, 240, 5);
  DrawBall(&straddle, 160, 120, 20, HsvToBgr(178, 220, 230));
  DrawBall(&straddle, 160, 120, 10, HsvToBgr(2, 220, 230));
  AddNoise(&straddle, 2.0, 6);
  Result<MarkerColour> m = FitMarkerColour(straddle, cv::Rect(135, 95, 51, 51), "red2");
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_GT(m->hue_min, m->hue_max);
  EXPECT_GT(m->hue_min, 165);
  EXPECT_LT(m->hue_max, 15);
}

TEST(ColourFilter, FitMarkerColourLearnsATaughtColour) {
  // A purple between the blue and magenta presets, seen under a cast.
  cv::Mat img = Background(640, 480, 29);
  const cv::Point2d taught(300.3, 240.6), blue(420, 240), magenta(520, 240), orange(180, 120);
  DrawBall(&img, taught.x, taught.y, 16, HsvToBgr(134, 190, 210));
  DrawBall(&img, blue.x, blue.y, 16, HsvToBgr(116, 215, 230));
  DrawBall(&img, magenta.x, magenta.y, 16, HsvToBgr(152, 215, 230));
  DrawBall(&img, orange.x, orange.y, 16, HsvToBgr(14, 215, 230));
  cv::GaussianBlur(img, img, cv::Size(3, 3), 0.6);
  AddNoise(&img, 2.0, 30);
  ApplyIllumination(&img, 0.8, 1.0, 1.1);
  const IlluminationGains gains = ColourFilter::EstimateGains(img, 8, 2.0);
  // The teaching rect holds the ball and some background around it.
  Result<MarkerColour> m = FitMarkerColour(img, cv::Rect(280, 220, 41, 41), "purple", gains);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->name, "purple");
  EXPECT_LT(m->hue_min, 134);
  EXPECT_GT(m->hue_max, 134);
  EXPECT_LT(m->hue_max - m->hue_min, 30);

  ColourFilter f(ColourFilterOptions{}, {*m});
  f.UpdateIllumination(img);
  const cv::Mat labels = ClassifyAll(&f, img);
  EXPECT_GT(Stats(labels, taught, 16, 0).own, 0.95);
  // Other balls and the background are rejected.
  for (const cv::Point2d& c : {blue, magenta, orange})
    EXPECT_LT(Stats(labels, c, 16, 0).own, 0.02) << "taught colour on another ball at " << c;
  Scene s;
  s.centres = {taught};
  s.radius = 16;
  EXPECT_EQ(BackgroundHits(labels, s), 0);
}

TEST(ColourFilter, FitMarkerColourFailures) {
  cv::Mat grey(100, 100, CV_8UC3, cv::Scalar(128, 128, 128));
  EXPECT_EQ(FitMarkerColour(grey, cv::Rect(10, 10, 20, 20), "x").status().code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(FitMarkerColour(grey, cv::Rect(90, 90, 20, 20), "x").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(FitMarkerColour(grey, cv::Rect(10, 10, 0, 20), "x").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(FitMarkerColour(cv::Mat(), cv::Rect(0, 0, 1, 1), "x").status().code(),
            StatusCode::kInvalidArgument);
}

TEST(ColourFilter, OptionsAndPresetsCheck) {
  EXPECT_TRUE(ColourFilterOptions{}.Check().ok());
  ColourFilterOptions o;
  o.max_gain = 0.5;
  EXPECT_NE(o.Check().message().find("colour.max_gain"), std::string::npos);
  o = {};
  o.grey_world_smoothing = 0.0;
  EXPECT_NE(o.Check().message().find("colour.grey_world_smoothing"), std::string::npos);
  o = {};
  o.grey_world_step_px = 0;
  EXPECT_NE(o.Check().message().find("colour.grey_world_step_px"), std::string::npos);
  for (const std::string& n : MarkerColourNames()) {
    Result<MarkerColour> m = NamedMarkerColour(n);
    ASSERT_TRUE(m.ok());
    EXPECT_TRUE(m->Check().ok());
  }
  EXPECT_EQ(NamedMarkerColour("mauve").status().code(), StatusCode::kNotFound);
  MarkerColour bad{"x", 0, 200, 100, 40};
  EXPECT_NE(bad.Check().message().find("hue_max"), std::string::npos);
}

}  // namespace
}  // namespace cvbar
