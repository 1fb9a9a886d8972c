// cvbar-calib rig on corner-level scenes with exact truth (rig_scenes.h):
// three cameras of the synthetic rig with lens distortion, 20 placements of a
// 9x6 board of 4 cm squares seen by all, N(0, 0.1 px) corner noise. The rig
// is recovered, a warped board's bend is measured, outliers are rejected by
// name, OpenCV's stereo result is never better on the same corners, and the
// reported uncertainty matches the scatter of repeated runs.
#include "calib/rig_calibration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "server/sim/synthetic_rig.h"
#include "tests/calib/rig_scenes.h"

namespace cvbar {
namespace {

constexpr double kSquare = 0.04;
constexpr double kNoisePx = 0.1;

Rig TruthRig(int cameras) {
  SyntheticRigOptions o;
  o.camera_count = cameras;
  o.baseline_m = cameras == 2 ? 0.30 : 0.50;
  Rig rig = MakeSyntheticCameras(o);
  const double k1[] = {-0.2, -0.15, -0.1};
  for (size_t c = 0; c < rig.cameras.size(); ++c)
    rig.cameras[c].distortion << k1[c % 3], 0.05 - 0.01 * c, 0.001, -0.0008 * c, 0;
  return rig;
}

BoardSpec Board() { return BoardSpec{.square_m = kSquare}; }

RigCalibrationOptions Options() {
  RigCalibrationOptions o;
  o.images = "unused";
  o.out = "unused";
  o.board.square_m = kSquare;
  return o;
}

// camera c's pose in camera 0's frame, the rig frame of the result.
Rigid3d TruthCameraFromCamera0(const Rig& rig, size_t c) {
  return rig.cameras[c].camera_from_world * rig.cameras[0].camera_from_world.Inverse();
}

class RigCalibrationTest : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    rig3_ = new Rig(TruthRig(3));
    poses3_ = new std::vector<Rigid3d>(PosesSeenByAll(*rig3_, Board(), 20, 11));
    rig2_ = new Rig(TruthRig(2));
    poses2_ = new std::vector<Rigid3d>(PosesSeenByAll(*rig2_, Board(), 20, 12));
  }
  static void TearDownTestSuite() {
    delete rig3_;
    delete poses3_;
    delete rig2_;
    delete poses2_;
  }
  static Rig* rig3_;
  static std::vector<Rigid3d>* poses3_;
  static Rig* rig2_;
  static std::vector<Rigid3d>* poses2_;
};
Rig* RigCalibrationTest::rig3_ = nullptr;
std::vector<Rigid3d>* RigCalibrationTest::poses3_ = nullptr;
Rig* RigCalibrationTest::rig2_ = nullptr;
std::vector<Rigid3d>* RigCalibrationTest::poses2_ = nullptr;

TEST_F(RigCalibrationTest, RecoversAThreeCameraRig) {
  ASSERT_EQ(poses3_->size(), 20u);
  const RigViews views = CornerViews(*rig3_, Board(), *poses3_, kNoisePx, 1);
  Result<RigCalibration> c = CalibrateRig(views, Options());
  ASSERT_TRUE(c.ok()) << c.status().message();
  const BaResult& ba = c->ba;
  std::printf("rms %.4f px (start %.4f px), sigma %.4f px, warp %.4f/%.4f mm, %.2f s\n",
              ba.rms_after_px, ba.rms_before_px, ba.sigma_px, ba.warp.x * 1e3, ba.warp.y * 1e3,
              c->seconds[2]);
  EXPECT_LE(ba.rms_after_px, ba.rms_before_px);
  EXPECT_NEAR(ba.rms_after_px, kNoisePx, 0.2 * kNoisePx);
  EXPECT_TRUE(ba.rejected.empty()) << ba.rejected[0];
  EXPECT_EQ(ba.corners_rejected, 0);
  EXPECT_LT(std::abs(ba.warp.PeakM()), 1e-4);
  for (size_t k = 0; k < 3; ++k) {
    const CameraModel& truth = rig3_->cameras[k];
    const BaCamera& got = ba.cameras[k];
    EXPECT_NEAR(got.intrinsics(0) / truth.K(0, 0), 1.0, 0.002) << got.name;
    EXPECT_NEAR(got.intrinsics(1) / truth.K(1, 1), 1.0, 0.002) << got.name;
    EXPECT_NEAR(got.intrinsics(2), truth.K(0, 2), 1.0) << got.name;
    EXPECT_NEAR(got.intrinsics(3), truth.K(1, 2), 1.0) << got.name;
    const Rigid3d want = TruthCameraFromCamera0(*rig3_, k);
    const double centre_mm =
        (got.camera_from_rig.Inverse().translation - want.Inverse().translation).norm() * 1e3;
    const double angle_deg =
        got.camera_from_rig.rotation.angularDistance(want.rotation) * 180 / M_PI;
    std::printf("%s: fx %+.4f %%, cx %+.3f cy %+.3f px, centre %.3f mm, rotation %.4f deg\n",
                got.name.c_str(), 100 * (got.intrinsics(0) / truth.K(0, 0) - 1),
                got.intrinsics(2) - truth.K(0, 2), got.intrinsics(3) - truth.K(1, 2), centre_mm,
                angle_deg);
    EXPECT_LT(centre_mm, 1.0) << got.name;
    EXPECT_LT(angle_deg, 0.1) << got.name;
  }
  // The working points are seen by all three cameras and their uncertainty
  // grows with distance.
  ASSERT_EQ(c->working_points.size(), 3u);
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(c->working_points[k].cameras, 3);
    EXPECT_GT(c->working_points[k].RadiusMm(), 0);
    if (k > 0) {
      EXPECT_GT(c->working_points[k].RadiusMm(), c->working_points[k - 1].RadiusMm());
    }
    std::printf("1-sigma at %.1f m: %.4f mm (worst axis %.4f mm)\n", kWorkingDistancesM[k],
                c->working_points[k].RadiusMm(), c->working_points[k].WorstAxisMm());
  }
  const cv::Mat map = ProjectionUncertaintyMap(ba, 1, 1.5, 32);
  double lo = 0, hi = 0;
  cv::minMaxLoc(map, &lo, &hi);
  std::printf("projection 1-sigma of cam1 at 1.5 m: %.3f..%.3f px\n", lo, hi);
  // Best where the boards were, worse towards the corners no board reached.
  EXPECT_GT(lo, 0);
  EXPECT_LT(lo, 0.3);
  EXPECT_GT(hi, 2 * lo);
}

