// Canvas calibration on the simulated projector rig against its exact
// geometry: map errors in projector px and mm, the usable area, the file's
// round trip and its bad-input errors, and the real cvbar-calib binary.
#include "calib/canvas_calibration.h"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "server/base/file_util.h"
#include "server/sim/canvas_rig.h"
#include "tests/integration/process_util.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

using cvbar::testing_util::TempDir;

// A small rig (2 x 384x288 projectors, 640x480 camera) so the whole suite
// stays fast; the full-size run is tests/calib/canvas_bench.cc.
CanvasRigOptions TestRig() {
  CanvasRigOptions o;
  o.camera_width = 640;
  o.camera_height = 480;
  o.projector_width = 384;
  o.projector_height = 288;
  return o;
}

struct Calibrated {
  std::unique_ptr<CanvasRig> rig;
  PatternSet set;
  std::vector<DecodedProjector> decoded;
  CanvasCalibration calibration;
};

// Rendered, decoded and calibrated once for every test.
const Calibrated& Shared() {
  static const Calibrated* c = [] {
    auto* out = new Calibrated;
    out->rig = std::make_unique<CanvasRig>(TestRig());
    out->set.width = 384;
    out->set.height = 288;
    const std::vector<cv::Mat> patterns = out->set.Images();
    std::vector<cv::Size> sizes;
    for (int p = 0; p < 2; ++p) {
      std::vector<cv::Mat> captures;
      for (size_t k = 0; k < patterns.size(); ++k)
        captures.push_back(out->rig->Render(p, patterns[k], 100 * p + k));
      out->decoded.push_back(DecodePatterns(captures, out->set));
      sizes.push_back(cv::Size(384, 288));
    }
    Result<CanvasCalibration> r =
        ComputeCanvasCalibration(out->rig->camera(), out->decoded, sizes, CanvasOptions{});
    CVBAR_CHECK(r.ok());
    out->calibration = *r;
    return out;
  }();
  return *c;
}

TEST(PatternSet, NamesAndImagesAgree) {
  PatternSet set;
  const std::vector<std::string> names = set.Names();
  const std::vector<cv::Mat> images = set.Images();
  ASSERT_EQ(names.size(), images.size());
  // 1024 / 8 = 128 stripes: 7 bits; 768 / 8 = 96: 7 bits; 4 phases each.
  EXPECT_EQ(names.size(), 2u + 2 * (2 * 7 + 4));
  EXPECT_EQ(names[2], "gray_col_00");
  EXPECT_EQ(names[3], "gray_col_00_inv");
  EXPECT_EQ(CaptureName(1, names.back()), "p1_phase_row_3.png");
  for (const cv::Mat& m : images) EXPECT_EQ(m.size(), cv::Size(1024, 768));
}

TEST(MaxRectangle, FindsTheLargestAllOnesRectangle) {
  cv::Mat m = cv::Mat::zeros(10, 12, CV_8U);
  m(cv::Rect(1, 1, 5, 8)).setTo(1);  // 40
  m(cv::Rect(4, 3, 8, 4)).setTo(1);  // joins into a 11 x 4 = 44 band
  m.at<uchar>(5, 7) = 0;             // breaks it: best becomes 5 x 8 = 40
  const cv::Rect r = MaxRectangle(m);
  EXPECT_EQ(r, cv::Rect(1, 1, 5, 8));
  m.at<uchar>(5, 7) = 1;
  EXPECT_EQ(MaxRectangle(m).area(), 44);
  EXPECT_EQ(MaxRectangle(cv::Mat::zeros(3, 3, CV_8U)).area(), 0);
}

