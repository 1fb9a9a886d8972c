// Late pose correction (client/view/late_correction.h): the similarity is
// exact on its depth plane for random canvases and eye motions, the identity
// when nothing moved or the plane is the canvas, its error grows off the
// plane, and degenerate inputs give the identity.
#include "client/view/late_correction.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <limits>

namespace cvbar {
namespace {

double Uniform(double lo, double hi) { return lo + (hi - lo) * (std::rand() / double(RAND_MAX)); }

// A 0.4 x 0.3 m canvas turned about a random axis and moved: the canvas frame
// is not the world frame.
CanvasGeometry TiltedCanvas() {
  const Eigen::Vector3d axis = Eigen::Vector3d(Uniform(-1, 1), Uniform(-1, 1), 1).normalized();
  const Eigen::Matrix3d r = Eigen::AngleAxisd(Uniform(-0.6, 0.6), axis).toRotationMatrix();
  const Eigen::Vector3d t(Uniform(-0.3, 0.3), Uniform(-0.3, 0.3), Uniform(-0.3, 0.3));
  const CanvasGeometry c = CanvasGeometry::Centered(0.4, 0.3);
  CanvasGeometry g;
  g.lower_left = r * c.lower_left + t;
  g.lower_right = r * c.lower_right + t;
  g.upper_left = r * c.upper_left + t;
  return g;
}

// The world point at canvas coordinates (x, y) and depth z.
Eigen::Vector3d FromCanvas(const CanvasGeometry& canvas, double x, double y, double z) {
  return canvas.center() + x * canvas.right_axis() + y * canvas.up_axis() + z * canvas.normal();
}

Eigen::Vector3d RandomEye(const CanvasGeometry& canvas) {
  return FromCanvas(canvas, Uniform(-0.2, 0.2), Uniform(-0.1, 0.1), Uniform(0.4, 0.8));
}

TEST(LateCorrection, PointInCanvasIsTheCanvasFrame) {
  const CanvasGeometry canvas = TiltedCanvas();
  const Eigen::Vector3d p = PointInCanvas(canvas, FromCanvas(canvas, 0.1, -0.05, 0.3));
  EXPECT_NEAR((p - Eigen::Vector3d(0.1, -0.05, 0.3)).norm(), 0.0, 1e-12);
}

TEST(LateCorrection, ProjectToCanvasAgreesWithTheFrustum) {
  for (int trial = 0; trial < 100; ++trial) {
    const CanvasGeometry canvas = TiltedCanvas();
    const Eigen::Vector3d eye = RandomEye(canvas);
    const Eigen::Vector3d p =
        FromCanvas(canvas, Uniform(-0.2, 0.2), Uniform(-0.15, 0.15), Uniform(-0.3, 0.3));
    Result<Frustum> f = OffAxisFrustum(canvas, eye, 0.01, 100.0);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    const Eigen::Vector2d want = ProjectToCanvas(*f, canvas, p);
    const Eigen::Vector2d got = ProjectToCanvas(canvas, eye, p);
    EXPECT_NEAR((got - want).norm(), 0.0, 1e-9) << "trial " << trial;
  }
}

TEST(LateCorrection, ProjectToCanvasParallelLineIsNan) {
  const CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
  EXPECT_TRUE(ProjectToCanvas(canvas, {0, 0, 0.6}, {0.1, 0, 0.6}).hasNaN());
}

TEST(LateCorrection, ExactOnTheDepthPlane) {
  for (int trial = 0; trial < 500; ++trial) {
    const CanvasGeometry canvas = trial % 2 ? TiltedCanvas() : CanvasGeometry::Centered(0.4, 0.3);
    const Eigen::Vector3d e0 = RandomEye(canvas);
    const Eigen::Vector3d e1 = RandomEye(canvas);
    const double d = Uniform(-0.3, 0.3);
    const CanvasSimilarity m = LateCorrection(canvas, e0, e1, d);
    ASSERT_FALSE(m.IsIdentity(1e-6)) << "trial " << trial;
    EXPECT_GT(m.scale, 0);
    for (int k = 0; k < 5; ++k) {
      const Eigen::Vector3d p = FromCanvas(canvas, Uniform(-0.3, 0.3), Uniform(-0.2, 0.2), d);
      const Eigen::Vector2d c0 = ProjectToCanvas(canvas, e0, p);
      const Eigen::Vector2d c1 = ProjectToCanvas(canvas, e1, p);
      EXPECT_NEAR((m.Apply(c1) - c0).norm(), 0.0, 1e-9) << "trial " << trial << " d " << d;
      EXPECT_NEAR((m.Inverse().Apply(c0) - c1).norm(), 0.0, 1e-9) << "trial " << trial;
    }
  }
}

TEST(LateCorrection, IdentityWhenTheEyeStaysOrThePlaneIsTheCanvas) {
  for (int trial = 0; trial < 100; ++trial) {
    const CanvasGeometry canvas = TiltedCanvas();
    const Eigen::Vector3d e0 = RandomEye(canvas);
    EXPECT_TRUE(LateCorrection(canvas, e0, e0, Uniform(-0.3, 0.3)).IsIdentity(1e-12));
    EXPECT_TRUE(LateCorrection(canvas, e0, RandomEye(canvas), 0.0).IsIdentity(1e-12));
  }
  EXPECT_TRUE(CanvasSimilarity().IsIdentity());
}

TEST(LateCorrection, ErrorGrowsWithTheDistanceToThePlane) {
  const CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
  const Eigen::Vector3d e0(0.0, 0.0, 0.6), e1(0.03, -0.01, 0.58);
  for (double d : {-0.09, 0.0, 0.09}) {
    const CanvasSimilarity m = LateCorrection(canvas, e0, e1, d);
    for (double side : {-1.0, 1.0}) {
      double last = -1;
      for (int k = 0; k <= 6; ++k) {
        const Eigen::Vector3d p(0.05, 0.04, d + side * 0.02 * k);
        const double err =
            (m.Apply(ProjectToCanvas(canvas, e1, p)) - ProjectToCanvas(canvas, e0, p)).norm();
        if (k == 0) {
          EXPECT_NEAR(err, 0.0, 1e-12) << "d " << d;
        } else {
          EXPECT_GT(err, last) << "d " << d << " side " << side << " k " << k;
        }
        last = err;
      }
      EXPECT_GT(last, 1e-4) << "d " << d;  // 12 cm off the plane: visible
    }
  }
}

TEST(LateCorrection, ShiftedFrameIsTheWarpRectangle) {
  // WarpStage's CanvasRect frame: canvas point u = world (x, y), the
  // rectangle [0.1, 0.5] x [0, 0.3] (origin not at its centre).
  CanvasGeometry canvas;
  canvas.lower_left = {0.1, 0.0, 0};
  canvas.lower_right = {0.5, 0.0, 0};
  canvas.upper_left = {0.1, 0.3, 0};
  const Eigen::Vector2d shift = canvas.center().head<2>();
  const Eigen::Vector3d e0(0.3, 0.1, 0.6), e1(0.33, 0.12, 0.62);
  const double d = -0.05;
  const CanvasSimilarity m = LateCorrection(canvas, e0, e1, d).InShiftedFrame(shift);
  for (int k = 0; k < 20; ++k) {
    const Eigen::Vector3d p(Uniform(0.1, 0.5), Uniform(0, 0.3), d);
    const Eigen::Vector2d u0 = ProjectToCanvas(canvas, e0, p) + shift;
    const Eigen::Vector2d u1 = ProjectToCanvas(canvas, e1, p) + shift;
    EXPECT_NEAR((m.Apply(u1) - u0).norm(), 0.0, 1e-12);
  }
}

TEST(LateCorrection, DegenerateInputsGiveTheIdentity) {
  const CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
  const Eigen::Vector3d e(0.0, 0.0, 0.6), moved(0.02, 0.0, 0.6);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  // Sanity: the same motion at a valid depth is not the identity.
  EXPECT_FALSE(LateCorrection(canvas, e, moved, 0.1).IsIdentity(1e-6));
  EXPECT_TRUE(LateCorrection(canvas, e, {0.02, 0, 0.0}, -0.1).IsIdentity());    // eye on canvas
  EXPECT_TRUE(LateCorrection(canvas, {0, 0, -0.5}, moved, -0.1).IsIdentity());  // behind it
  EXPECT_TRUE(LateCorrection(canvas, e, moved, 0.6).IsIdentity());              // on the plane
  EXPECT_TRUE(LateCorrection(canvas, e, moved, 0.8).IsIdentity());              // plane behind eye
  EXPECT_TRUE(LateCorrection(canvas, e, {0.02, 0, 0.1}, 0.2).IsIdentity());     // one eye past it
  EXPECT_TRUE(LateCorrection(canvas, e, {nan, 0, 0.6}, 0.1).IsIdentity());
  EXPECT_TRUE(LateCorrection(canvas, {0, inf, 0.6}, moved, 0.1).IsIdentity());
  EXPECT_TRUE(LateCorrection(canvas, e, moved, nan).IsIdentity());
  EXPECT_TRUE(LateCorrection(canvas, e, moved, inf).IsIdentity());
  CanvasGeometry flat = canvas;
  flat.upper_left = flat.lower_left;  // zero height: no canvas frame
  EXPECT_TRUE(LateCorrection(flat, e, moved, 0.1).IsIdentity());
}

}  // namespace
}  // namespace cvbar
