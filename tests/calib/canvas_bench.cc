// Canvas calibration of the full simulated rig: two 1024x768 projectors
// filmed by a 1280x960 camera (the target: under 30 s).
//
//   build/bench/canvas_bench
//
// The captures are rendered once (not timed); each iteration decodes the 76
// captures, fits the maps, inverts them and writes canvas.yml (atomic,
// validated by reading it back). Counters: decode_s, maps_s, write_s (wall,
// one iteration), rms_px (canvas -> projector against the sim's truth, both
// projectors), area_err_pct (usable area against the truth on a 2 mm grid),
// p2c_mm (projector -> canvas RMS).
#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "calib/canvas_calibration.h"
#include "server/sim/canvas_rig.h"

namespace cvbar {
namespace {

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void BM_CanvasCalibration2x1024x768(benchmark::State& state) {
  CanvasRigOptions ro;  // 1280x960 camera, 2 x 1024x768 projectors
  const auto t_sim = std::chrono::steady_clock::now();
  CanvasRig rig(ro);
  PatternSet set;
  const std::vector<cv::Mat> patterns = set.Images();
  std::vector<std::vector<cv::Mat>> captures(2);
  for (int p = 0; p < 2; ++p)
    for (size_t k = 0; k < patterns.size(); ++k)
      captures[p].push_back(rig.Render(p, patterns[k], 1000 * p + k + 1));
  const double sim_s = Seconds(t_sim);
  const std::string path = std::filesystem::temp_directory_path() / "cvbar_canvas_bench.yml";
  CanvasCalibration c;
  double decode_s = 0, maps_s = 0, write_s = 0;
  for (auto _ : state) {
    auto t0 = std::chrono::steady_clock::now();
    std::vector<DecodedProjector> decoded;
    for (int p = 0; p < 2; ++p) decoded.push_back(DecodePatterns(captures[p], set));
    decode_s = Seconds(t0);
    t0 = std::chrono::steady_clock::now();
    Result<CanvasCalibration> r = ComputeCanvasCalibration(
        rig.camera(), decoded, {cv::Size(1024, 768), cv::Size(1024, 768)}, CanvasOptions{});
    maps_s = Seconds(t0);
    if (!r.ok()) {
      state.SkipWithError(r.status().message().c_str());
      return;
    }
    c = *r;
    t0 = std::chrono::steady_clock::now();
    if (Status s = WriteCanvasCalibration(c, path); !s.ok()) {
      state.SkipWithError(s.message().c_str());
      return;
    }
    write_s = Seconds(t0);
  }
  // Accuracy against the truth.
  double sum = 0;
  int n = 0;
  for (int p = 0; p < 2; ++p) {
    const ProjectorCalibration& pc = c.projectors[p];
    for (int r = 0; r < pc.canvas_to_projector.rows; ++r)
      for (int col = 0; col < pc.canvas_to_projector.cols; ++col) {
        Eigen::Vector2d truth;
        const cv::Point2d x = c.CellCentre(r, col);
        if (!pc.canvas_valid.at<uchar>(r, col) || !rig.ProjectorPixelAt(p, {x.x, x.y}, &truth))
          continue;
        const cv::Vec2f uv = pc.canvas_to_projector.at<cv::Vec2f>(r, col);
        sum += std::pow(uv[0] - truth.x(), 2) + std::pow(uv[1] - truth.y(), 2);
        ++n;
      }
  }
  double sum_mm = 0;
  int m = 0;
  for (int p = 0; p < 2; ++p) {
    const ProjectorCalibration& pc = c.projectors[p];
    for (int v = 0; v < pc.height; v += 4)
      for (int u = 0; u < pc.width; u += 4) {
        Eigen::Vector2d truth;
        if (!pc.projector_valid.at<uchar>(v, u) ||
            !rig.PlanePointOfProjectorPixel(p, {double(u), double(v)}, &truth))
          continue;
        const cv::Vec2f x = pc.projector_to_canvas.at<cv::Vec2f>(v, u);
        sum_mm += std::pow(x[0] - truth.x(), 2) + std::pow(x[1] - truth.y(), 2);
        ++m;
      }
  }
  const double step = 0.002, gx0 = -1.1, gy1 = 0.85;
  cv::Mat all(static_cast<int>(1.7 / step), static_cast<int>(2.2 / step), CV_8U);
  for (int r = 0; r < all.rows; ++r)
    for (int col = 0; col < all.cols; ++col) {
      const double x = gx0 + (col + 0.5) * step, y = gy1 - (r + 0.5) * step;
      Eigen::Vector2d px, cam;
      bool ok = rig.camera().Project({x, y, 0}, &cam) && cam.x() >= 0 && cam.y() >= 0 &&
                cam.x() <= ro.camera_width - 1 && cam.y() <= ro.camera_height - 1;
      for (int p = 0; p < 2 && ok; ++p) ok = rig.ProjectorPixelAt(p, {x, y}, &px);
      all.at<uchar>(r, col) = ok;
    }
  const double true_area = MaxRectangle(all).area() * step * step;
  state.counters["sim_s"] = sim_s;
  state.counters["decode_s"] = decode_s;
  state.counters["maps_s"] = maps_s;
  state.counters["write_s"] = write_s;
  state.counters["total_s"] = decode_s + maps_s + write_s;
  state.counters["rms_px"] = std::sqrt(sum / std::max(n, 1));
  state.counters["p2c_mm"] = 1000 * std::sqrt(sum_mm / std::max(m, 1));
  state.counters["area_err_pct"] = 100 * (c.area_m2() - true_area) / true_area;
  state.counters["file_MB"] = std::filesystem::file_size(path) / 1e6;
  std::filesystem::remove(path);
}
BENCHMARK(BM_CanvasCalibration2x1024x768)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace
}  // namespace cvbar

BENCHMARK_MAIN();
