#include "server/sim/synthetic_rig.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

namespace cvbar {
namespace {

// Hue in degrees [0, 360) of a BGR colour.
double HueDeg(const cv::Vec3d& bgr) {
  const double b = bgr[0], g = bgr[1], r = bgr[2];
  const double mx = std::max({r, g, b}), mn = std::min({r, g, b});
  if (mx - mn < 1e-9) return 0;
  double h;
  if (mx == r) {
    h = 60 * std::fmod((g - b) / (mx - mn), 6.0);
  } else if (mx == g) {
    h = 60 * ((b - r) / (mx - mn) + 2);
  } else {
    h = 60 * ((r - g) / (mx - mn) + 4);
  }
  return h < 0 ? h + 360 : h;
}

double Saturation(const cv::Vec3d& bgr) {
  const double mx = std::max({bgr[0], bgr[1], bgr[2]}), mn = std::min({bgr[0], bgr[1], bgr[2]});
  return mx > 0 ? (mx - mn) / mx : 0;
}

double HueDistance(double a, double b) {
  const double d = std::abs(a - b);
  return std::min(d, 360 - d);
}

// Mean colour of the 3x3 pixels around the nearest pixel to `px`.
cv::Vec3d Mean3x3(const cv::Mat& img, const Eigen::Vector2d& px) {
  const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
  cv::Vec3d sum(0, 0, 0);
  int n = 0;
  for (int dv = -1; dv <= 1; ++dv) {
    for (int du = -1; du <= 1; ++du) {
      const int x = std::clamp(u + du, 0, img.cols - 1), y = std::clamp(v + dv, 0, img.rows - 1);
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      sum += cv::Vec3d(p[0], p[1], p[2]);
      ++n;
    }
  }
  return sum / n;
}

bool LooksLikeMarker(const cv::Mat& img, const MarkerTruth& m, const MarkerView& view) {
  const cv::Vec3d seen = Mean3x3(img, view.pixel);
  const cv::Vec3d albedo(m.colour_bgr[0], m.colour_bgr[1], m.colour_bgr[2]);
  return HueDistance(HueDeg(seen), HueDeg(albedo)) < 15 && Saturation(seen) > 0.5;
}

SyntheticRigOptions Clean() {
  SyntheticRigOptions o;
  o.noise_sigma = 0;
  o.blur_sigma_px = 0;
  o.textured_background = false;
  o.ambient = 1.0;
  o.marker_supersampling = 8;
  return o;
}

TEST(SyntheticRig, DefaultGeometry) {
  SyntheticRig rig(SyntheticRigOptions{}, DefaultScene());
  ASSERT_EQ(rig.camera_count(), 2);
  const CameraModel& left = rig.rig().cameras[0];
  const CameraModel& right = rig.rig().cameras[1];
  EXPECT_NEAR((left.CentreInWorld() - Eigen::Vector3d(-0.15, 0.25, 0.05)).norm(), 0, 1e-12);
  EXPECT_NEAR((right.CentreInWorld() - left.CentreInWorld()).norm(), 0.30, 1e-12);
  for (const auto& cam : rig.rig().cameras) {
    EXPECT_EQ(cam.width, 640);
    EXPECT_EQ(cam.height, 480);
    EXPECT_DOUBLE_EQ(cam.K(0, 0), 600);
    Eigen::Vector2d px;
    ASSERT_TRUE(cam.Project({0, 0, 1.5}, &px));
    EXPECT_NEAR(px.x(), 319.5, 1e-9);
    EXPECT_NEAR(px.y(), 239.5, 1e-9);
    // Image up is world up: a point above the target projects higher.
    Eigen::Vector2d above;
    ASSERT_TRUE(cam.Project({0, 0.1, 1.5}, &above));
    EXPECT_LT(above.y(), px.y());
  }
}

TEST(SyntheticRig, SeveralCameras) {
  SyntheticRigOptions o;
  o.camera_count = 3;
  SyntheticRig rig(o, DefaultScene());
  ASSERT_EQ(rig.camera_count(), 3);
  EXPECT_NEAR(rig.rig().cameras[1].CentreInWorld().x(), 0.0, 1e-12);
  const auto views = rig.Render(0.3, 0);
  ASSERT_EQ(views.size(), 3u);
  const GroundTruth gt = rig.Truth(0.3);
  ASSERT_EQ(gt.markers[0].views.size(), 3u);
}

TEST(SyntheticRig, ProjectedMarkerCentresLieInBallsOfTheirColour) {
  SyntheticRig rig(SyntheticRigOptions{}, DefaultScene());
  int checked = 0;
  for (int k = 0; k < 12; ++k) {
    const double t = 0.77 * k;
    const auto views = rig.Render(t, static_cast<uint64_t>(k));
    const GroundTruth gt = rig.Truth(t);
    for (const auto& m : gt.markers) {
      for (int c = 0; c < rig.camera_count(); ++c) {
        const MarkerView& view = m.views[static_cast<size_t>(c)];
        if (!view.visible) continue;
        EXPECT_TRUE(LooksLikeMarker(views[static_cast<size_t>(c)], m, view))
            << m.name << " camera " << c << " t " << t;
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 60);  // 4 markers x 2 cameras x 12 instants, nearly all visible
}

TEST(SyntheticRig, ImagesAreNotBlankAndViewsDiffer) {
  SyntheticRig rig(SyntheticRigOptions{}, DefaultScene());
  const auto views = rig.Render(1.0, 60);
  for (const auto& v : views) {
    ASSERT_EQ(v.type(), CV_8UC3);
    ASSERT_EQ(v.cols, 640);
    ASSERT_EQ(v.rows, 480);
    cv::Scalar mean, sd;
    cv::meanStdDev(v, mean, sd);
    EXPECT_GT(mean[0], 40);
    EXPECT_LT(mean[0], 220);
    EXPECT_GT(sd[0] + sd[1] + sd[2], 30) << "flat image";
  }
  cv::Mat diff;
  cv::absdiff(views[0], views[1], diff);
  EXPECT_GT(cv::mean(diff)[0], 5.0);
}

TEST(SyntheticRig, RenderingIsDeterministic) {
  SyntheticRig a(SyntheticRigOptions{}, DefaultScene());
  SyntheticRig b(SyntheticRigOptions{}, DefaultScene());
  const auto va = a.Render(2.5, 150);
  const auto vb = b.Render(2.5, 150);
  const auto va2 = a.Render(2.5, 150);
  for (size_t c = 0; c < va.size(); ++c) {
    EXPECT_EQ(cv::norm(va[c], vb[c], cv::NORM_INF), 0);
    EXPECT_EQ(cv::norm(va[c], va2[c], cv::NORM_INF), 0);
  }
  // Another frame index: other noise of the configured strength, same scene.
  const auto vn = a.Render(2.5, 151);
  cv::Mat d16;
  cv::subtract(va[0], vn[0], d16, cv::noArray(), CV_16SC3);
  cv::Scalar mean, sd;
  cv::meanStdDev(d16.reshape(1), mean, sd);
  EXPECT_NEAR(mean[0], 0, 0.1);
  EXPECT_NEAR(sd[0], 2.0 * std::sqrt(2.0), 0.3);  // difference of two sigma-2 noises
}

TEST(SyntheticRig, EyesAreIpdApartAroundTheHeadOrigin) {
  SyntheticScene scene = DefaultScene();
  for (const double ipd : {0.064, 0.058}) {
    scene.ipd_m = ipd;
    SyntheticRig rig(SyntheticRigOptions{}, scene);
    for (const double t : {0.0, 1.3, 4.2}) {
      const GroundTruth gt = rig.Truth(t);
      ASSERT_TRUE(gt.has_head);
      EXPECT_NEAR((gt.right_eye_in_world - gt.left_eye_in_world).norm(), ipd, 1e-12);
      EXPECT_NEAR(
          ((gt.right_eye_in_world + gt.left_eye_in_world) / 2 - gt.world_from_head.translation)
              .norm(),
          0, 1e-12);
      // Facing the canvas: the head's -z axis points roughly along world -z,
      // the right eye is on world +x.
      EXPECT_LT((gt.world_from_head.rotation * Eigen::Vector3d(0, 0, -1)).z(), -0.9);
      EXPECT_GT(gt.right_eye_in_world.x(), gt.left_eye_in_world.x());
      EXPECT_NEAR(gt.world_from_head.translation.z(), 1.5, 0.11);
    }
  }
}

TEST(SyntheticRig, GroundTruthMarkersFollowTheirProp) {
  SyntheticRig rig(SyntheticRigOptions{}, DefaultScene());
  const GroundTruth gt = rig.Truth(3.3);
  const PropTruth* head = gt.FindProp("head");
  const MarkerTruth* red = gt.FindMarker("head.red");
  ASSERT_NE(head, nullptr);
  ASSERT_NE(red, nullptr);
  EXPECT_EQ(red->prop, "head");
  EXPECT_NEAR(
      (red->centre_in_world - head->world_from_prop * Eigen::Vector3d(-0.07, 0.05, -0.02)).norm(),
      0, 1e-12);
  EXPECT_EQ(gt.FindMarker("nope"), nullptr);
}

// The rendered disk, free of noise, blur, texture and shading, has its
// coverage centroid on the exact outline centre of the projected sphere.
TEST(SyntheticRig, SubPixelCentroidMatchesTheProjectedSphere) {
  const Rig cams = MakeSyntheticCameras(Clean());
  const CameraModel& cam = cams.cameras[0];
  const Rigid3d world_from_camera = cam.camera_from_world.Inverse();
  double worst_outline = 0, worst_centre = 0;
  for (const Eigen::Vector3d& pix_depth :
       {Eigen::Vector3d(319.5, 239.5, 1.5), Eigen::Vector3d(100.3, 80.7, 1.5),
        Eigen::Vector3d(560.1, 420.6, 1.2), Eigen::Vector3d(203.77, 311.21, 2.0),
        Eigen::Vector3d(40.2, 440.9, 1.0)}) {
    const double y = (pix_depth.y() - cam.K(1, 2)) / cam.K(1, 1);
    const double x = (pix_depth.x() - cam.K(0, 2)) / cam.K(0, 0);
    const Eigen::Vector3d p = world_from_camera * (pix_depth.z() * Eigen::Vector3d(x, y, 1));
    SyntheticRig rig(Clean(), StaticMarkerScene(p));
    const cv::Mat img = rig.RenderCamera(0, 0.0, 0);
    // Red channel = coverage * 215 (flat shading on black).
    double sw = 0, su = 0, sv = 0;
    for (int v = 0; v < img.rows; ++v) {
      for (int u = 0; u < img.cols; ++u) {
        const double w = img.at<cv::Vec3b>(v, u)[2];
        sw += w, su += w * u, sv += w * v;
      }
    }
    ASSERT_GT(sw, 0);
    const Eigen::Vector2d centroid(su / sw, sv / sw);
    Eigen::Vector2d outline, centre;
    ASSERT_TRUE(SphereOutlineCentre(cam, p, 0.015, &outline));
    ASSERT_TRUE(cam.Project(p, &centre));
    EXPECT_NEAR(centre.x(), pix_depth.x(), 1e-9);
    worst_outline = std::max(worst_outline, (centroid - outline).norm());
    worst_centre = std::max(worst_centre, (centroid - centre).norm());
    // Outward bias of the outline: f tan(theta) (R/D)^2 / cos^2(theta).
    const double tan_theta = std::hypot(x, y);
    const double D = (p - cam.CentreInWorld()).norm();
    const double predicted =
        600 * tan_theta * (0.015 / D) * (0.015 / D) * (1 + tan_theta * tan_theta);
    EXPECT_NEAR((outline - centre).norm(), predicted, 0.1 * predicted + 1e-4);
  }
  EXPECT_LT(worst_outline, 0.01);
  EXPECT_LT(worst_centre, 0.15);
}

// With everything on (texture, shading, blur, noise), the centroid of a
// saturation mask of the red ball (what a hue-based colour filter keeps) has
// a small known bias over many sub-pixel positions: ~0.08 px towards the
// light (up), none sideways; one measurement scatters by ~0.12 px rms (mask
// quantisation and noise).
TEST(SyntheticRig, RealisticBallCentroidHasASmallKnownBias) {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  double sum2 = 0;
  int count = 0;
  for (int k = 0; k < 24; ++k) {
    const Eigen::Vector3d p(-0.2 + 0.0173 * k, 0.1 - 0.0091 * k, 1.4 + 0.0117 * k);
    SyntheticRig rig(SyntheticRigOptions{}, StaticMarkerScene(p));
    const GroundTruth gt = rig.Truth(0);
    for (int c = 0; c < 2; ++c) {
      const cv::Mat img = rig.RenderCamera(c, 0, static_cast<uint64_t>(k));
      const Eigen::Vector2d truth = gt.markers[0].views[static_cast<size_t>(c)].pixel;
      double n = 0, su = 0, sv = 0;
      for (int v = static_cast<int>(truth.y()) - 15; v <= truth.y() + 15; ++v) {
        for (int u = static_cast<int>(truth.x()) - 15; u <= truth.x() + 15; ++u) {
          const cv::Vec3b q = img.at<cv::Vec3b>(v, u);
          const int rest = std::max(q[0], q[1]);
          if (q[2] > 40 && q[2] - rest > 0.5 * q[2]) n += 1, su += u, sv += v;
        }
      }
      ASSERT_GT(n, 50);  // ~ pi * 6^2
      const Eigen::Vector2d err = Eigen::Vector2d(su / n, sv / n) - truth;
      sum += err;
      sum2 += err.squaredNorm();
      ++count;
    }
  }
  const Eigen::Vector2d bias = sum / count;
  const double rms = std::sqrt(sum2 / count);
  EXPECT_LT(std::abs(bias.x()), 0.04) << bias.transpose();
  EXPECT_LT(bias.y(), 0.0) << "shading pulls the centroid towards the light";
  EXPECT_GT(bias.y(), -0.12) << bias.transpose();
  EXPECT_LT(rms, 0.2);
}

TEST(SyntheticRig, HeadHidesMarkersBehindIt) {
  SyntheticScene scene = DefaultScene();
  // A marker 0.2 m behind the eyes, inside the line of sight through the head.
  scene.props[0].markers.push_back({"head.hidden", {40, 40, 215}, {0.0, 0.01, 0.25}, 0.015});
  SyntheticRig rig(SyntheticRigOptions{}, scene);
  const GroundTruth gt = rig.Truth(0.5);
  const auto views = rig.Render(0.5, 30);
  const MarkerTruth* hidden = gt.FindMarker("head.hidden");
  ASSERT_NE(hidden, nullptr);
  for (int c = 0; c < 2; ++c) {
    const MarkerView& view = hidden->views[static_cast<size_t>(c)];
    EXPECT_TRUE(view.in_image);
    EXPECT_FALSE(view.visible);
    EXPECT_FALSE(LooksLikeMarker(views[static_cast<size_t>(c)], *hidden, view));
  }
}

TEST(SyntheticRig, OcclusionScenarioHidesOneCameraForAnInterval) {
  SyntheticRig rig(SyntheticRigOptions{}, OcclusionScene(1, 1.0, 2.0));
  for (const double t : {0.5, 1.2, 1.9, 2.4}) {
    const bool occluded = t >= 1.0 && t < 2.0;
    const GroundTruth gt = rig.Truth(t);
    const auto views = rig.Render(t, static_cast<uint64_t>(t * 60));
    const MarkerTruth& red = *gt.FindMarker("head.red");
    EXPECT_TRUE(red.views[0].visible) << t;
    EXPECT_TRUE(LooksLikeMarker(views[0], red, red.views[0])) << t;
    EXPECT_EQ(red.views[1].visible, !occluded) << t;
    EXPECT_EQ(LooksLikeMarker(views[1], red, red.views[1]), !occluded) << t;
    // The other markers of the head stay visible in both cameras.
    EXPECT_TRUE(gt.FindMarker("head.green")->views[1].visible) << t;
  }
}

TEST(SyntheticRig, DistractorIsSeenByOneCameraOnly) {
  const Rig cams = MakeSyntheticCameras(SyntheticRigOptions{});
  SyntheticRig rig(SyntheticRigOptions{}, DistractorScene(cams, 0));
  const GroundTruth gt = rig.Truth(0.8);
  const MarkerTruth* d = gt.FindMarker("distractor.red");
  ASSERT_NE(d, nullptr);
  EXPECT_TRUE(d->views[0].visible);
  EXPECT_FALSE(d->views[1].in_image);
  const auto views = rig.Render(0.8, 48);
  EXPECT_TRUE(LooksLikeMarker(views[0], *d, d->views[0]));
  // Same colour as the real red marker.
  EXPECT_EQ(d->colour_bgr, gt.FindMarker("head.red")->colour_bgr);
}

TEST(SyntheticRig, IlluminationGainAndColourCast) {
  SyntheticRig rig(SyntheticRigOptions{}, IlluminationScene(1.0, 0.7, 2.0, {0.8, 1.0, 1.25}));
  // The room dominates the image; compare channel means, the same scene pose
  // is not needed because the moving props cover a small area.
  const cv::Scalar before = cv::mean(rig.RenderCamera(0, 0.5, 30));
  const cv::Scalar dim = cv::mean(rig.RenderCamera(0, 1.5, 90));
  const cv::Scalar cast = cv::mean(rig.RenderCamera(0, 2.5, 150));
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(dim[c] / before[c], 0.7, 0.03) << c;
  const double expected[3] = {0.7 * 0.8, 0.7 * 1.0, 0.7 * 1.25};
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(cast[c] / before[c], expected[c], 0.04) << c;
}

TEST(SyntheticRig, MarkerLeavesAndReentersTheView) {
  SyntheticRig rig(SyntheticRigOptions{}, LeaveReenterScene());
  auto in_any = [&](double t) {
    const GroundTruth gt = rig.Truth(t);
    return gt.markers[0].views[0].in_image || gt.markers[0].views[1].in_image;
  };
  auto in_both = [&](double t) {
    const GroundTruth gt = rig.Truth(t);
    return gt.markers[0].views[0].visible && gt.markers[0].views[1].visible;
  };
  EXPECT_TRUE(in_both(0.0));
  EXPECT_FALSE(in_any(2.0));
  EXPECT_TRUE(in_both(4.0));
  EXPECT_FALSE(in_any(6.0));
  EXPECT_TRUE(in_both(8.0));
  // Nothing green in the images while it is away.
  for (const auto& img : rig.Render(2.0, 120)) {
    int green = 0;
    for (int v = 0; v < img.rows; ++v)
      for (int u = 0; u < img.cols; ++u) {
        const cv::Vec3b p = img.at<cv::Vec3b>(v, u);
        if (p[1] > p[2] + 60 && p[1] > p[0] + 60) ++green;
      }
    EXPECT_EQ(green, 0);
  }
}

TEST(SyntheticRig, StopScenarioHoldsStill) {
  SyntheticRig rig(SyntheticRigOptions{}, StopScene(1.0));
  const Eigen::Vector3d a = rig.Truth(0.5).markers[0].centre_in_world;
  const Eigen::Vector3d b = rig.Truth(0.9).markers[0].centre_in_world;
  const Eigen::Vector3d c = rig.Truth(1.0).markers[0].centre_in_world;
  const Eigen::Vector3d d = rig.Truth(3.7).markers[0].centre_in_world;
  EXPECT_GT((a - b).norm(), 0.01);
  EXPECT_EQ((c - d).norm(), 0.0);
  // Only the noise differs between two frames after the stop.
  const cv::Mat f1 = rig.RenderCamera(0, 2.0, 120), f2 = rig.RenderCamera(0, 3.0, 180);
  cv::Mat diff;
  cv::absdiff(f1, f2, diff);
  double max_diff;
  cv::minMaxLoc(diff.reshape(1), nullptr, &max_diff);
  EXPECT_LE(max_diff, 20);
}

// Pixel distance of the closest two markers of a truth in any camera.
double ClosestMarkersPx(const GroundTruth& gt) {
  double d = 1e9;
  for (size_t i = 0; i < gt.markers.size(); ++i)
    for (size_t j = i + 1; j < gt.markers.size(); ++j)
      for (size_t c = 0; c < gt.markers[i].views.size(); ++c)
        d = std::min(d, (gt.markers[i].views[c].pixel - gt.markers[j].views[c].pixel).norm());
  return d;
}

// In the image with a margin of 20 px, and not hidden.
bool WellInView(const MarkerView& v, const SyntheticRig& rig) {
  return v.visible && v.pixel.x() >= 20 && v.pixel.y() >= 20 &&
         v.pixel.x() <= rig.options().width - 21 && v.pixel.y() <= rig.options().height - 21;
}

TEST(SyntheticRig, LinearMarkerCrossesBothViewsAtItsSpeedAndParksOutOfView) {
  const double length = (kLagLineTo - kLagLineFrom).norm();
  for (double speed : {0.2, 1.0}) {
    SyntheticRig rig(SyntheticRigOptions{}, LinearMarkerScene(speed, /*gap_s=*/1.0));
    const double pass_s = length / speed;
    EXPECT_NEAR((rig.Truth(0).markers[0].centre_in_world - kLagLineFrom).norm(), 0, 1e-12);
    for (double t = 0; t < pass_s; t += 0.05) {
      const MarkerTruth m = rig.Truth(t).markers[0];
      EXPECT_NEAR((m.centre_in_world - kLagLineFrom).norm(), speed * t, 1e-9) << t;
      for (const MarkerView& v : m.views) EXPECT_TRUE(WellInView(v, rig)) << "t " << t;
    }
    for (double t : {pass_s + 0.01, pass_s + 0.99}) {
      const GroundTruth parked = rig.Truth(t);  // a range-for would not keep a temporary alive
      for (const MarkerView& v : parked.markers[0].views) EXPECT_FALSE(v.in_image) << t;
    }
    // The next pass starts over.
    EXPECT_NEAR((rig.Truth(pass_s + 1.0 + 0.1).markers[0].centre_in_world - kLagLineFrom).norm(),
                0.1 * speed, 1e-9);
  }
}

TEST(SyntheticRig, TurningBodyIsARegularTetrahedronSeenWholeAtEveryAngle) {
  const double rate = 90.0;  // deg/s: a full turn in 4 s
  SyntheticRig rig(SyntheticRigOptions{}, TurningBodyScene(rate));
  for (double t = 0; t < 4.0; t += 0.02) {
    const GroundTruth gt = rig.Truth(t);
    ASSERT_EQ(gt.markers.size(), 4u);
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const MarkerTruth& m : gt.markers) {
      centroid += m.centre_in_world / 4;
      for (const MarkerView& v : m.views) EXPECT_TRUE(WellInView(v, rig)) << m.name << " t " << t;
    }
    EXPECT_NEAR((centroid - Eigen::Vector3d(0, 0, 1.5)).norm(), 0, 1e-12);
    EXPECT_NEAR((gt.props[0].world_from_prop.translation - centroid).norm(), 0, 1e-12);
    for (size_t i = 0; i < 4; ++i)
      for (size_t j = i + 1; j < 4; ++j)
        EXPECT_NEAR((gt.markers[i].centre_in_world - gt.markers[j].centre_in_world).norm(), 0.16,
                    1e-12);
    // Never nearer than ~2 ball diameters in either image (no overlap).
    EXPECT_GT(ClosestMarkersPx(gt), 20.0) << "t " << t;
  }
  // It turns about kLagTurnAxis at the rate.
  const Eigen::Quaterniond q0 = rig.Truth(0).props[0].world_from_prop.rotation;
  const Eigen::Quaterniond q1 = rig.Truth(0.5).props[0].world_from_prop.rotation;
  const Eigen::AngleAxisd turn(q1 * q0.conjugate());
  EXPECT_NEAR(turn.angle(), rate * 0.5 * M_PI / 180, 1e-9);
  EXPECT_NEAR((turn.axis() - kLagTurnAxis).norm(), 0, 1e-9);
  EXPECT_NEAR((q0 * Eigen::Vector3d::UnitY() - kLagTurnAxis).norm(), 0, 1e-12);
  const GroundTruth still_0 = SyntheticRig(SyntheticRigOptions{}, StillBodyScene()).Truth(0);
  const GroundTruth still_9 = SyntheticRig(SyntheticRigOptions{}, StillBodyScene()).Truth(9);
  EXPECT_EQ(still_0.markers[2].centre_in_world, still_9.markers[2].centre_in_world);
}

TEST(SyntheticRig, StoppingMarkerStopsDeadOrComesBack) {
  const Eigen::Vector3d dir = (kLagLineTo - kLagLineFrom).normalized();
  SyntheticRig stop(SyntheticRigOptions{}, StoppingMarkerScene(0.5, 1.5, false));
  SyntheticRig back(SyntheticRigOptions{}, StoppingMarkerScene(0.5, 1.5, true));
  auto at = [](const SyntheticRig& rig, double t) {
    return rig.Truth(t).markers[0].centre_in_world;
  };
  for (const SyntheticRig* rig : {&stop, &back}) {
    EXPECT_NEAR((at(*rig, 1.0) - (kLagLineFrom + 0.5 * dir)).norm(), 0, 1e-12);
    EXPECT_NEAR((at(*rig, 1.5) - (kLagLineFrom + 0.75 * dir)).norm(), 0, 1e-12);
  }
  EXPECT_EQ(at(stop, 1.6), at(stop, 1.5));
  EXPECT_EQ(at(stop, 9.0), at(stop, 1.5));
  EXPECT_NEAR((at(back, 2.0) - (kLagLineFrom + 0.5 * dir)).norm(), 0, 1e-12);
  EXPECT_NEAR((at(back, 3.0) - kLagLineFrom).norm(), 0, 1e-12);
  EXPECT_EQ(at(back, 5.0), at(back, 3.0));
}

TEST(SyntheticRig, BarMarkersAreThirtyCentimetresApart) {
  for (const bool same : {true, false}) {
    SyntheticRig rig(SyntheticRigOptions{}, BarScene(same));
    for (int k = 0; k < 10; ++k) {
      const GroundTruth gt = rig.Truth(0.61 * k);
      ASSERT_EQ(gt.markers.size(), 2u);
      EXPECT_NEAR((gt.markers[0].centre_in_world - gt.markers[1].centre_in_world).norm(), 0.30,
                  1e-12);
      EXPECT_EQ(gt.markers[0].colour_bgr == gt.markers[1].colour_bgr, same);
      for (const auto& m : gt.markers)
        for (const auto& v : m.views) EXPECT_TRUE(v.in_image) << m.name << " t " << 0.61 * k;
    }
  }
}

TEST(SyntheticRig, EveryNamedScenarioRenders) {
  const Rig cams = MakeSyntheticCameras(SyntheticRigOptions{});
  for (const auto& name : SceneNames()) {
    Result<SyntheticScene> scene = SceneByName(name, cams);
    ASSERT_TRUE(scene.ok()) << name;
    EXPECT_EQ(scene->name, name);
    SyntheticRig rig(SyntheticRigOptions{}, *scene);
    EXPECT_EQ(rig.Render(0.25, 15).size(), 2u);
  }
  const Result<SyntheticScene> bad = SceneByName("nope", cams);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kNotFound);
  EXPECT_NE(bad.status().message().find("bar_same"), std::string::npos);
}

TEST(SyntheticRig, ChecksNameTheBadField) {
  SyntheticRigOptions o;
  o.width = 0;
  EXPECT_EQ(o.Check().message(), "synthetic.width: must be > 0");
  o = SyntheticRigOptions{};
  o.marker_supersampling = 0;
  EXPECT_NE(o.Check().message().find("synthetic.marker_supersampling"), std::string::npos);
  SyntheticScene s = DefaultScene();
  s.props[0].markers[1].radius_m = 0;
  EXPECT_EQ(s.Check(2).message(), "scene.props[0].markers[1].radius_m: must be > 0");
  s = OcclusionScene(1);
  EXPECT_NE(s.Check(1).message().find("scene.occluders[0].camera"), std::string::npos);
  const Result<SyntheticRig> r = SyntheticRig::Create(o, DefaultScene());
  EXPECT_FALSE(r.ok());
}

}  // namespace
}  // namespace cvbar
