#include "server/vision/camera_front_end.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "server/base/log.h"
#include "tests/vision/test_balls.h"

namespace cvbar {
namespace {

constexpr int kW = 640, kH = 480;

using test::DrawBall;
using test::HsvToBgr;

struct Ball {
  double x, y, r;
  cv::Vec3b colour;
};

// Four coloured balls on a textured grey background with a skin patch.
class Scene {
 public:
  explicit Scene(uint64_t seed) : rng_(seed) {
    cv::Mat small(kH / 16 + 2, kW / 16 + 2, CV_8UC1), grey;
    rng_.fill(small, cv::RNG::UNIFORM, 80, 180);
    cv::resize(small, grey, cv::Size(kW, kH), 0, 0, cv::INTER_CUBIC);
    cv::cvtColor(grey, background_, cv::COLOR_GRAY2BGR);
    cv::rectangle(background_, cv::Rect(20, 150, 110, 180), cv::Scalar(150, 175, 225), cv::FILLED);
    for (const char* name : {"red", "green", "blue", "yellow"})
      markers_.push_back(*NamedMarkerColour(name));
    const double hues[] = {178, 63, 116, 29};
    for (int k = 0; k < 4; ++k)
      balls_.push_back({160.0 + 110 * k, 240.0, 10.0 + 1.5 * k, HsvToBgr(hues[k], 215, 230)});
  }
  // Positions at time t (frames): each ball on its own circle.
  void MoveTo(double t) {
    for (int k = 0; k < 4; ++k) MoveBall(k, t);
  }
  void MoveBall(int k, double t) {
    const double a = 0.07 * t + k;
    balls_[k].x = 160.0 + 110 * k + 40.0 * std::cos(a);
    balls_[k].y = 240.0 + 90.0 * std::sin(a * (k % 2 ? 1.0 : -1.0));
  }
  cv::Mat Render(double gain_b = 1.0, double gain_g = 1.0, double gain_r = 1.0) {
    cv::Mat img = background_.clone();
    for (const Ball& b : balls_) DrawBall(&img, b.x, b.y, b.r, b.colour);
    cv::GaussianBlur(img, img, cv::Size(5, 5), 0.7);
    cv::Mat noise(img.size(), CV_32FC3), wide;
    rng_.fill(noise, cv::RNG::NORMAL, 0, 2.0);
    img.convertTo(wide, CV_32FC3);
    wide += noise;
    cv::multiply(wide, cv::Scalar(gain_b, gain_g, gain_r), wide);
    wide.convertTo(img, CV_8UC3);
    return img;
  }
  std::vector<Ball>& balls() { return balls_; }
  const std::vector<MarkerColour>& markers() const { return markers_; }

