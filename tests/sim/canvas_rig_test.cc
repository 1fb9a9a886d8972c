// The simulated projector rig's geometry and rendering against its own truth.
#include "server/sim/canvas_rig.h"

#include <gtest/gtest.h>

#include <cmath>

namespace cvbar {
namespace {

CanvasRigOptions SmallRig() {
  CanvasRigOptions o;
  o.camera_width = 320;
  o.camera_height = 240;
  o.projector_width = 256;
  o.projector_height = 192;
  return o;
}

TEST(CanvasSurface, RayHitsTheBulgeAndMissesOffTheCanvas) {
  CanvasSurface s;
  s.bulge_m = 0.02;
  Eigen::Vector3d hit;
  ASSERT_TRUE(s.Intersect({0, 0, 3}, {0, 0, -1}, &hit));
  EXPECT_NEAR(hit.z(), 0.02, 1e-12);
  ASSERT_TRUE(s.Intersect({0.5, 0.2, 3}, {0, 0, -1}, &hit));
  EXPECT_NEAR(hit.z(), 0.02 * (1 - 0.25), 1e-12);
  // An oblique ray lands on the curved surface, not on z = 0.
  ASSERT_TRUE(s.Intersect({1, 0, 2}, {-0.3, 0.1, -1}, &hit));
  EXPECT_NEAR(hit.z(), s.Z(hit.x()), 1e-12);
  EXPECT_FALSE(s.Intersect({1.5, 0, 3}, {0, 0, -1}, &hit));  // |x| > W/2
  EXPECT_FALSE(s.Intersect({0, 0, 3}, {0, 0, 1}, &hit));     // away from it
}

TEST(CanvasRig, TruthRoundTripsBetweenPlaneAndProjector) {
  CanvasRig rig(SmallRig());
  ASSERT_EQ(rig.projectors().size(), 2u);
  int checked = 0;
  for (int p = 0; p < 2; ++p) {
    for (double u : {20.0, 128.0, 230.0}) {
      for (double v : {15.0, 96.0, 170.0}) {
        Eigen::Vector2d plane, back;
        if (!rig.PlanePointOfProjectorPixel(p, {u, v}, &plane)) continue;
        ASSERT_TRUE(rig.ProjectorPixelAt(p, plane, &back));
        EXPECT_NEAR(back.x(), u, 1e-6);
        EXPECT_NEAR(back.y(), v, 1e-6);
        ++checked;
      }
    }
  }
  EXPECT_GE(checked, 12);
  // The centre of the canvas is lit by both; far off the canvas by none.
  Eigen::Vector2d px;
  EXPECT_TRUE(rig.ProjectorPixelAt(0, {0, 0}, &px));
  EXPECT_TRUE(rig.ProjectorPixelAt(1, {0, 0}, &px));
  EXPECT_FALSE(rig.ProjectorPixelAt(0, {1.2, 0}, &px));
  // The projectors overlap but differ: the same point, different pixels.
  Eigen::Vector2d a, b;
  ASSERT_TRUE(rig.ProjectorPixelAt(0, {0.1, 0.1}, &a));
  ASSERT_TRUE(rig.ProjectorPixelAt(1, {0.1, 0.1}, &b));
  EXPECT_GT((a - b).norm(), 10.0);
}

TEST(CanvasRig, BulgeParallaxSeparatesTheTwoTruths) {
  // Flat: the point seen from the camera is the surface point itself.
  CanvasRigOptions flat = SmallRig();
  flat.canvas.bulge_m = 0;
  CanvasRig f(flat);
  Eigen::Vector2d a, b;
  ASSERT_TRUE(f.ProjectorPixelAt(0, {0.3, 0.2}, &a));
  ASSERT_TRUE(f.ProjectorPixelAtSurface(0, {0.3, 0.2}, &b));
  EXPECT_LT((a - b).norm(), 1e-9);
  // A 1 cm bulge seen off-axis moves the seen point by millimetres: a
  // fraction of a pixel of these 256-px projectors, but not zero.
  CanvasRig curved(SmallRig());
  ASSERT_TRUE(curved.ProjectorPixelAt(0, {0.3, 0.2}, &a));
  ASSERT_TRUE(curved.ProjectorPixelAtSurface(0, {0.3, 0.2}, &b));
  EXPECT_GT((a - b).norm(), 0.05);
  EXPECT_LT((a - b).norm(), 3.0);
}

TEST(CanvasRig, WhitePatternLightsExactlyTheTrueFootprint) {
  CanvasRig rig(SmallRig());
  const cv::Mat white(192, 256, CV_8UC1, cv::Scalar(255));
  const cv::Mat image = rig.Render(0, white, 3);
  ASSERT_EQ(image.size(), cv::Size(320, 240));
  ASSERT_EQ(image.type(), CV_8UC1);
  int lit = 0, dark = 0;
  for (double x = -0.95; x <= 0.95; x += 0.1) {
    for (double y = -0.7; y <= 0.7; y += 0.1) {
      Eigen::Vector2d cam, px;
      ASSERT_TRUE(rig.camera().Project({x, y, 0}, &cam));
      if (cam.x() < 2 || cam.y() < 2 || cam.x() > 317 || cam.y() > 237) continue;
      const int g = image.at<uchar>(static_cast<int>(std::lround(cam.y())),
                                    static_cast<int>(std::lround(cam.x())));
      // Away from the footprint's edge (5 projector px) the answer is clear.
      Eigen::Vector2d inner;
      const bool in = rig.ProjectorPixelAt(0, {x, y}, &px);
      const bool deep = in && px.x() > 5 && px.y() > 5 && px.x() < 250 && px.y() < 186;
      if (deep) {
        EXPECT_GT(g, 120) << x << "," << y;
        ++lit;
      } else if (!in) {
        Eigen::Vector2d near;
        bool edge = false;
        for (double dx : {-0.03, 0.03})
          for (double dy : {-0.03, 0.03}) edge |= rig.ProjectorPixelAt(0, {x + dx, y + dy}, &near);
        if (!edge) {
          EXPECT_LT(g, 30) << x << "," << y;
          ++dark;
        }
      }
    }
  }
  EXPECT_GT(lit, 50);
  EXPECT_GT(dark, 10);
  // Deterministic in the seed; the noise differs between seeds.
  EXPECT_EQ(cv::norm(image, rig.Render(0, white, 3), cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(image, rig.Render(0, white, 4), cv::NORM_INF), 0.0);
}

TEST(CanvasRigOptions, CheckNamesTheField) {
  CanvasRigOptions o;
  o.projectors = 0;
  EXPECT_NE(o.Check().message().find("projectors"), std::string::npos);
  o = CanvasRigOptions{};
  o.canvas.bulge_m = 0.5;
  EXPECT_NE(o.Check().message().find("bulge_m"), std::string::npos);
  EXPECT_TRUE(CanvasRigOptions{}.Check().ok());
}

}  // namespace
}  // namespace cvbar
