// Throughput of the whole tracking pipeline (motion + colour + blobs +
// correspondence + triangulation + objects) on one core: frame pairs of the
// synthetic rig's default scene (a head with 3 markers and a wand, 4 markers
// in all), rendered beforehand and held in memory, fed through one Tracker.
// Per-stage times are reported as counters (ms per frame pair).
#include <benchmark/benchmark.h>

#include <opencv2/core.hpp>

#include "tests/vision/tracker_scenes.h"

namespace cvbar {
namespace {

constexpr int kFrames = 120;
constexpr double kFps = 60.0;

struct Sequence {
  Rig rig;
  std::vector<FrameSet> sets;
};

const Sequence& Frames(int width, int height) {
  static std::map<int, Sequence> cache;
  auto it = cache.find(width);
  if (it != cache.end()) return it->second;
  SyntheticRigOptions o;
  o.width = width;
  o.height = height;
  o.focal_px = 600.0 * width / 640.0;  // the same field of view
  SyntheticRig rig(o, DefaultScene());
  Sequence seq{rig.rig(), {}};
  for (int k = 0; k < kFrames; ++k) seq.sets.push_back(test::RenderSet(rig, k / kFps, k));
  return cache.emplace(width, std::move(seq)).first->second;
}

void BM_TrackerPipeline(benchmark::State& state) {
  cv::setNumThreads(1);
  const Sequence& seq = Frames(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  auto tracker = Tracker::Create(test::HeadOptions(), seq.rig);
  if (!tracker.ok()) {
    state.SkipWithError(tracker.status().ToString().c_str());
    return;
  }
  double motion = 0, colour = 0, blob = 0, corr = 0, tri = 0, obj = 0;
  int64_t n = 0, tracked = 0;
  // The sequence is replayed with ever-increasing timestamps, as a camera
  // would deliver it; the scene jumps back once every kFrames frames.
  for (auto _ : state) {
    FrameSet set = seq.sets[n % kFrames];
    set.seq = n;
    set.t_capture_ns = static_cast<int64_t>(n * 1e9 / kFps);
    PoseFrame poses = (*tracker)->Process(set);
    benchmark::DoNotOptimize(poses);
    const TrackerStats& s = (*tracker)->stats();
    motion += s.motion_ms;
    colour += s.colour_ms;
    blob += s.blob_ms;
    corr += s.correspondence_ms;
    tri += s.triangulation_ms;
    obj += s.objects_ms;
    tracked += poses.objects[0].tracked;
    ++n;
  }
  state.SetItemsProcessed(n);
  state.counters["motion_ms"] = motion / n;
  state.counters["colour_ms"] = colour / n;
  state.counters["blob_ms"] = blob / n;
  state.counters["corresp_ms"] = corr / n;
  state.counters["triang_ms"] = tri / n;
  state.counters["objects_ms"] = obj / n;
  state.counters["head_tracked"] = static_cast<double>(tracked) / n;
}
BENCHMARK(BM_TrackerPipeline)->Args({640, 480})->Args({1280, 720})->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace cvbar

BENCHMARK_MAIN();
