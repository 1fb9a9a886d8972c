// Brick decode speed on one core: LZ4, zstd (level 3) and PNG (the seed's
// baseline) for 32^3, 64^3 and 128^3 bricks (plus the one-voxel border) of
// Colin27 (ch2better.nii.gz, 301 x 370 x 316 u8). Black bricks (mean < 1 %)
// are left out, as the store leaves them out. MB/s counts decoded bytes.
// After the runs a table prints the ratios and the border overhead.
// BM_Cache: BrickCache throughput with 1 and 2 workers on a procedural 256^3
// store (LZ4, N = 32 and 64): every brick with payload at every level is
// requested and the workers read, check and decode them into RAM; bricks/s
// and MB/s of decoded voxels per wall second (plus the cache's own MB/s per
// worker second).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <ctime>
#include <map>
#include <vector>

#include "client/brick/brick_cache.h"
#include "client/brick/brick_store.h"
#include "client/brick/brick_writer.h"
#include "client/volume/volume.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

constexpr const char* kColin = "/usr/share/mricron/templates/ch2better.nii.gz";

const Volume& Colin() {
  static const Volume v = [] {
    Result<Volume> r = LoadVolume(kColin);
    if (!r.ok()) {
      std::fprintf(stderr, "brick_bench: %s\n", r.status().ToString().c_str());
      std::exit(1);
    }
    return std::move(r).value();
  }();
  return v;
}

struct Encoded {
  std::vector<std::vector<uint8_t>> bricks;
  size_t raw_bytes = 0, compressed_bytes = 0;  // over all bricks
};

// The non-black level-0 bricks of edge n (with border), encoded.
const Encoded& Bricks(BrickCodec codec, int n) {
  static std::map<std::pair<int, int>, Encoded> cache;
  auto [it, fresh] = cache.try_emplace({int(codec), n});
  if (!fresh) return it->second;
  const Volume& v = Colin();
  const int e = n + 2;
  std::vector<uint8_t> raw(size_t(e) * e * e);
  for (int bz = 0; bz * n < v.dims[2]; ++bz)
    for (int by = 0; by * n < v.dims[1]; ++by)
      for (int bx = 0; bx * n < v.dims[0]; ++bx) {
        size_t i = 0, sum = 0;
        for (int w = 0; w < e; ++w)
          for (int q = 0; q < e; ++q)
            for (int u = 0; u < e; ++u) {
              raw[i] = v.at(std::clamp(bx * n - 1 + u, 0, v.dims[0] - 1),
                            std::clamp(by * n - 1 + q, 0, v.dims[1] - 1),
                            std::clamp(bz * n - 1 + w, 0, v.dims[2] - 1));
              sum += raw[i++];
            }
        if (double(sum) / double(raw.size()) < 0.01 * 255) continue;
        std::vector<uint8_t> out;
        if (!EncodeBrick(codec, raw.data(), raw.size(), e, BrickVoxelType::kU8, 3, &out).ok()) {
          std::fprintf(stderr, "brick_bench: encoding failed\n");
          std::exit(1);
        }
        it->second.raw_bytes += raw.size();
        it->second.compressed_bytes += out.size();
        it->second.bricks.push_back(std::move(out));
      }
  return it->second;
}

double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

struct Figure {
  double mb_per_s = 0, ratio = 0;
  size_t bricks = 0;
};
std::map<std::pair<int, int>, Figure> figures;

void BM_Decode(benchmark::State& state, BrickCodec codec) {
  const int n = int(state.range(0));
  const Encoded& enc = Bricks(codec, n);
  const int e = n + 2;
  std::vector<uint8_t> out(size_t(e) * e * e);
  size_t bytes = 0;
  // CPU time of this thread: one core's decode rate, not the host's load.
  const double start = ThreadCpuSeconds();
  for (auto _ : state) {
    for (const auto& b : enc.bricks) {
      if (!DecodeBrick(codec, b.data(), b.size(), e, BrickVoxelType::kU8, out.data(), out.size())
               .ok()) {
        state.SkipWithError("decode failed");
        return;
      }
      benchmark::DoNotOptimize(out.data());
      bytes += out.size();
    }
  }
  const double s = ThreadCpuSeconds() - start;
  state.SetBytesProcessed(int64_t(bytes));
  const double ratio = double(enc.raw_bytes) / double(enc.compressed_bytes);
  state.counters["ratio"] = ratio;
  state.counters["bricks"] = double(enc.bricks.size());
  figures[{int(codec), n}] = {bytes / s / 1e6, ratio, enc.bricks.size()};
}

