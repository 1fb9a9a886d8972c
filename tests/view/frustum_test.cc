// Off-axis frustum math against the seed's PAAFPP equations (1)-(4) and
// against an independent ray/plane intersection for a general canvas.
#include "client/view/frustum.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>

#include "client/view/viewport.h"

namespace cvbar {
namespace {

double Uniform(double lo, double hi) { return lo + (hi - lo) * (std::rand() / double(RAND_MAX)); }

Frustum MustFrustum(const CanvasGeometry& canvas, const Eigen::Vector3d& eye) {
  Result<Frustum> f = OffAxisFrustum(canvas, eye, 0.01, 100.0);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return *f;
}

TEST(Frustum, ReproducesPaafppEquations) {
  const CanvasGeometry canvas = CanvasGeometry::Centered(2.0, 1.5);
  for (int trial = 0; trial < 200; ++trial) {
    const double d = Uniform(0.4, 3.0);
    const double c = Uniform(0.0, 0.08);
    const Frustum left = MustFrustum(canvas, {-c / 2, 0, d});
    const Frustum right = MustFrustum(canvas, {c / 2, 0, d});
    const Eigen::Vector3d p(Uniform(-1, 1), Uniform(-0.7, 0.7), Uniform(-2.0, 0.8 * d));
    const Eigen::Vector2d got_l = ProjectToCanvas(left, canvas, p);
    const Eigen::Vector2d got_r = ProjectToCanvas(right, canvas, p);
    const Eigen::Vector2d want_l = PaafppProjectLeft(p, d, c);
    const Eigen::Vector2d want_r = PaafppProjectRight(p, d, c);
    EXPECT_NEAR(got_l.x(), want_l.x(), 1e-9) << "eq. (1), trial " << trial;
    EXPECT_NEAR(got_l.y(), want_l.y(), 1e-9) << "eq. (2), trial " << trial;
    EXPECT_NEAR(got_r.x(), want_r.x(), 1e-9) << "eq. (3), trial " << trial;
    EXPECT_NEAR(got_r.y(), want_r.y(), 1e-9) << "eq. (4), trial " << trial;
  }
}

TEST(Frustum, PointOnCanvasHasZeroParallax) {
  const CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
  const Frustum left = MustFrustum(canvas, {-0.032 + 0.05, 0.02, 0.6});
  const Frustum right = MustFrustum(canvas, {0.032 + 0.05, 0.02, 0.6});
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector3d p(Uniform(-0.2, 0.2), Uniform(-0.15, 0.15), 0.0);
    const Eigen::Vector2d l = ProjectToCanvas(left, canvas, p);
    const Eigen::Vector2d r = ProjectToCanvas(right, canvas, p);
    EXPECT_NEAR((l - r).norm(), 0.0, 1e-12);
    EXPECT_NEAR((l - p.head<2>()).norm(), 0.0, 1e-12);  // and it stays where it is
  }
}

TEST(Frustum, DisparitySignFollowsDepth) {
  const double d = 0.6, c = 0.064;
  const CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
  const Frustum left = MustFrustum(canvas, {-c / 2, 0, d});
  const Frustum right = MustFrustum(canvas, {c / 2, 0, d});
  for (double z : {-1.0, -0.3, -0.05, 0.05, 0.3}) {
    const Eigen::Vector3d p(0.03, -0.02, z);
    const double disparity =
        ProjectToCanvas(right, canvas, p).x() - ProjectToCanvas(left, canvas, p).x();
    // Uncrossed (right image point to the right) behind the canvas, crossed in front.
    EXPECT_NEAR(disparity, c * (-z) / (d - z), 1e-12) << "z = " << z;
    if (z < 0) {
      EXPECT_GT(disparity, 0) << "z = " << z;
    } else {
      EXPECT_LT(disparity, 0) << "z = " << z;
    }
  }
}

TEST(Frustum, VulkanClipConventions) {
  const CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
  const Frustum f = MustFrustum(canvas, {0, 0, 0.5});
  // The canvas's top edge is NDC y = -1 (y down), its right edge x = +1.
  EXPECT_NEAR(ProjectToNdc(f, {0, 0.15, 0}).y(), -1.0, 1e-12);
  EXPECT_NEAR(ProjectToNdc(f, {0.2, 0, 0}).x(), 1.0, 1e-12);
  // Depth 0 on the near plane, 1 on the far plane (eye looks down -z).
  EXPECT_NEAR(ProjectToNdc(f, {0, 0, 0.5 - 0.01}).z(), 0.0, 1e-9);
  EXPECT_NEAR(ProjectToNdc(f, {0, 0, 0.5 - 100.0}).z(), 1.0, 1e-9);
  EXPECT_TRUE(std::isnan(ProjectToNdc(f, {0, 0, 0.7}).x()));  // behind the eye
}

TEST(Frustum, PixelCentresRoundTrip) {
  const CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
  const Frustum f = MustFrustum(canvas, {0.1, -0.05, 0.7});
  const int w = 160, h = 120;
  for (auto [px, py] : {std::pair{0, 0}, {159, 0}, {0, 119}, {80, 60}, {17, 101}}) {
    const Eigen::Vector3d on_canvas = PixelToCanvasPoint(canvas, px, py, w, h);
    const Eigen::Vector2d pix = NdcToPixel(ProjectToNdc(f, on_canvas), w, h);
    EXPECT_NEAR(pix.x(), px + 0.5, 1e-9);
    EXPECT_NEAR(pix.y(), py + 0.5, 1e-9);
  }
  // Row 0 is the top edge, column 0 the left edge.
  EXPECT_NEAR(PixelToCanvasPoint(canvas, -0.5, -0.5, w, h).x(), -0.2, 1e-12);
  EXPECT_NEAR(PixelToCanvasPoint(canvas, -0.5, -0.5, w, h).y(), 0.15, 1e-12);
}

TEST(Frustum, GeneralCanvasMatchesRayPlaneIntersection) {
  // A canvas turned 35 degrees about y and moved: Kooima's general case.
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(35 * M_PI / 180, Eigen::Vector3d::UnitY()).matrix();
  const Eigen::Vector3d origin(0.3, 0.1, -0.2);
  CanvasGeometry canvas;
  canvas.lower_left = origin + rot * Eigen::Vector3d(-0.5, -0.3, 0);
  canvas.lower_right = origin + rot * Eigen::Vector3d(0.5, -0.3, 0);
  canvas.upper_left = origin + rot * Eigen::Vector3d(-0.5, 0.3, 0);
  ASSERT_TRUE(canvas.Check().ok());
  const Eigen::Vector3d eye = origin + rot * Eigen::Vector3d(0.2, 0.1, 1.1);
  const Frustum f = MustFrustum(canvas, eye);
  EXPECT_NEAR(f.eye_distance, 1.1, 1e-12);
  for (int trial = 0; trial < 100; ++trial) {
    const Eigen::Vector3d p =
        origin + rot * Eigen::Vector3d(Uniform(-0.6, 0.6), Uniform(-0.4, 0.4), Uniform(-1.0, 0.8));
    // Independent: intersect the eye->p line with the canvas plane.
    const Eigen::Vector3d n = canvas.normal();
    const double s = n.dot(canvas.lower_left - eye) / n.dot(p - eye);
    const Eigen::Vector3d hit = eye + s * (p - eye);
    const Eigen::Vector3d rel = hit - canvas.center();
    const Eigen::Vector2d want(rel.dot(canvas.right_axis()), rel.dot(canvas.up_axis()));
    const Eigen::Vector2d got = ProjectToCanvas(f, canvas, p);
    EXPECT_NEAR((got - want).norm(), 0.0, 1e-9) << "trial " << trial;
  }
}

TEST(Frustum, RejectsEyeBehindCanvas) {
  const CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
  Result<Frustum> f = OffAxisFrustum(canvas, {0, 0, -0.1}, 0.01, 100);
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(f.status().message().find("not in front of the canvas"), std::string::npos);
  EXPECT_FALSE(OffAxisFrustum(canvas, {0, 0, 0.5}, 0.0, 100).ok());
}

TEST(Frustum, EyesFollowHeadOrientation) {
  auto [l, r] = EyePositions({0.1, 0.2, 0.6}, Eigen::Quaterniond::Identity(), 0.064);
  EXPECT_NEAR((l - Eigen::Vector3d(0.068, 0.2, 0.6)).norm(), 0, 1e-12);
  EXPECT_NEAR((r - Eigen::Vector3d(0.132, 0.2, 0.6)).norm(), 0, 1e-12);
  // Head turned 90 degrees to its left (about +y): its x axis points to world -z.
  const Eigen::Quaterniond yaw(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()));
  auto [l2, r2] = EyePositions({0, 0, 0.6}, yaw, 0.064);
  EXPECT_NEAR((l2 - Eigen::Vector3d(0, 0, 0.632)).norm(), 0, 1e-12);
  EXPECT_NEAR((r2 - Eigen::Vector3d(0, 0, 0.568)).norm(), 0, 1e-12);
}