TEST_F(RigCalibrationTest, MeasuresTheBendOfAWarpedBoard) {
  // A print that bows 1.5 mm along x and 0.5 mm along y.
  const RigViews views = CornerViews(*rig2_, Board(), *poses2_, kNoisePx, 2, 0.0015, 0.0005);
  Result<RigCalibration> warped = CalibrateRig(views, Options());
  ASSERT_TRUE(warped.ok()) << warped.status().message();
  RigCalibrationOptions flat_options = Options();
  flat_options.ba.estimate_warp = false;
  Result<RigCalibration> flat = CalibrateRig(views, flat_options);
  ASSERT_TRUE(flat.ok()) << flat.status().message();
  std::printf("warp x %.3f mm y %.3f mm; rms %.4f px with the warp, %.4f px flat\n",
              warped->ba.warp.x * 1e3, warped->ba.warp.y * 1e3, warped->ba.rms_after_px,
              flat->ba.rms_after_px);
  EXPECT_NEAR(warped->ba.warp.x, 0.0015, 0.0002);
  EXPECT_NEAR(warped->ba.warp.y, 0.0005, 0.0002);
  EXPECT_NEAR(warped->ba.rms_after_px, kNoisePx, 0.2 * kNoisePx);
  EXPECT_GT(flat->ba.rms_after_px, 1.2 * warped->ba.rms_after_px);
}

TEST_F(RigCalibrationTest, NeverWorseThanOpenCvOnTheSameCorners) {
  for (uint64_t seed : {3, 4}) {
    const RigViews views = CornerViews(*rig2_, Board(), *poses2_, kNoisePx, seed);
    Result<RigCalibration> c = CalibrateRig(views, Options());
    ASSERT_TRUE(c.ok()) << c.status().message();
    std::printf("same corners: bundle adjustment %.5f px, cv::stereoCalibrate %.5f px\n",
                c->ba_rms_on_opencv_views_px, c->opencv_rms_px);
    ASSERT_GT(c->opencv_rms_px, 0);
    EXPECT_LE(c->ba_rms_on_opencv_views_px, c->opencv_rms_px + 1e-6);
  }
}

TEST_F(RigCalibrationTest, RejectsOutlierCornersAndAMisdetectedViewByName) {
  RigViews views = CornerViews(*rig3_, Board(), *poses3_, kNoisePx, 5);
  // Ten corners off by 5 px (the bundle adjustment drops the corners); one
  // view's corners jumbled by ~3 px (a misdetection: dropped whole).
  for (int k = 0; k < 10; ++k) views.sets[k][k % 3].corners[(7 * k) % 54] += cv::Point2f(4, -3);
  std::vector<cv::Point2f>& bad = views.sets[13][1].corners;
  for (size_t i = 0; i < bad.size(); ++i)
    bad[i] += cv::Point2f(i % 2 ? 2.5f : -2.5f, i % 3 ? 2.0f : -2.0f);
  Result<RigCalibration> c = CalibrateRig(views, Options());
  ASSERT_TRUE(c.ok()) << c.status().message();
  const BaResult& ba = c->ba;
  for (const std::string& r : c->rejected) std::printf("rejected %s\n", r.c_str());
  ASSERT_FALSE(c->rejected.empty());
  bool named = false;
  for (const std::string& r : c->rejected) named = named || r.rfind("cam1/view_13:", 0) == 0;
  EXPECT_TRUE(named);
  EXPECT_GE(ba.corners_rejected, 9);
  EXPECT_NEAR(ba.rms_after_px, kNoisePx, 0.25 * kNoisePx);
  for (size_t k = 0; k < 3; ++k)
    EXPECT_NEAR(ba.cameras[k].intrinsics(0) / rig3_->cameras[k].K(0, 0), 1.0, 0.002);
}

