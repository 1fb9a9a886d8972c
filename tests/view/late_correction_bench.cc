// How far the late pose correction (client/view/late_correction.h) brings a
// frame back onto the viewer: a plain program that prints one table per
// render time, no Google Benchmark (the figures are errors, not times).
//
//   build/bench/late_correction_bench [RENDER_MS ...] [--present-ms 8]
//       [--tracker-hz 60] [--pose-latency-ms 10] [--speed 0.6] [--seconds 4]
//   (default render times: 160 ms, the lavapipe stereo frame, and 10 ms, a GPU)
//
// Model. The head follows the renderer's orbit (OrbitHeadAtFrame), re-timed
// so that its MEAN speed is --speed; eyes at head +- ipd/2 along world x
// (render_app's --ipd default). The tracker captures at --tracker-hz; the
// pose of capture t_k (exact position and velocity: the tracker's own error
// and lag are filter_lag_bench's) reaches the renderer --pose-latency-ms
// later, and is predicted as client/render/pose_input.h does
// (ViewerFromFrame, horizon clamped to [0, max_horizon_s = 0.1 s]). A frame
// starts at t_s for display at t_d = t_s + render + present, its eyes E0
// the newest pose at t_s predicted to t_d. Without correction the image
// shows E0's view; with it, at the warp (t_w = t_s + render) the newest
// pose is predicted to t_d again (E1) and the warp samples the image at
// LateCorrection(E0, E1, d).Apply(c1).
//
// Error: on the canvas, between where a point appears for the true eye at
// t_d and where the shown image puts it, mm, over both eyes, frame starts
// every ~1 ms for --seconds, and a 5 x 5 grid over the volume's cross-section
// at its front, centre and back. The volume is render_app's default (Colin27
// ch2.nii.gz: 181 x 217 x 181 voxels of 1 mm, anterior towards the viewer,
// default VolumePlacement: centred on the canvas, half in front), the canvas
// render_app's default 0.4 x 0.3 m.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "client/render/pose_input.h"
#include "client/view/head_path.h"
#include "client/view/late_correction.h"
#include "client/volume/volume_placement.h"

namespace cvbar {
namespace {

struct Args {
  std::vector<double> render_ms;
  double present_ms = 8;  // warp, scan-out: half a 60 Hz refresh
  double tracker_hz = 60;
  double pose_latency_ms = 10;  // capture (mid-exposure) -> pose at the renderer
  double speed_mps = 0.6;       // mean speed along the orbit
  double seconds = 4;
};

// The default render_app placement of Colin27 (ch2.nii.gz's header: dims
// 181 217 181, pixdim 1 mm, sform the identity rotation).
VolumeInfo Colin27() {
  VolumeInfo info;
  info.dims = {181, 217, 181};
  info.spacing_m = Eigen::Vector3d::Constant(0.001);
  info.anatomical = true;
  info.name = "Colin27 ch2";
  return info;
}

// The head path in time: the orbit at a constant frame rate chosen so the
// mean speed is speed_mps. Velocity by central difference.
class HeadPath {
 public:
  explicit HeadPath(double speed_mps) {
    constexpr int kSteps = 24000;
    double length = 0, peak = 0;
    for (int i = 0; i < kSteps; ++i) {
      const double f = double(kOrbitPeriodFrames) * i / kSteps;
      const double step =
          (OrbitHeadAtFrame(f + double(kOrbitPeriodFrames) / kSteps) - OrbitHeadAtFrame(f)).norm();
      length += step;
      peak = std::max(peak, step);
    }
    period_s_ = length / speed_mps;
    frames_per_s_ = kOrbitPeriodFrames / period_s_;
    peak_mps_ = peak * kSteps / period_s_;
    length_m_ = length;
  }
  Eigen::Vector3d At(double t) const { return OrbitHeadAtFrame(t * frames_per_s_); }
  Eigen::Vector3d Velocity(double t) const {
    constexpr double kDt = 1e-5;
    return (At(t + kDt) - At(t - kDt)) / (2 * kDt);
  }
  double period_s() const { return period_s_; }
  double peak_mps() const { return peak_mps_; }
  double length_m() const { return length_m_; }