TEST(CanvasCalibration, CanvasToProjectorMapWithinAFewHundredthsOfAPixel) {
  const Calibrated& c = Shared();
  const CanvasCalibration& k = c.calibration;
  for (int p = 0; p < 2; ++p) {
    const ProjectorCalibration& pc = k.projectors[p];
    double sum = 0, worst = 0;
    int n = 0, invalid = 0, unlit = 0;
    for (int r = 0; r < pc.canvas_to_projector.rows; ++r) {
      for (int col = 0; col < pc.canvas_to_projector.cols; ++col) {
        if (!pc.canvas_valid.at<uchar>(r, col)) {
          ++invalid;
          continue;
        }
        const cv::Point2d x = k.CellCentre(r, col);
        Eigen::Vector2d truth;
        if (!c.rig->ProjectorPixelAt(p, {x.x, x.y}, &truth)) {
          ++unlit;  // the truth says the projector misses this cell
          continue;
        }
        const cv::Vec2f uv = pc.canvas_to_projector.at<cv::Vec2f>(r, col);
        const double e2 = std::pow(uv[0] - truth.x(), 2) + std::pow(uv[1] - truth.y(), 2);
        sum += e2;
        worst = std::max(worst, std::sqrt(e2));
        ++n;
      }
    }
    const double rms = std::sqrt(sum / std::max(n, 1));
    std::printf(
        "projector %d: canvas->projector RMS %.4f px, worst %.3f px over %d cells (%d invalid)\n",
        p, rms, worst, n, invalid);
    EXPECT_GT(n, 1000);
    EXPECT_LE(rms, 0.1);    // the target is 0.3 px
    EXPECT_EQ(invalid, 0);  // the usable rectangle is lit by every projector
    EXPECT_LE(unlit, n / 200) << "cells of the usable area the projector does not reach";
  }
}

TEST(CanvasCalibration, UsableAreaWithinOnePercentOfTheTruth) {
  const Calibrated& c = Shared();
  // Truth: coverage of the plane as seen from the camera, from the exact
  // geometry, on a 2 mm grid, then its maximal rectangle.
  const double step = 0.002, gx0 = -1.1, gy1 = 0.85;
  const int cols = static_cast<int>(2.2 / step), rows = static_cast<int>(1.7 / step);
  cv::Mat all(rows, cols, CV_8U);
  const CameraModel& cam = c.rig->camera();
  for (int r = 0; r < rows; ++r)
    for (int col = 0; col < cols; ++col) {
      const double x = gx0 + (col + 0.5) * step, y = gy1 - (r + 0.5) * step;
      Eigen::Vector2d px, in_cam;
      bool ok = cam.Project({x, y, 0}, &in_cam) && in_cam.x() >= 0 && in_cam.y() >= 0 &&
                in_cam.x() <= cam.width - 1 && in_cam.y() <= cam.height - 1;
      for (int p = 0; p < 2 && ok; ++p) ok = c.rig->ProjectorPixelAt(p, {x, y}, &px);
      all.at<uchar>(r, col) = ok;
    }
  const cv::Rect t = MaxRectangle(all);
  const double true_area = t.area() * step * step;
  const double area = c.calibration.area_m2();
  std::printf("usable area %.4f m2 (%.3f x %.3f m), truth %.4f m2 (%.3f x %.3f m): %.3f %%\n", area,
              c.calibration.width_m(), c.calibration.height_m(), true_area, t.width * step,
              t.height * step, 100 * (area - true_area) / true_area);
  std::printf("calibrated x %.4f..%.4f y %.4f..%.4f; truth x %.4f..%.4f y %.4f..%.4f\n",
              c.calibration.x0, c.calibration.x1, c.calibration.y0, c.calibration.y1,
              gx0 + t.x * step, gx0 + t.br().x * step, gy1 - t.br().y * step, gy1 - t.y * step);
  EXPECT_GT(true_area, 0.5);
  EXPECT_LE(std::abs(area - true_area) / true_area, 0.01);
  // The same place, too: corners within 2 cm.
  EXPECT_NEAR(c.calibration.x0, gx0 + t.x * step, 0.02);
  EXPECT_NEAR(c.calibration.y1, gy1 - t.y * step, 0.02);
}

