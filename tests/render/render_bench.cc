// Stereo frame throughput of the DVR renderer on the local Vulkan device.
//
//   build/bench/render_bench [--benchmark_filter=640x480]
//
// Each run renders the Colin27 head (ch2.nii.gz, 1 sample per voxel, default
// transfer function) for the head at (0, 0, 0.6) m in front of a 0.4 x 0.3 m
// canvas, both eyes per iteration, images read back to host memory (no PNG).
// Counters: stereo_fps (wall), cpu_s_per_frame (CPU seconds of all threads
// per stereo frame; steadier on a shared machine), coverage (fraction of pixels the head covers,
// left eye), bricks_visible (fraction of 8^3 bricks the transfer function keeps). ch2better
// (301x370x316, 0.5 mm) is the data set of the VTK figures in ARCHITECTURE.md;
// --benchmark_filter=better runs it at 800x600.
//
// BM_SliceScene*: the scenes of tests/render/slice_test.cc (slice_scene.h,
// 160x120 stereo), the ray marcher against texture slicing
// (--benchmark_filter=SliceScene). Extra counters: gpu_ms_per_frame (submit
// to fence, VolumeRenderer::last_gpu_ns) and slices (left viewport).
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <memory>
#include <string>

#include "client/render/output_sink.h"
#include "client/render/volume_renderer.h"
#include "client/volume/volume.h"
#include "server/base/log.h"
#include "tests/render/slice_scene.h"

namespace cvbar {
namespace {

// CPU seconds used by the whole process (all llvmpipe threads): on a shared
// machine this is steadier than wall time.
double ProcessCpuSeconds() {
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

const Volume* CachedVolume(const std::string& path) {
  static std::map<std::string, std::unique_ptr<Volume>> cache;
  auto it = cache.find(path);
  if (it != cache.end()) return it->second.get();
  Result<Volume> v = LoadVolume(path);
  if (!v.ok()) return nullptr;
  return (cache[path] = std::make_unique<Volume>(std::move(v).value())).get();
}

class CoverageSink : public OutputSink {
 public:
  Status Consume(const StereoFrame&, int viewport, const RgbaImageView& image) override {
    if (viewport == 0) coverage = ComputeImageStats(image).coverage;
    return OkStatus();
  }
  double coverage = 0;
};

// Renders `volume` under MriHead with `opt` for `head` and `scene`, both
// eyes per iteration; `gpu` adds the gpu_ms_per_frame and slices counters.
void RunScene(benchmark::State& state, const Volume& volume, const RendererOptions& opt,
              const Eigen::Vector3d& head, const SceneState& scene, bool gpu) {
  Result<std::unique_ptr<VolumeRenderer>> r =
      VolumeRenderer::Create(opt, volume, TransferFunction::MriHead());
  if (!r.ok()) {
    state.SkipWithError(r.status().ToString().c_str());
    return;
  }
  StereoRigOptions rig;
  rig.width_px = opt.width_px;
  rig.height_px = opt.height_px;
  StereoFrame frame;
  if (!UpdateStereoFrame(rig, head, Eigen::Quaterniond::Identity(), &frame).ok()) {
    state.SkipWithError("frame");
    return;
  }
  CoverageSink coverage;
  if (!(*r)->RenderFrame(frame, scene, &coverage).ok()) {  // warm-up, and coverage
    state.SkipWithError("render failed");
    return;
  }
  NullSink null;
  const double cpu0 = ProcessCpuSeconds();
  double gpu_ns = 0;
  for (auto _ : state) {
    Status s = (*r)->RenderFrame(frame, scene, &null);
    if (!s.ok()) {
      state.SkipWithError(s.ToString().c_str());
      break;
    }
    gpu_ns += double((*r)->last_gpu_ns());
  }
  state.counters["stereo_fps"] =
      benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["cpu_s_per_frame"] =
      (ProcessCpuSeconds() - cpu0) / std::max<double>(1.0, double(state.iterations()));
  state.counters["coverage"] = coverage.coverage;
  state.counters["bricks_visible"] = (*r)->occupied_fraction();
  if (gpu) {
    state.counters["gpu_ms_per_frame"] =
        gpu_ns * 1e-6 / std::max<double>(1.0, double(state.iterations()));
    state.counters["slices"] = (*r)->last_slice_count(0);
  }
  state.SetLabel((*r)->device_name());
}

void RunStereo(benchmark::State& state, const std::string& path, int w, int h, bool skip,
               bool shading, double step) {
  const Volume* volume = CachedVolume(path);
  if (volume == nullptr) {
    state.SkipWithError((path + " not readable").c_str());
    return;
  }
  RendererOptions opt;
  opt.width_px = w;
  opt.height_px = h;
  opt.dvr.empty_space_skipping = skip;
  opt.dvr.shading = shading;
  opt.dvr.step_voxels = step;
  RunScene(state, *volume, opt, {0, 0, 0.6}, SceneState{}, false);
}

void BM_StereoFrame(benchmark::State& state) {
  RunStereo(state, kDefaultVolumePath, int(state.range(0)), int(state.range(1)),
            state.range(2) != 0, false, 1.0);
}
BENCHMARK(BM_StereoFrame)
    ->ArgNames({"w", "h", "skip"})
    ->Args({640, 480, 1})
    ->Args({800, 600, 1})
    ->Args({640, 480, 0})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(2.0);

void BM_StereoFrameShaded(benchmark::State& state) {
  RunStereo(state, kDefaultVolumePath, 640, 480, true, true, 1.0);
}
BENCHMARK(BM_StereoFrameShaded)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

void BM_StereoFrameCh2better(benchmark::State& state) {
  RunStereo(state, "/usr/share/mricron/templates/ch2better.nii.gz", 800, 600, true, false, 1.0);
}
BENCHMARK(BM_StereoFrameCh2better)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

// The slice test's scenes: method 0 ray marcher, 1 slices.
RendererOptions SliceSceneOptions(int64_t method) {
  RendererOptions opt;
  opt.width_px = kSliceSceneW;
  opt.height_px = kSliceSceneH;
  opt.method = method == 1 ? DvrMethod::kSlices : DvrMethod::kRaymarch;
  return opt;
}

// The gradient ball, default options (the ray marcher jittered, stopping at
// alpha 0.95).
void BM_SliceSceneBall(benchmark::State& state) {
  static const Volume ball = GradientBall();
  RunScene(state, ball, SliceSceneOptions(state.range(0)), SliceSceneHead(), SliceScene(), true);
}
BENCHMARK(BM_SliceSceneBall)
    ->ArgName("slices")
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Colin27 at 1 mm, step 1 or 0.5 voxel (range 1: 2 / step), the ray
// marcher without its early stop as the slice test compares it.
void BM_SliceSceneColin27(benchmark::State& state) {
  const Volume* volume = CachedVolume(kDefaultVolumePath);
  if (volume == nullptr) {
    state.SkipWithError("Colin27 not readable");
    return;
  }
  RendererOptions opt = SliceSceneOptions(state.range(0));
  opt.dvr.step_voxels = 2.0 / double(state.range(1));
  if (opt.method == DvrMethod::kRaymarch) opt.dvr.termination_alpha = 1.0;
  RunScene(state, *volume, opt, SliceSceneHead(), SliceScene(), true);
}
BENCHMARK(BM_SliceSceneColin27)
    ->ArgNames({"slices", "two_over_step"})
    ->Args({0, 2})
    ->Args({1, 2})
    ->Args({0, 4})
    ->Args({1, 4})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace cvbar

int main(int argc, char** argv) {
  cvbar::InitLogFromEnv();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