 private:
  double period_s_ = 1, frames_per_s_ = 240, peak_mps_ = 0, length_m_ = 0;
};

// The eyes the renderer has at `now` for display time t_display: the newest
// capture it has, predicted as StreamPoseInput::Sample does.
std::pair<Eigen::Vector3d, Eigen::Vector3d> PredictedEyes(const HeadPath& path, const Args& a,
                                                          const PoseInputOptions& pi, double now,
                                                          double t_display) {
  const double k = std::floor((now - a.pose_latency_ms * 1e-3) * a.tracker_hz);
  const double t_capture = k / a.tracker_hz;
  PoseFrame frame;
  frame.t_capture_ns = std::llround(t_capture * 1e9);
  ObjectPose head;
  head.name = pi.object;
  head.world_from_object.translation = path.At(t_capture);
  head.velocity_in_world = path.Velocity(t_capture);
  head.tracked = true;
  frame.objects.push_back(head);
  const double horizon = std::clamp(t_display - t_capture, 0.0, pi.max_horizon_s);
  Result<ViewerPose> v = ViewerFromFrame(frame, pi, horizon);
  if (!v.ok()) {
    std::fprintf(stderr, "late_correction_bench: %s\n", v.status().ToString().c_str());
    std::exit(1);
  }
  return {v->left_eye_in_world, v->right_eye_in_world};
}

double Percentile(std::vector<double>* v, double p) {
  if (v->empty()) return std::nan("");
  // Nearest rank: the smallest value with at least p of them at or below it.
  const size_t rank = size_t(std::ceil(p * v->size()));
  const size_t i = std::min(v->size() - 1, rank > 0 ? rank - 1 : 0);
  std::nth_element(v->begin(), v->begin() + i, v->end());
  return (*v)[i];
}

struct Depth {
  const char* name;
  double z;
};

void RunOne(const Args& a, double render_ms, const HeadPath& path, const CanvasGeometry& canvas,
            const Eigen::Vector3d& box_min, const Eigen::Vector3d& box_max) {
  const PoseInputOptions pi;  // --ipd and the horizon as cvbar-render's defaults
  const std::vector<Depth> depths = {
      {"front", box_max.z()}, {"centre", 0.5 * (box_min.z() + box_max.z())}, {"back", box_min.z()}};
  const int kModes = 1 + int(depths.size());  // none, then corrected at each depth
  // errors[point depth][mode]; the last point depth row pools all.
  std::vector<std::vector<std::vector<double>>> errors(depths.size() + 1,
                                                       std::vector<std::vector<double>>(kModes));
  std::vector<double> eye_err_none, eye_err_corr;
  const double render_s = render_ms * 1e-3, present_s = a.present_ms * 1e-3;
  constexpr double kStep = 1.0 / 997;  // frame starts, not locked to the camera
  constexpr int kGrid = 5;
  for (double ts = 1.0; ts < 1.0 + a.seconds; ts += kStep) {
    const double td = ts + render_s + present_s, tw = ts + render_s;
    const auto e0 = PredictedEyes(path, a, pi, ts, td);
    const auto e1 = PredictedEyes(path, a, pi, tw, td);
    const auto truth = EyePositions(path.At(td), Eigen::Quaterniond::Identity(), pi.ipd_m);
    for (int eye = 0; eye < 2; ++eye) {
      const Eigen::Vector3d& E0 = eye ? e0.second : e0.first;
      const Eigen::Vector3d& E1 = eye ? e1.second : e1.first;
      const Eigen::Vector3d& Et = eye ? truth.second : truth.first;
      eye_err_none.push_back((E0 - Et).norm() * 1e3);
      eye_err_corr.push_back((E1 - Et).norm() * 1e3);
      std::vector<CanvasSimilarity> shown_from_rendered;  // c0 -> c1 per correction depth
      for (const Depth& d : depths)
        shown_from_rendered.push_back(LateCorrection(canvas, E0, E1, d.z).Inverse());
      for (size_t di = 0; di < depths.size(); ++di) {
        for (int gy = 0; gy < kGrid; ++gy) {
          for (int gx = 0; gx < kGrid; ++gx) {
            const Eigen::Vector3d p(box_min.x() + (box_max.x() - box_min.x()) * gx / (kGrid - 1),
                                    box_min.y() + (box_max.y() - box_min.y()) * gy / (kGrid - 1),
                                    depths[di].z);
            const Eigen::Vector2d want = ProjectToCanvas(canvas, Et, p);
            const Eigen::Vector2d c0 = ProjectToCanvas(canvas, E0, p);
            for (int m = 0; m < kModes; ++m) {
              const Eigen::Vector2d shown = m == 0 ? c0 : shown_from_rendered[m - 1].Apply(c0);
              const double e = (shown - want).norm() * 1e3;
              errors[di][m].push_back(e);
              errors.back()[m].push_back(e);
            }
          }
        }
      }
    }
  }
  std::printf("\nrender %.0f ms + present %.0f ms (display %.0f ms after the render starts)\n",
              render_ms, a.present_ms, render_ms + a.present_ms);
  std::printf(
      "  eye position error [mm] p50 / p99: uncorrected %.2f / %.2f, at the warp %.2f / "
      "%.2f\n",
      Percentile(&eye_err_none, 0.5), Percentile(&eye_err_none, 0.99),
      Percentile(&eye_err_corr, 0.5), Percentile(&eye_err_corr, 0.99));
  std::printf("  on-canvas error [mm], p50 / p99\n");
  std::printf("  %-16s %15s", "points at", "uncorrected");
  for (const Depth& d : depths) {
    char h[32];
    std::snprintf(h, sizeof h, "corr %s", d.name);
    std::printf(" %15s", h);
  }
  std::printf("  best\n");
  for (size_t di = 0; di <= depths.size(); ++di) {
    char label[32];
    if (di < depths.size()) {
      std::snprintf(label, sizeof label, "%s %+.4f m", depths[di].name, depths[di].z);
    } else {
      std::snprintf(label, sizeof label, "all");
    }
    std::printf("  %-16s", label);
    std::vector<double> p99(kModes);
    for (int m = 0; m < kModes; ++m) {
      const double p50 = Percentile(&errors[di][m], 0.5);
      p99[m] = Percentile(&errors[di][m], 0.99);
      char cell[32];
      std::snprintf(cell, sizeof cell, "%.2f / %.2f", p50, p99[m]);
      std::printf(" %15s", cell);
    }
    // Every mode within 1 um of the smallest p99 ("uncorrected = centre":
    // a correction at the canvas plane is the identity).
    const double best_p99 = *std::min_element(p99.begin(), p99.end());
    std::string best;
    for (int m = 0; m < kModes; ++m) {
      if (p99[m] > best_p99 + 1e-3) continue;
      if (!best.empty()) best += " = ";
      best += m == 0 ? "uncorrected" : depths[m - 1].name;
    }
    std::printf("  %s\n", best.c_str());
  }
}

bool ParseDouble(const char* s, double* out) {
  char* end = nullptr;
  *out = std::strtod(s, &end);
  return end != s && *end == '\0' && std::isfinite(*out);
}

int Main(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    double v = 0;
    auto value = [&](double* out, double lo, double hi) {
      if (i + 1 >= argc || !ParseDouble(argv[++i], out) || *out < lo || *out > hi) {
        std::fprintf(stderr, "late_correction_bench: %s: need a number in [%g, %g]\n", arg.c_str(),
                     lo, hi);
        std::exit(2);
      }
    };
    if (arg == "--present-ms") {
      value(&a.present_ms, 0, 1000);
    } else if (arg == "--tracker-hz") {
      value(&a.tracker_hz, 1, 10000);
    } else if (arg == "--pose-latency-ms") {
      value(&a.pose_latency_ms, 0, 1000);
    } else if (arg == "--speed") {
      value(&a.speed_mps, 0.001, 10);
    } else if (arg == "--seconds") {
      value(&a.seconds, 0.01, 60);
    } else if (ParseDouble(argv[i], &v) && v >= 0 && v <= 10000) {
      a.render_ms.push_back(v);
    } else {
      std::fprintf(stderr,
                   "usage: late_correction_bench [RENDER_MS ...] [--present-ms MS] "
                   "[--tracker-hz HZ] [--pose-latency-ms MS] [--speed M/S] [--seconds S]\n");
      return 2;
    }
  }
  if (a.render_ms.empty()) a.render_ms = {160, 10};