TEST(CanvasCalibration, ProjectorToCanvasMapWithinAMillimetre) {
  const Calibrated& c = Shared();
  for (int p = 0; p < 2; ++p) {
    const ProjectorCalibration& pc = c.calibration.projectors[p];
    double sum = 0;
    int n = 0;
    for (int v = 0; v < pc.height; v += 3)
      for (int u = 0; u < pc.width; u += 3) {
        if (!pc.projector_valid.at<uchar>(v, u)) continue;
        Eigen::Vector2d truth;
        if (!c.rig->PlanePointOfProjectorPixel(p, {double(u), double(v)}, &truth)) continue;
        const cv::Vec2f x = pc.projector_to_canvas.at<cv::Vec2f>(v, u);
        sum += std::pow(x[0] - truth.x(), 2) + std::pow(x[1] - truth.y(), 2);
        ++n;
      }
    const double rms_mm = 1000 * std::sqrt(sum / std::max(n, 1));
    std::printf("projector %d: projector->canvas RMS %.3f mm over %d pixels\n", p, rms_mm, n);
    EXPECT_GT(n, pc.width * pc.height / 9 / 2);
    EXPECT_LE(rms_mm, 0.5);
  }
}

TEST(CanvasCalibration, DropoutsAreFilledWithoutShrinkingTheArea) {
  // A 4 x 4 camera-pixel dropout (dust, a specular spot) in the middle of
  // projector 0's captures: the coverage closes over it, the wider fit fills
  // its cells, and the usable rectangle stays the same.
  const Calibrated& c = Shared();
  std::vector<DecodedProjector> decoded = c.decoded;
  decoded[0].valid = decoded[0].valid.clone();
  const cv::Rect hole(318, 238, 4, 4);
  decoded[0].valid(hole).setTo(0);
  Result<CanvasCalibration> r = ComputeCanvasCalibration(
      c.rig->camera(), decoded, {cv::Size(384, 288), cv::Size(384, 288)}, CanvasOptions{});
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_DOUBLE_EQ(r->area_m2(), c.calibration.area_m2());
  const ProjectorCalibration& pc = r->projectors[0];
  EXPECT_EQ(cv::countNonZero(pc.canvas_valid), pc.canvas_valid.rows * pc.canvas_valid.cols);
  // The cells over the hole: within the target of the truth.
  double worst = 0;
  int n = 0;
  for (int row = 0; row < pc.canvas_to_projector.rows; ++row)
    for (int col = 0; col < pc.canvas_to_projector.cols; ++col) {
      const cv::Point2d x = r->CellCentre(row, col);
      Eigen::Vector2d cam, truth;
      ASSERT_TRUE(c.rig->camera().Project({x.x, x.y, 0}, &cam));
      if (!hole.contains(cv::Point(static_cast<int>(std::lround(cam.x())),
                                   static_cast<int>(std::lround(cam.y())))))
        continue;
      ASSERT_TRUE(c.rig->ProjectorPixelAt(0, {x.x, x.y}, &truth));
      const cv::Vec2f uv = pc.canvas_to_projector.at<cv::Vec2f>(row, col);
      worst = std::max(worst, std::hypot(uv[0] - truth.x(), uv[1] - truth.y()));
      ++n;
    }
  std::printf("%d cells over the dropout, worst error %.3f px\n", n, worst);
  EXPECT_GT(n, 4);
  EXPECT_LE(worst, 0.3);
}

