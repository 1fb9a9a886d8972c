// Calibration accuracy and time on rendered board views with exact truth, as
// scripts/bench prints it (figures, not pass/fail; the tests assert the
// targets): the synthetic rig's pair with lens distortion, 20 views of a 9x6
// board of 4 cm squares, noise 2 grey levels, blur 0.7 px.
//   cvbar-calib stereo (OpenCV, with the joint refinement) and cvbar-calib
//   rig (Ceres bundle adjustment) on the same PNGs: time, focal, principal
//   point, baseline, rotation, RMS; the seed's Table-3 distances; the rig's
//   1-sigma uncertainty.
// It also writes the detected corners as mrcal's corners.vnl and the truth
// beside them (argv[1], default /tmp/cvbar-bench-calib), so scripts/bench
// can run mrcal-calibrate-cameras on exactly the same corners.
// With argv[2], a folder with left/ and right/ photographs of a real 9x6
// board (OpenCV's sample pairs, from Debian's opencv-doc), it also
// calibrates those: RMS, OpenCV's RMS on the same corners, and Table 3 in
// percent (the square size of those photos is not known).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "calib/rig_calibration.h"
#include "calib/stereo_calibration.h"
#include "server/sim/synthetic_rig.h"
#include "tests/calib/rig_scenes.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr double kSquare = 0.04;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

void PrintCamera(const char* what, const Eigen::Matrix3d& K, const CameraModel& truth) {
  std::printf("  %-6s fx %+.4f %%  fy %+.4f %%  cx %+.3f px  cy %+.3f px\n", what,
              100 * (K(0, 0) / truth.K(0, 0) - 1), 100 * (K(1, 1) / truth.K(1, 1) - 1),
              K(0, 2) - truth.K(0, 2), K(1, 2) - truth.K(1, 2));
}

void PrintPair(const Rigid3d& got, const Rigid3d& want) {
  std::printf("  baseline %+.4f %%  rotation %.4f deg\n",
              100 * (got.translation.norm() / want.translation.norm() - 1),
              got.rotation.angularDistance(want.rotation) * 180 / M_PI);
}

// The seed's Table 3: corners 6 squares apart along each board row,
// triangulated by the calibrated pair in every view; mean error and sd, mm.
void PrintTable3(const std::vector<BaCamera>& cameras, const RigViews& views,
                 double square_m = kSquare) {
  double sum = 0, sq = 0;
  int n = 0;
  for (const auto& set : views.sets) {
    if (set[0].corners.empty() || set[1].corners.empty()) continue;
    for (int row = 0; row < 6; ++row) {
      Eigen::Vector3d p[2];
      for (int k = 0; k < 2; ++k) {
        const int id = row * 9 + 6 * k;
        const cv::Point2f a = set[0].corners[id], b = set[1].corners[id];
        p[k] = TriangulatePixels(cameras, {0, 1}, {{a.x, a.y}, {b.x, b.y}}).value();
      }
      const double err = ((p[1] - p[0]).norm() - 6 * square_m) * 1e3;
      sum += err;
      sq += err * err;
      ++n;
    }
  }
  const double mean = sum / n, sd = std::sqrt(std::max(0.0, sq / n - mean * mean));
  std::printf("  Table 3 (%d distances of 240 mm): mean error %+.4f mm (%+.4f %%), sd %.4f mm\n", n,
              mean, 100 * mean / 240, sd);
}

// Real photographs: the same two calibrations, figures only.
int Real(const std::string& folder) {
  BoardSpec board;
  board.square_m = 0.025;  // nominal: lengths below scale with it, ratios do not
  RigCalibrationOptions o;
  o.images = folder;
  o.board = board;
  o.out = "unused";
  Result<RigViews> views = LoadRigViews(folder, board);
  if (!views.ok()) {
    std::fprintf(stderr, "real: %s\n", views.status().message().c_str());
    return 1;
  }
  const auto t0 = Clock::now();
  Result<RigCalibration> c = CalibrateRig(*views, o);
  if (!c.ok()) {
    std::fprintf(stderr, "real: %s\n", c.status().message().c_str());
    return 1;
  }
  const BaResult& ba = c->ba;
  std::printf(
      "real pairs %s: %zu sets, calibration %.2f s, rms %.4f px (start %.4f px), %d "
      "outlier corners, %zu views rejected\n",
      folder.c_str(), views->sets.size(), Since(t0), ba.rms_after_px, ba.rms_before_px,
      ba.corners_rejected, c->rejected.size());
  std::printf("  same corners: bundle adjustment %.5f px, cv::stereoCalibrate %.5f px\n",
              c->ba_rms_on_opencv_views_px, c->opencv_rms_px);
  std::printf("  board warp %.4f (x) %.4f (y) squares\n", ba.warp.x / board.square_m,
              ba.warp.y / board.square_m);
  PrintTable3(ba.cameras, *views, board.square_m);
  (void)WriteRigReport(*c, folder + "/../real_report.png");
  return 0;
}

