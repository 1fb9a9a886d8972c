// Benchmarks of the frame sources: synthetic rendering per frame pair and
// recording throughput. Bytes/s count raw BGR image bytes (what the tracker
// sees), items/s count frame sets.
//
//   build/bench/sources_bench [--benchmark_filter=Recording]
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cstdio>
#include <string>

#include "server/sources/recording.h"
#include "server/sources/synthetic_source.h"

namespace cvbar {
namespace {

const SyntheticRig& DefaultRig() {
  static const SyntheticRig rig(SyntheticRigOptions{}, DefaultScene());
  return rig;
}

void BM_SyntheticRenderPair(benchmark::State& state) {
  const SyntheticRig& rig = DefaultRig();
  uint64_t k = 0;
  for (auto _ : state) {
    std::vector<cv::Mat> views = rig.Render(static_cast<double>(k) / 60.0, k);
    benchmark::DoNotOptimize(views[0].data);
    ++k;
  }
  state.SetItemsProcessed(state.iterations());
  state.SetBytesProcessed(state.iterations() * 2 * 640 * 480 * 3);
}
BENCHMARK(BM_SyntheticRenderPair)->Unit(benchmark::kMillisecond);

// The same without blur and noise: what the geometry and shading cost.
void BM_SyntheticRenderPairNoBlurNoNoise(benchmark::State& state) {
  SyntheticRigOptions o;
  o.blur_sigma_px = 0;
  o.noise_sigma = 0;
  static const SyntheticRig rig(o, DefaultScene());
  uint64_t k = 0;
  for (auto _ : state) {
    std::vector<cv::Mat> views = rig.Render(static_cast<double>(k) / 60.0, k);
    benchmark::DoNotOptimize(views[0].data);
    ++k;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_SyntheticRenderPairNoBlurNoNoise)->Unit(benchmark::kMillisecond);

void BM_SyntheticTruth(benchmark::State& state) {
  const SyntheticRig& rig = DefaultRig();
  uint64_t k = 0;
  for (auto _ : state) {
    GroundTruth gt = rig.Truth(static_cast<double>(k++) / 60.0);
    benchmark::DoNotOptimize(gt.markers.data());
  }
}
BENCHMARK(BM_SyntheticTruth)->Unit(benchmark::kMicrosecond);

// 60 rendered pairs of the default scene (one second at 60 Hz).
const std::vector<FrameSet>& Sets() {
  static const std::vector<FrameSet> sets = [] {
    SyntheticSource::Options o;
    o.frame_count = 60;
    SyntheticSource s(SyntheticRig(SyntheticRigOptions{}, DefaultScene()), o);
    (void)s.Start();
    std::vector<FrameSet> v;
    for (int k = 0; k < 60; ++k) v.push_back(s.Next().value());
    return v;
  }();
  return sets;
}

std::string BenchPath(const char* tag) {
  return "/tmp/cvbar_bench_" + std::to_string(::getpid()) + "_" + tag + ".cvbrec";
}

void BM_RecordingWrite(benchmark::State& state) {
  const auto codec = static_cast<RecordingCodec>(state.range(0));
  const std::vector<FrameSet>& sets = Sets();
  const std::string path = BenchPath("write");
  uint64_t sets_done = 0, file_bytes = 0;
  for (auto _ : state) {
    auto w = RecordingWriter::Create(path, HeaderFor(sets[0], {"left", "right"}, codec)).value();
    for (const auto& s : sets) {
      if (!w->Append(s).ok()) state.SkipWithError("append failed");
    }
    state.PauseTiming();  // fsync at Close() measures the disk, not the format
    file_bytes = w->bytes_written();
    (void)w->Close();
    state.ResumeTiming();
    sets_done += sets.size();
  }
  std::remove(path.c_str());
  const double raw = static_cast<double>(sets.size()) * 2 * 640 * 480 * 3;
  state.SetItemsProcessed(static_cast<int64_t>(sets_done));
  state.SetBytesProcessed(static_cast<int64_t>(sets_done * 2 * 640 * 480 * 3));
  state.counters["ratio"] = raw / static_cast<double>(file_bytes);
}
BENCHMARK(BM_RecordingWrite)
    ->Arg(static_cast<int>(RecordingCodec::kLz4))
    ->Arg(static_cast<int>(RecordingCodec::kZstd))
    ->Unit(benchmark::kMillisecond);

void BM_RecordingRead(benchmark::State& state) {
  const auto codec = static_cast<RecordingCodec>(state.range(0));
  const std::vector<FrameSet>& sets = Sets();
  const std::string path = BenchPath("read");
  {
    auto w = RecordingWriter::Create(path, HeaderFor(sets[0], {"left", "right"}, codec)).value();
    for (const auto& s : sets) (void)w->Append(s);
    (void)w->Close();
  }
  uint64_t sets_done = 0;
  for (auto _ : state) {
    auto r = RecordingReader::Open(path).value();
    while (true) {
      Result<FrameSet> s = r->Next();
      if (!s.ok()) break;
      benchmark::DoNotOptimize(s->frames[0].image.data);
      ++sets_done;
    }
  }
  std::remove(path.c_str());
  state.SetItemsProcessed(static_cast<int64_t>(sets_done));
  state.SetBytesProcessed(static_cast<int64_t>(sets_done * 2 * 640 * 480 * 3));
}
BENCHMARK(BM_RecordingRead)
    ->Arg(static_cast<int>(RecordingCodec::kLz4))
    ->Arg(static_cast<int>(RecordingCodec::kZstd))
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace cvbar

BENCHMARK_MAIN();