// The procedural 256^3 store of edge n, written once per run.
std::shared_ptr<const BrickStore> ProceduralStore(int n) {
  static testing_util::TempDir dir;
  static std::map<int, std::shared_ptr<const BrickStore>> stores;
  auto [it, fresh] = stores.try_emplace(n);
  if (!fresh) return it->second;
  const std::string path = dir / ("procedural256_n" + std::to_string(n) + ".cvbs");
  auto src = MakeProceduralSource(256);
  BrickWriterOptions o;
  o.brick_edge = n;
  Result<BrickWriteStats> w = WriteBrickStore(*src, path, o);
  Result<std::unique_ptr<BrickStore>> s =
      w.ok() ? BrickStore::Open(path) : Result<std::unique_ptr<BrickStore>>(w.status());
  if (!s.ok()) {
    std::fprintf(stderr, "brick_bench: %s\n", s.status().ToString().c_str());
    std::exit(1);
  }
  it->second = std::move(s).value();
  return it->second;
}

void BM_Cache(benchmark::State& state) {
  const int workers = int(state.range(0)), n = int(state.range(1));
  std::shared_ptr<const BrickStore> store = ProceduralStore(n);
  std::vector<BrickRequest> all;
  for (uint64_t i = 0; i < store->brick_count(); ++i) {
    const BrickEntry& e = store->entry(i);
    if (e.compressed_bytes > 0) all.push_back({BrickId(i), BrickPriority::kVisible, float(i)});
  }
  const size_t budget = (all.size() + 1) * store->brick_raw_bytes();
  uint64_t bricks = 0, bytes = 0;
  double worker_seconds = 0;  // read + decode time, summed over the workers
  for (auto _ : state) {
    state.PauseTiming();  // Create() decodes the pinned coarsest level itself
    auto cache = BrickCache::Create(store, {.ram_budget_bytes = budget, .workers = workers});
    if (!cache.ok()) {
      state.SkipWithError(cache.status().ToString().c_str());
      return;
    }
    const BrickCacheStats before = (*cache)->stats();
    state.ResumeTiming();
    (*cache)->Request(all);
    if (!(*cache)->WaitIdle(600)) {
      state.SkipWithError("WaitIdle timed out");
      return;
    }
    state.PauseTiming();
    const BrickCacheStats after = (*cache)->stats();
    bricks += after.loaded - before.loaded;
    bytes += after.decoded_bytes - before.decoded_bytes;
    worker_seconds += after.decode_seconds - before.decode_seconds;
    cache->reset();  // joins the workers, untimed
    state.ResumeTiming();
  }
  state.SetBytesProcessed(int64_t(bytes));
  state.SetItemsProcessed(int64_t(bricks));
  state.counters["bricks"] = double(all.size());
  state.counters["worker_MB/s"] = worker_seconds > 0 ? double(bytes) / worker_seconds / 1e6 : 0;
}

BENCHMARK(BM_Cache)
    ->ArgNames({"workers", "N"})
    ->Args({1, 32})
    ->Args({2, 32})
    ->Args({1, 64})
    ->Args({2, 64})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

BENCHMARK_CAPTURE(BM_Decode, lz4, BrickCodec::kLz4)
    ->Arg(32)
    ->Arg(64)
    ->Arg(128)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Decode, zstd, BrickCodec::kZstd)
    ->Arg(32)
    ->Arg(64)
    ->Arg(128)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Decode, png, BrickCodec::kPng)
    ->Arg(32)
    ->Arg(64)
    ->Arg(128)
    ->Unit(benchmark::kMillisecond);

void PrintSummary() {
  std::printf(
      "\nbrick decode, one core, Colin27 ch2better (non-black bricks; MB/s of decoded voxels per "
      "CPU second)\n");
  std::printf(
      "   N  bricks  border  |  lz4 MB/s ratio | zstd MB/s ratio | png MB/s ratio | lz4/png "
      "speed\n");
  for (int n : {32, 64, 128}) {
    const Figure l = figures[{int(BrickCodec::kLz4), n}], z = figures[{int(BrickCodec::kZstd), n}],
                 p = figures[{int(BrickCodec::kPng), n}];
    if (l.mb_per_s == 0 || z.mb_per_s == 0 || p.mb_per_s == 0) continue;  // filtered out
    const double border = double(n + 2) * (n + 2) * (n + 2) / (double(n) * n * n);
    std::printf("%4d  %6zu   %4.2fx  | %9.0f %5.2f | %9.0f %5.2f | %8.0f %5.2f | %6.1fx%s\n", n,
                l.bricks, border, l.mb_per_s, l.ratio, z.mb_per_s, z.ratio, p.mb_per_s, p.ratio,
                l.mb_per_s / p.mb_per_s,
                l.mb_per_s >= 1000 ? "  (lz4 >= 1 GB/s: met)" : "  (lz4 >= 1 GB/s: NOT met)");
  }
}

}  // namespace
}  // namespace cvbar

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  cvbar::PrintSummary();
  return 0;
}