  const CanvasGeometry canvas = CanvasGeometry::Centered(0.4, 0.3);
  const VolumeInfo info = Colin27();
  Eigen::Vector3d box_min = Eigen::Vector3d::Constant(1e9), box_max = -box_min;
  for (const Eigen::Vector3d& c : BoxCorners(info, VolumePlacement{})) {
    box_min = box_min.cwiseMin(c);
    box_max = box_max.cwiseMax(c);
  }
  const HeadPath path(a.speed_mps);
  const PoseInputOptions pi;
  std::printf(
      "late pose correction: canvas %.1f x %.1f m; %s box x [%+.4f, %+.4f] y [%+.4f, %+.4f] z "
      "[%+.4f, %+.4f] m\n",
      canvas.width(), canvas.height(), info.name.c_str(), box_min.x(), box_max.x(), box_min.y(),
      box_max.y(), box_min.z(), box_max.z());
  std::printf(
      "head: the orbit (%.3f m long) at %.2f m/s mean (%.2f m/s peak), period %.3f s; ipd %.3f m\n",
      path.length_m(), a.speed_mps, path.peak_mps(), path.period_s(), pi.ipd_m);
  std::printf(
      "poses: %.0f Hz captures, exact, at the renderer %.0f ms after capture, predicted at "
      "constant velocity to the display time (at most %.0f ms ahead)\n",
      a.tracker_hz, a.pose_latency_ms, pi.max_horizon_s * 1e3);
  std::printf(
      "error: both eyes, frame starts every 1 ms over %.1f s, 5 x 5 points per depth; best "
      "= the smallest p99\n",
      a.seconds);
  for (double r : a.render_ms) RunOne(a, r, path, canvas, box_min, box_max);
  return 0;
}

}  // namespace
}  // namespace cvbar

int main(int argc, char** argv) { return cvbar::Main(argc, argv); }