int Main(const std::string& dir) {
  fs::remove_all(dir);
  fs::create_directories(dir + "/views/left");
  fs::create_directories(dir + "/views/right");
  Rig rig = MakeSyntheticCameras(SyntheticRigOptions{});
  rig.cameras[0].distortion << -0.2, 0.05, 0.001, -0.001, 0;
  rig.cameras[1].distortion << -0.15, 0.03, -0.0008, 0.0005, 0;
  const BoardSpec board{.square_m = kSquare};
  BoardRenderOptions ro;
  ro.noise_sigma = 2;
  ro.blur_sigma_px = 0.7;
  const std::vector<Rigid3d> poses = PosesSeenByAll(rig, board, 20, 77);
  for (size_t v = 0; v < poses.size(); ++v) {
    for (int c = 0; c < 2; ++c) {
      const BoardRenderer r(rig.cameras[c], board, ro);
      char name[64];
      std::snprintf(name, sizeof name, "/views/%s/view_%02zu.png", c == 0 ? "left" : "right", v);
      cv::imwrite(dir + name,
                  r.Render(rig.cameras[c].camera_from_world * poses[v], 1000 * c + v).image);
    }
  }
  const Rigid3d want =
      rig.cameras[1].camera_from_world * rig.cameras[0].camera_from_world.Inverse();

  std::printf("20 rendered pairs, 640x480, f 600 px, 0.30 m baseline, 4 cm squares\n");
  StereoCalibrationOptions so;
  so.left = dir + "/views/left/*.png";
  so.right = dir + "/views/right/*.png";
  so.board = board;
  so.out = dir + "/stereo.yml";
  auto t0 = Clock::now();
  Result<StereoCalibration> stereo = RunStereoCalibration(so);
  const double stereo_s = Since(t0);
  if (!stereo.ok()) {
    std::fprintf(stderr, "stereo: %s\n", stereo.status().message().c_str());
    return 1;
  }
  std::printf("cvbar-calib stereo (OpenCV, joint refinement %s): %.2f s, rms %.4f px\n",
              stereo->refined ? "kept" : "not kept", stereo_s, stereo->rms);
  Eigen::Matrix3d K1, K2, R;
  Eigen::Vector3d T;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      K1(i, j) = stereo->K1.at<double>(i, j);
      K2(i, j) = stereo->K2.at<double>(i, j);
      R(i, j) = stereo->R.at<double>(i, j);
    }
    T(i) = stereo->T.at<double>(i);
  }
  PrintCamera("left", K1, rig.cameras[0]);
  PrintCamera("right", K2, rig.cameras[1]);
  PrintPair(Rigid3d::FromMatrix(R, T), want);

  RigCalibrationOptions ro2;
  ro2.images = dir + "/views";
  ro2.board = board;
  ro2.out = dir + "/rig.yaml";
  t0 = Clock::now();
  Result<RigViews> views = LoadRigViews(ro2.images, board);
  const double detect_s = Since(t0);
  if (!views.ok()) return 1;
  t0 = Clock::now();
  Result<RigCalibration> c = CalibrateRig(*views, ro2);
  const double rig_s = Since(t0);
  if (!c.ok()) {
    std::fprintf(stderr, "rig: %s\n", c.status().message().c_str());
    return 1;
  }
  const BaResult& ba = c->ba;
  std::printf(
      "cvbar-calib rig (Ceres): detection %.2f s, calibration %.2f s (bundle adjustment %.2f s), "
      "rms %.4f px (start %.4f px)\n",
      detect_s, rig_s, c->seconds[1], ba.rms_after_px, ba.rms_before_px);
  std::printf("  same corners: bundle adjustment %.5f px, cv::stereoCalibrate %.5f px\n",
              c->ba_rms_on_opencv_views_px, c->opencv_rms_px);
  PrintCamera("left", CameraMatrixOf(ba.cameras[0].intrinsics), rig.cameras[0]);
  PrintCamera("right", CameraMatrixOf(ba.cameras[1].intrinsics), rig.cameras[1]);
  PrintPair(ba.cameras[1].camera_from_rig, want);
  std::printf("  board warp %.4f mm (x) %.4f mm (y)\n", ba.warp.x * 1e3, ba.warp.y * 1e3);
  PrintTable3(ba.cameras, *views);
  for (size_t k = 0; k < c->working_points.size(); ++k)
    std::printf("  triangulation 1-sigma at %.1f m: %.3f mm (worst axis %.3f mm)\n",
                kWorkingDistancesM[k], c->working_points[k].RadiusMm(),
                c->working_points[k].WorstAxisMm());
  (void)WriteRigReport(*c, dir + "/rig_report.png");
  std::printf("  report: %s/rig_report.png\n", dir.c_str());

  // mrcal's inputs: the same corners, one line per corner.
  std::ofstream vnl(dir + "/corners.vnl");
  vnl << "# filename x y level\n";
  for (size_t k = 0; k < views->sets.size(); ++k)
    for (int cam = 0; cam < 2; ++cam) {
      char name[32];
      std::snprintf(name, sizeof name, "cam%d-%02zu.png", cam, k);
      for (const cv::Point2f& p : views->sets[k][cam].corners)
        vnl << name << ' ' << p.x << ' ' << p.y << " 0\n";
    }
  std::ofstream truth(dir + "/truth.txt");
  for (int cam = 0; cam < 2; ++cam)
    truth << rig.cameras[cam].K(0, 0) << ' ' << rig.cameras[cam].K(1, 1) << ' '
          << rig.cameras[cam].K(0, 2) << ' ' << rig.cameras[cam].K(1, 2) << '\n';
  truth << want.translation.norm() << '\n';
  return 0;
}

}  // namespace
}  // namespace cvbar

int main(int argc, char** argv) {
  const int rc = cvbar::Main(argc > 1 ? argv[1] : "/tmp/cvbar-bench-calib");
  if (rc != 0 || argc < 3) return rc;
  return cvbar::Real(argv[2]);
}