// Partial views (ChArUco's, or a board half out of the image) carry corner
// ids: a third of one camera's views keep only some columns, and the rig is
// still recovered with every corner used.
TEST_F(RigCalibrationTest, PartialViewsCountThroughTheirCornerIds) {
  RigViews views = CornerViews(*rig3_, Board(), *poses3_, kNoisePx, 8);
  size_t expected = 0;
  for (size_t k = 0; k < views.sets.size(); ++k) {
    for (size_t c = 0; c < 3; ++c) {
      BoardObservation& o = views.sets[k][c];
      if (k % 3 == c) {  // keep columns 3..8 only
        std::vector<cv::Point2f> kept;
        for (int id = 0; id < 54; ++id)
          if (id % 9 >= 3) {
            kept.push_back(o.corners[id]);
            o.ids.push_back(id);
          }
        o.corners = kept;
      }
      expected += o.corners.size();
    }
  }
  Result<RigCalibration> c = CalibrateRig(views, Options());
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(static_cast<size_t>(c->ba.corners_used), expected);
  EXPECT_NEAR(c->ba.rms_after_px, kNoisePx, 0.2 * kNoisePx);
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_NEAR(c->ba.cameras[k].intrinsics(0) / rig3_->cameras[k].K(0, 0), 1.0, 0.002);
    const Rigid3d want = TruthCameraFromCamera0(*rig3_, k);
    EXPECT_LT((c->ba.cameras[k].camera_from_rig.Inverse().translation - want.Inverse().translation)
                  .norm(),
              1e-3);
  }
}

// The covariance is honest: over repeated noisy calibrations, the actual
// scatter of a point triangulated at 1.5 m (its exact pixels, each run's
// cameras) matches the predicted 1-sigma radius within a factor of 1.5.
TEST_F(RigCalibrationTest, PredictedUncertaintyMatchesTheScatterOfRepeatedRuns) {
  constexpr int kRuns = 16;
  RigCalibrationOptions o = Options();
  const Rig& rig = *rig2_;
  // The point in camera 0's frame, the results' rig frame.
  std::vector<BaCamera> truth_cameras;
  for (const CameraModel& m : rig.cameras)
    truth_cameras.push_back({m.name, cv::Size(m.width, m.height), ToIntrinsics9(m.K, m.distortion),
                             m.camera_from_world * rig.cameras[0].camera_from_world.Inverse()});
  const Eigen::Vector3d point = WorkingPoint(truth_cameras, 1.5);
  std::vector<Eigen::Vector2d> pixels;
  for (const BaCamera& c : truth_cameras) {
    Eigen::Vector2d px;
    ASSERT_TRUE(CameraModelOf(c).Project(point, &px));
    pixels.push_back(px);
  }
  double predicted_sq = 0, actual_sq = 0;
  for (int run = 0; run < kRuns; ++run) {
    const RigViews views = CornerViews(rig, Board(), *poses2_, kNoisePx, 100 + run);
    Result<RigCalibration> c = CalibrateRig(views, o);
    ASSERT_TRUE(c.ok()) << c.status().message();
    Result<PointUncertainty> u = TriangulationUncertainty(c->ba, point);
    ASSERT_TRUE(u.ok()) << u.status().message();
    predicted_sq += u->covariance.trace();
    Result<Eigen::Vector3d> x = TriangulatePixels(c->ba.cameras, {0, 1}, pixels);
    ASSERT_TRUE(x.ok());
    actual_sq += (*x - point).squaredNorm();
  }
  const double predicted_mm = 1e3 * std::sqrt(predicted_sq / kRuns);
  const double actual_mm = 1e3 * std::sqrt(actual_sq / kRuns);
  std::printf("at 1.5 m over %d runs: predicted 1-sigma %.4f mm, actual RMS %.4f mm (ratio %.2f)\n",
              kRuns, predicted_mm, actual_mm, actual_mm / predicted_mm);
  EXPECT_GT(actual_mm / predicted_mm, 1 / 1.5);
  EXPECT_LT(actual_mm / predicted_mm, 1.5);
}

TEST_F(RigCalibrationTest, ACameraThatSharesNoViewIsNamed) {
  RigViews views = CornerViews(*rig3_, Board(), *poses3_, kNoisePx, 6);
  // "right" sees only sets the others do not.
  for (size_t k = 0; k < views.sets.size(); ++k) {
    if (k < 10)
      views.sets[k][2].corners.clear();
    else
      views.sets[k][0].corners.clear(), views.sets[k][1].corners.clear();
  }
  Result<RigCalibration> c = CalibrateRig(views, Options());
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().message(),
            views.cameras[2] + ": shares no board view with the other cameras");
  // Too few views for one camera.
  views = CornerViews(*rig3_, Board(), *poses3_, kNoisePx, 7);
  for (size_t k = 3; k < views.sets.size(); ++k) views.sets[k][1].corners.clear();
  c = CalibrateRig(views, Options());
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().message().rfind(views.cameras[1] + ": too few views", 0), 0u)
      << c.status().message();
}

}  // namespace
}  // namespace cvbar