 private:
  cv::RNG rng_;
  cv::Mat background_;
  std::vector<Ball> balls_;
  std::vector<MarkerColour> markers_;
};

// The blob of marker k, or null.
const Blob* Find(const std::vector<Blob>& blobs, int k) {
  for (const Blob& b : blobs)
    if (b.marker == k) return &b;
  return nullptr;
}

int CountOf(const std::vector<Blob>& blobs, int k) {
  int n = 0;
  for (const Blob& b : blobs) n += b.marker == k;
  return n;
}

double Error(const Blob& blob, const Ball& ball) {
  return std::hypot(blob.centroid.x() - ball.x, blob.centroid.y() - ball.y);
}

std::vector<Eigen::Vector2d> Hints(const std::vector<Blob>& blobs) {
  std::vector<Eigen::Vector2d> h;
  for (const Blob& b : blobs) h.push_back(b.centroid);
  return h;
}

double RoiArea(const std::vector<cv::Rect>& rois) {
  double a = 0.0;
  for (const cv::Rect& r : rois) a += r.area();
  return a;
}

TEST(CameraFrontEnd, TracksFourMovingBallsWithHints) {
  Scene scene(1);
  CameraFrontEnd fe(FrontEndOptions{}, scene.markers(), kW, kH);
  std::vector<Blob> blobs;
  double max_error = 0.0, mean_error = 0.0;
  int measured = 0;
  for (int t = 0; t < 30; ++t) {
    scene.MoveTo(t);
    fe.Process(scene.Render(), Hints(blobs), &blobs);
    if (t == 0) {  // nothing known yet: the whole image
      ASSERT_EQ(fe.rois().size(), 1u);
      EXPECT_EQ(fe.rois()[0], cv::Rect(0, 0, kW, kH));
    } else {
      EXPECT_LT(RoiArea(fe.rois()), 0.2 * kW * kH) << "frame " << t;
    }
    for (int k = 0; k < 4; ++k) {
      ASSERT_EQ(CountOf(blobs, k), 1) << "frame " << t << " marker " << k;
      const double e = Error(*Find(blobs, k), scene.balls()[k]);
      max_error = std::max(max_error, e);
      mean_error += e;
      ++measured;
    }
    EXPECT_EQ(blobs.size(), 4u);
    EXPECT_GE(fe.timings().motion_ms, 0.0);
    EXPECT_GT(fe.timings().total_ms(), 0.0);
  }
  mean_error /= measured;
  std::printf("4 moving balls, 30 frames: centroid error mean %.4f max %.4f px\n", mean_error,
              max_error);
  EXPECT_LT(mean_error, 0.08);
  EXPECT_LT(max_error, 0.3);
}

TEST(CameraFrontEnd, StoppedMarkersStayFoundThroughHintsOrFullScans) {
  Scene scene(2);
  std::vector<Blob> with_hints, without;
  FrontEndOptions o;
  CameraFrontEnd hinted(o, scene.markers(), kW, kH), blind(o, scene.markers(), kW, kH);
  o.full_scan_every = 5;
  CameraFrontEnd scanning(o, scene.markers(), kW, kH);
  std::vector<Blob> scanned;
  int blind_found = 0, scan_found = 0, frames = 0;
  for (int t = 0; t < 40; ++t) {
    // Ball 0 keeps moving; the others stop at t = 8.
    scene.MoveBall(0, t);
    for (int k = 1; k < 4; ++k) scene.MoveBall(k, std::min(t, 8));
    const cv::Mat frame = scene.Render();
    hinted.Process(frame, Hints(with_hints), &with_hints);
    blind.Process(frame, {}, &without);
    scanning.Process(frame, {}, &scanned);
    for (int k = 0; k < 4; ++k) ASSERT_EQ(CountOf(with_hints, k), 1) << "t " << t << " k " << k;
    if (t >= 20) {  // the stopped balls are background by now
      ++frames;
      blind_found += CountOf(without, 1) > 0;
      scan_found += CountOf(scanned, 1) > 0;
      EXPECT_EQ(CountOf(without, 0), 1);  // the moving one is seen by its motion
    }
  }
  EXPECT_EQ(blind_found, 0);          // no motion, no hint: lost
  EXPECT_EQ(scan_found, frames / 5);  // found by every 5th frame's full scan
}

TEST(CameraFrontEnd, WithoutMotionFilterHintsOrTheWholeImage) {
  Scene scene(3);
  FrontEndOptions o;
  o.use_motion_filter = false;
  CameraFrontEnd fe(o, scene.markers(), kW, kH);
  scene.MoveTo(3);
  std::vector<Blob> blobs = fe.Process(scene.Render(), {});
  EXPECT_EQ(fe.rois().size(), 1u);  // the whole image
  EXPECT_EQ(blobs.size(), 4u);
  scene.MoveTo(4);
  blobs = fe.Process(scene.Render(), Hints(blobs));
  EXPECT_EQ(fe.rois().size(), 4u);
  ASSERT_EQ(blobs.size(), 4u);
  for (int k = 0; k < 4; ++k) EXPECT_LT(Error(*Find(blobs, k), scene.balls()[k]), 0.3);
  EXPECT_EQ(fe.timings().motion_ms, 0.0);
}

TEST(CameraFrontEnd, RegrowsAnRoiThatCutsABlob) {
  Scene scene(4);
  scene.MoveTo(0);
  const cv::Mat frame = scene.Render();
  const Ball ball = scene.balls()[3];  // r = 14.5
  // A hint so far off that the window holds only part of the ball.
  // The window starts 6 px right of the centre: about a third of the ball.
  const std::vector<Eigen::Vector2d> hint = {Eigen::Vector2d(ball.x + 40 + 6, ball.y + 3)};
  FrontEndOptions o;
  o.use_motion_filter = false;
  o.blobs.min_roundness = 0.0;
  CameraFrontEnd regrow(o, scene.markers(), kW, kH);
  std::vector<Blob> blobs = regrow.Process(frame, hint);
  ASSERT_EQ(CountOf(blobs, 3), 1);
  EXPECT_LT(Error(*Find(blobs, 3), ball), 0.3);
  EXPECT_NEAR(Find(blobs, 3)->area, CV_PI * ball.r * ball.r, 0.15 * CV_PI * ball.r * ball.r);
  o.regrow_cut_blobs = false;
  CameraFrontEnd fixed(o, scene.markers(), kW, kH);
  blobs = fixed.Process(frame, hint);
  ASSERT_EQ(CountOf(blobs, 3), 1);
  EXPECT_LT(Find(blobs, 3)->area, 0.5 * CV_PI * ball.r * ball.r);  // the cut part only
}

TEST(CameraFrontEnd, GreyWorldGainsFollowACast) {
  Scene scene(5);
  CameraFrontEnd fe(FrontEndOptions{}, scene.markers(), kW, kH);
  std::vector<Blob> blobs;
  for (int t = 0; t < 15; ++t) {
    scene.MoveTo(t);
    fe.Process(scene.Render(0.75, 1.0, 1.15), Hints(blobs), &blobs);
  }
  EXPECT_GT(fe.gains().b, 1.2);
  EXPECT_LT(fe.gains().r, 0.9);
  EXPECT_EQ(blobs.size(), 4u);
}

TEST(CameraFrontEnd, TeachAddsOrReplacesAMarker) {
  Scene scene(6);
  scene.balls()[2].colour = HsvToBgr(136, 190, 210);  // purple instead of blue
  scene.MoveTo(0);
  const cv::Mat frame = scene.Render();
  CameraFrontEnd fe(FrontEndOptions{}, scene.markers(), kW, kH);
  const Ball& b = scene.balls()[2];
  const cv::Rect rect(int(b.x - b.r - 4), int(b.y - b.r - 4), int(2 * b.r + 9), int(2 * b.r + 9));
  Result<MarkerColour> taught = fe.Teach(frame, rect, "purple");
  ASSERT_TRUE(taught.ok()) << taught.status().ToString();
  ASSERT_EQ(fe.markers().size(), 5u);
  EXPECT_EQ(fe.markers()[4].name, "purple");
  std::vector<Blob> blobs = fe.Process(frame, {});
  ASSERT_EQ(CountOf(blobs, 4), 1);
  EXPECT_LT(Error(*Find(blobs, 4), b), 0.3);
  EXPECT_EQ(CountOf(blobs, 2), 0);  // no blue ball any more
  // Teaching an existing name replaces it in place.
  ASSERT_TRUE(fe.Teach(frame, rect, "blue").ok());
  EXPECT_EQ(fe.markers().size(), 5u);
  EXPECT_FALSE(fe.Teach(frame, cv::Rect(-5, 0, 10, 10), "x").ok());
}

TEST(CameraFrontEnd, WrongFrameIsSkipped) {
  Scene scene(7);
  CameraFrontEnd fe(FrontEndOptions{}, scene.markers(), kW, kH);
  int warnings = 0;
  SetLogSinkForTest([&](LogLevel level, const std::string&, const std::string&) {
    warnings += level == LogLevel::kWarn;
  });
  EXPECT_FALSE(fe.Accepts(cv::Mat(240, 320, CV_8UC3)));
  EXPECT_FALSE(fe.Accepts(cv::Mat(kH, kW, CV_8UC1)));
  for (int k = 0; k < 5; ++k) {
    EXPECT_TRUE(fe.Process(cv::Mat(240, 320, CV_8UC3, cv::Scalar::all(0)), {}).empty());
  }
  EXPECT_TRUE(fe.Process(cv::Mat(), {}).empty());
  SetLogSinkForTest(nullptr);
  EXPECT_EQ(warnings, 1) << "warned once, not once per frame";
  scene.MoveTo(0);
  EXPECT_EQ(fe.Process(scene.Render(), {}).size(), 4u);
}

TEST(CameraFrontEnd, OptionsCheck) {
  EXPECT_TRUE(FrontEndOptions{}.Check().ok());
  FrontEndOptions o;
  o.window_px = 0;
  EXPECT_NE(o.Check().message().find("front_end.window_px"), std::string::npos);
  o = {};
  o.full_scan_every = -1;
  EXPECT_NE(o.Check().message().find("front_end.full_scan_every"), std::string::npos);
  o = {};
  o.motion.still_y = 8;
  EXPECT_EQ(o.Check().message(), "motion.still_y: must be <= motion.history_x");
  o = {};
  o.blobs.min_area = 0;
  EXPECT_NE(o.Check().message().find("blobs.min_area"), std::string::npos);
}

}  // namespace
}  // namespace cvbar
