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
//
// BM_Paged*: the same head from a brick store (written once per run into the
// temp folder, N = 32) through PagedVolumeSource at 320x240. held: the view
// once every brick it needs is on the GPU (the page-table path of the ray
// marcher and the per-frame plan); orbit: the head circles in front of the
// canvas with a pool of 48 slots and no budget fitting, so frames plan,
// evict and upload (the pool's LRU and staging). Counters add gpu_bricks and
// upload_mb_per_frame.
#include <benchmark/benchmark.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <string>

#include "client/brick/brick_store.h"
#include "client/brick/brick_writer.h"
#include "client/render/output_sink.h"
#include "client/render/paged_volume_source.h"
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

// Colin27 as a brick store of edge `edge` in the temp folder, written on the
// first call and removed at exit; "" when it cannot be written.
std::string ColinStore(int edge) {
  struct Stores {
    std::map<int, std::string> paths;
    ~Stores() {
      std::error_code ec;
      for (const auto& [edge, path] : paths) std::filesystem::remove(path, ec);
    }
  };
  static Stores stores;
  auto it = stores.paths.find(edge);
  if (it != stores.paths.end()) return it->second;
  const Volume* volume = CachedVolume(kDefaultVolumePath);
  if (volume == nullptr) return "";
  const std::string path =
      (std::filesystem::temp_directory_path() /
       ("cvbar_render_bench_" + std::to_string(getpid()) + "_" + std::to_string(edge) + ".cvbs"))
          .string();
  BrickWriterOptions wo;
  wo.brick_edge = edge;
  if (!WriteBrickStore(*MakeVolumeSource(*volume), path, wo).ok()) return "";
  return stores.paths[edge] = path;
}

void RunPaged(benchmark::State& state, bool orbit) {
  constexpr int kEdge = 32, kW = 320, kH = 240, kWarmUp = 32;
  const std::string path = ColinStore(kEdge);
  Result<std::unique_ptr<BrickStore>> opened =
      path.empty() ? Result<std::unique_ptr<BrickStore>>(Internal("store not written"))
                   : BrickStore::Open(path);
  if (!opened.ok()) {
    state.SkipWithError(opened.status().ToString().c_str());
    return;
  }
  std::shared_ptr<const BrickStore> store(std::move(opened).value());
  PagedVolumeOptions po;
  if (orbit) {
    // A pool smaller than the view, which keeps asking for the fine levels:
    // every frame evicts and uploads.
    po.gpu_budget_bytes = BrickPool::FixedBytes(*store) + 48 * BrickPool::SlotBytes(*store);
    po.fit_budget = false;
  }
  RendererOptions opt;
  opt.width_px = kW;
  opt.height_px = kH;
  PagedVolumeSource* src = nullptr;
  Result<std::unique_ptr<VolumeRenderer>> r = VolumeRenderer::Create(
      opt,
      [&](const VulkanDevice& device) -> Result<std::unique_ptr<VolumeSource>> {
        CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<PagedVolumeSource> p,
                               PagedVolumeSource::Create(device, store, po));
        src = p.get();
        return std::unique_ptr<VolumeSource>(std::move(p));
      },
      TransferFunction::MriHead());
  if (!r.ok()) {
    state.SkipWithError(r.status().ToString().c_str());
    return;
  }
  StereoRigOptions rig;
  rig.width_px = kW;
  rig.height_px = kH;
  StereoFrame frame;
  // The head at `t` (orbit: a 0.15 m ellipse about (0, 0, 0.6) m, 0.1 rad a frame).
  auto place = [&](int64_t t) {
    const double a = orbit ? 0.1 * double(t) : 0.0;
    const double radius = orbit ? 0.15 : 0.0;
    return UpdateStereoFrame(rig, {radius * std::cos(a), 0.5 * radius * std::sin(a), 0.6},
                             Eigen::Quaterniond::Identity(), &frame)
        .ok();
  };
  SceneState scene;
  NullSink null;
  // Warm-up: held, until the view is complete; orbit, half a turn.
  for (int i = 0; i < kWarmUp; ++i) {
    if (!place(i) || !(*r)->RenderFrame(frame, scene, &null).ok()) {
      state.SkipWithError("render failed");
      return;
    }
    if (!orbit && src->stats().complete_since >= 0) break;
    src->cache().WaitIdle(5.0);
  }
  const PagedVolumeStats before = src->stats();
  const double cpu0 = ProcessCpuSeconds();
  int64_t t = kWarmUp;
  for (auto _ : state) {
    if (!place(t++)) break;
    Status s = (*r)->RenderFrame(frame, scene, &null);
    if (!s.ok()) {
      state.SkipWithError(s.ToString().c_str());
      break;
    }
  }
  const PagedVolumeStats after = src->stats();
  const double frames = std::max<double>(1.0, double(state.iterations()));
  state.counters["stereo_fps"] =
      benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["cpu_s_per_frame"] = (ProcessCpuSeconds() - cpu0) / frames;
  state.counters["gpu_bricks"] = double(after.gpu_bricks);
  state.counters["upload_mb_per_frame"] =
      1e-6 * double(after.uploaded_bytes_total - before.uploaded_bytes_total) / frames;
  state.SetLabel((*r)->device_name());
}

void BM_PagedStereoFrameHeld(benchmark::State& state) { RunPaged(state, false); }
BENCHMARK(BM_PagedStereoFrameHeld)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

void BM_PagedStereoFrameOrbit(benchmark::State& state) { RunPaged(state, true); }
BENCHMARK(BM_PagedStereoFrameOrbit)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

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