TEST(StereoFrame, BuildsLeftAndRightViewports) {
  StereoRigOptions rig;
  rig.width_px = 320;
  rig.height_px = 240;
  ASSERT_TRUE(rig.Check().ok());
  StereoFrame frame;
  ASSERT_TRUE(UpdateStereoFrame(rig, {0, 0.05, 0.6}, Eigen::Quaterniond::Identity(), &frame).ok());
  ASSERT_EQ(frame.viewports.size(), 2u);
  EXPECT_STREQ(frame.viewports[0].name(), "left");
  EXPECT_STREQ(frame.viewports[1].name(), "right");
  EXPECT_NEAR(frame.viewports[0].frustum.eye_in_world.x(), -0.032, 1e-12);
  EXPECT_NEAR(frame.viewports[1].frustum.eye_in_world.x(), 0.032, 1e-12);
  EXPECT_EQ(frame.viewports[1].width_px, 320);
  // An eye behind the canvas leaves the frame as it was.
  EXPECT_FALSE(UpdateStereoFrame(rig, {0, 0, -0.2}, Eigen::Quaterniond::Identity(), &frame).ok());
  EXPECT_NEAR(frame.viewports[0].frustum.eye_in_world.z(), 0.6, 1e-12);
  rig.ipd_m = -1;
  EXPECT_NE(rig.Check().message().find("rig.ipd_m"), std::string::npos);
}

}  // namespace
}  // namespace cvbar