TEST(CanvasCalibration, FileRoundTripsAndRejectsBadData) {
  const Calibrated& c = Shared();
  TempDir dir;
  const std::string path = dir / "canvas.yml";
  ASSERT_TRUE(WriteCanvasCalibration(c.calibration, path).ok());
  Result<CanvasCalibration> back = LoadCanvasCalibration(path);
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_DOUBLE_EQ(back->x0, c.calibration.x0);
  EXPECT_DOUBLE_EQ(back->pixels_per_metre, c.calibration.pixels_per_metre);
  ASSERT_EQ(back->projectors.size(), 2u);
  EXPECT_EQ(cv::norm(back->projectors[1].canvas_to_projector,
                     c.calibration.projectors[1].canvas_to_projector, cv::NORM_INF),
            0.0);
  const std::string text = *ReadFile(path);

  auto expect_error = [&](const std::string& bad, const std::string& key) {
    const std::string p = dir / "bad.yml";
    std::ofstream(p, std::ios::binary) << bad;
    Result<CanvasCalibration> r = LoadCanvasCalibration(p);
    ASSERT_FALSE(r.ok()) << key;
    const std::string& m = r.status().message();
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    EXPECT_NE(m.find(p), std::string::npos) << m;
    EXPECT_NE(m.find(key), std::string::npos) << m;
  };
  // Truncated at 60 %: inside a map of one projector.
  expect_error(text.substr(0, text.size() * 6 / 10), "projector");
  // Wrong type: the valid mask declared as float.
  {
    std::string t = text;
    const size_t k = t.find("canvas_valid");
    const size_t dt = t.find("dt: u", k);
    t.replace(dt, 5, "dt: f");
    expect_error(t, "canvas_valid");
  }
  // Wrong size: grid_cols off by 10.
  {
    std::string t = text;
    const size_t k = t.find("grid_cols: ") + 11;
    const size_t e = t.find('\n', k);
    t.replace(k, e - k, std::to_string(std::stoi(t.substr(k, e - k)) + 10));
    expect_error(t, "grid_cols");
  }
  // A missing key.
  {
    std::string t = text;
    const size_t k = t.find("pixels_per_metre");
    t.replace(k, 16, "pixels_per_meter");
    expect_error(t, "pixels_per_metre");
  }
}

TEST(CanvasCalibration, MissingOrWrongSizedCaptureIsNamed) {
  const Calibrated& c = Shared();
  TempDir dir;
  const std::vector<std::string> names = c.set.Names();
  const cv::Mat img(480, 640, CV_8UC1, cv::Scalar(10));
  for (size_t k = 0; k < names.size(); ++k)
    if (k != 5) {
      ASSERT_TRUE(cv::imwrite(dir / CaptureName(0, names[k]), img));
    }
  Result<std::vector<cv::Mat>> r = LoadCaptures(dir.path(), 0, c.set, cv::Size(640, 480));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find(dir / CaptureName(0, names[5])), std::string::npos)
      << r.status().message();
  EXPECT_NE(r.status().message().find("missing"), std::string::npos);
  ASSERT_TRUE(cv::imwrite(dir / CaptureName(0, names[5]), cv::Mat(240, 320, CV_8UC1)));
  r = LoadCaptures(dir.path(), 0, c.set, cv::Size(640, 480));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().message(),
            dir / CaptureName(0, names[5]) + ": image is 320x240, the camera is 640x480");
}

TEST(CanvasCli, SimulatedRunWritesALoadableFileAndBadCapturesFailInOneLine) {
  TempDir d;
  const std::string bin = testing_util::BinDir() + "/cvbar-calib";
  const std::string caps = d / "caps", out = d / "canvas.yml", report = d / "canvas.png";
  testing_util::CommandResult r = testing_util::RunCommand(
      bin + " canvas --simulate --captures " + caps +
      " --projector-size 256x192 --sim-camera-size 480x360 --patterns-out " + (d / "patterns") +
      " --out " + out + " --report " + report);
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("canvas: decoding projector 1"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("usable area 1.3"), std::string::npos) << r.out;
  Result<CanvasCalibration> c = LoadCanvasCalibration(out);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(c->projectors.size(), 2u);
  EXPECT_EQ(c->projectors[0].projector_to_canvas.size(), cv::Size(256, 192));
  EXPECT_FALSE(cv::imread(report).empty());
  EXPECT_EQ(cv::imread(d / "patterns/gray_row_00_inv.png", cv::IMREAD_UNCHANGED).size(),
            cv::Size(256, 192));
  // The real-capture path on the same files, then with one missing: one
  // line naming it, exit 1, the old canvas.yml untouched.
  const std::string rig = caps + "/camera_rig.yaml";
  r = testing_util::RunCommand(bin + " canvas --captures " + caps + " --camera " + rig +
                               " --projector-size 256x192 --out " + (d / "real.yml"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_TRUE(LoadCanvasCalibration(d / "real.yml").ok());
  std::filesystem::remove(caps + "/p1_phase_col_2.png");
  const std::string before = *ReadFile(out);
  r = testing_util::RunCommand(bin + " canvas --captures " + caps + " --camera " + rig +
                               " --projector-size 256x192 --out " + out);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("cvbar-calib: " + caps +
                       "/p1_phase_col_2.png: missing capture of "
                       "pattern phase_col_2\n"),
            std::string::npos)
      << r.out;
  EXPECT_EQ(*ReadFile(out), before);
  // A camera of another resolution than the captures.
  Result<Rig> cam = LoadRig(rig);
  ASSERT_TRUE(cam.ok());
  cam->cameras[0].width = 640;
  cam->cameras[0].height = 480;
  ASSERT_TRUE(SaveRig(*cam, d / "other.yaml").ok());
  r = testing_util::RunCommand(bin + " canvas --captures " + caps + " --camera " +
                               (d / "other.yaml") + " --projector-size 256x192 --out " + out);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("p0_white.png: image is 480x360, the camera is 640x480"), std::string::npos)
      << r.out;
  // Usage error: exit 2.
  r = testing_util::RunCommand(bin + " canvas --captures " + caps + " --out " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.out, "cvbar-calib: --camera: required with real captures (see --help)\n");
}

TEST(CalibrateCanvas, StepsCountUpToTheTotalInStageOrderAndFalseCancels) {
  TempDir d;
  CanvasCommandOptions o;
  o.simulate = true;
  o.captures = d / "caps";
  o.projector_size = cv::Size(256, 192);
  o.sim_camera_size = cv::Size(480, 360);
  PatternSet set;
  set.width = 256;
  set.height = 192;
  const int patterns = static_cast<int>(set.Names().size());
  std::vector<int> seen;
  std::vector<std::string> stages;
  Result<CanvasRun> r = CalibrateCanvas(o, {}, [&](int step, int steps, const char* stage) {
    EXPECT_EQ(steps, 2 * patterns + 3 * 2);
    seen.push_back(step);
    if (stages.empty() || stages.back() != stage) stages.push_back(stage);
    return true;
  });
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_EQ(seen.size(), static_cast<size_t>(2 * patterns + 6));
  for (size_t i = 0; i < seen.size(); ++i) EXPECT_EQ(seen[i], static_cast<int>(i) + 1);
  EXPECT_EQ(stages, (std::vector<std::string>{"patterns", "decoding", "fitting", "maps"}));
  EXPECT_EQ(r->calibration.projectors.size(), 2u);
  EXPECT_EQ(r->camera.width, 480);
  EXPECT_EQ(r->camera_image.size(), cv::Size(480, 360));
  // The real-capture path counts 3 steps per projector; false at the
  // fitting stage stops it there, and RunCanvasCalibration writes no file.
  o.simulate = false;
  o.camera = o.captures + "/camera_rig.yaml";
  o.out = d / "canvas.yml";
  int calls = 0;
  Result<CanvasCalibration> c =
      RunCanvasCalibration(o, {}, [&](int step, int steps, const char* stage) {
        ++calls;
        EXPECT_EQ(step, calls);
        EXPECT_EQ(steps, 6);
        return std::string(stage) != "fitting";
      });
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kCancelled);
  EXPECT_EQ(calls, 3);
  EXPECT_FALSE(std::filesystem::exists(o.out));
}

}  // namespace
}  // namespace cvbar
