// Front-end throughput on one core: motion + colour + blob filters per camera
// image, 4 shaded coloured balls (radius 10-15 px) moving on a textured
// background with noise sigma 2, frames pre-generated in memory (a loop of 48
// frames per camera, so the frames come from memory, not from cache).
//
//   build/bench/front_end_bench [--benchmark_filter=Pair]
//
// Counters: motion_us, colour_us, blob_us, total_us: per-image stage times
// from CameraFrontEnd::timings() (wall clock), as medians over the iterations
// so that a preempted iteration on a shared machine does not skew them;
// blobs: blobs found per image (4 expected); lut_builds: table rebuilds.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <tuple>

#include "server/vision/camera_front_end.h"
#include "tests/vision/test_balls.h"

namespace cvbar {
namespace {

constexpr int kFrames = 48;

using test::HsvToBgr;

std::vector<MarkerColour> Markers() {
  std::vector<MarkerColour> m;
  for (const char* name : {"red", "green", "blue", "yellow"}) m.push_back(*NamedMarkerColour(name));
  return m;
}

// One camera's loop of frames; `view` shifts the trajectories (second camera).
std::vector<cv::Mat> MakeFrames(int w, int h, int view) {
  cv::RNG rng(17 + view);
  cv::Mat small(h / 16 + 2, w / 16 + 2, CV_8UC1), grey, background;
  rng.fill(small, cv::RNG::UNIFORM, 80, 180);
  cv::resize(small, grey, cv::Size(w, h), 0, 0, cv::INTER_CUBIC);
  cv::cvtColor(grey, background, cv::COLOR_GRAY2BGR);
  cv::rectangle(background, cv::Rect(w / 30, h / 3, w / 6, h / 3), cv::Scalar(150, 175, 225),
                cv::FILLED);
  const double hues[] = {178, 63, 116, 29};
  std::vector<cv::Mat> frames;
  for (int f = 0; f < kFrames; ++f) {
    cv::Mat img = background.clone();
    for (int k = 0; k < 4; ++k) {
      // Periodic over the loop, so that it wraps without a jump.
      const double a = 2.0 * CV_PI * f / kFrames + k + 0.3 * view;
      const double cx = w * (0.2 + 0.2 * k) + 0.06 * w * std::cos(a) - 8.0 * view;
      const double cy = h * 0.5 + 0.15 * h * std::sin(k % 2 ? a : -a);
      test::DrawBall(&img, cx, cy, 10.0 + 1.5 * k, HsvToBgr(hues[k], 215, 230), 4);
    }
    cv::GaussianBlur(img, img, cv::Size(5, 5), 0.7);
    cv::Mat noise(img.size(), CV_16SC3), wide;
    rng.fill(noise, cv::RNG::NORMAL, 0, 2.0);
    img.convertTo(wide, CV_16SC3);
    wide += noise;
    wide.convertTo(img, CV_8UC3);
    frames.push_back(img);
  }
  return frames;
}

const std::vector<cv::Mat>& Frames(int w, int h, int view) {
  static std::map<std::tuple<int, int, int>, std::vector<cv::Mat>> cache;
  auto key = std::make_tuple(w, h, view);
  auto it = cache.find(key);
  if (it == cache.end()) it = cache.emplace(key, MakeFrames(w, h, view)).first;
  return it->second;
}

std::vector<Eigen::Vector2d> Hints(const std::vector<Blob>& blobs) {
  std::vector<Eigen::Vector2d> h;
  for (const Blob& b : blobs) h.push_back(b.centroid);
  return h;
}

double Median(std::vector<double>* v) {
  if (v->empty()) return 0.0;
  std::nth_element(v->begin(), v->begin() + v->size() / 2, v->end());
  return (*v)[v->size() / 2];
}

enum Mode { kFull = 0, kNoMotion = 1, kWholeImage = 2 };

// One camera: motion + colour + blobs per image, hints fed back from the last
// image as the tracker does (kFull), without the motion filter (kNoMotion), or
// without motion and hints: the whole image classified (kWholeImage).
void BM_FrontEnd(benchmark::State& state) {
  cv::setNumThreads(1);
  const int w = state.range(0), h = state.range(1);
  const Mode mode = static_cast<Mode>(state.range(2));
  const std::vector<cv::Mat>& frames = Frames(w, h, 0);
  FrontEndOptions o;
  o.use_motion_filter = mode == kFull;
  CameraFrontEnd fe(o, Markers(), w, h);
  std::vector<Blob> blobs;
  std::vector<Eigen::Vector2d> hints;
  // Warm up one loop (background, grey world, look-up table).
  for (const cv::Mat& f : frames) {
    hints = mode == kWholeImage ? std::vector<Eigen::Vector2d>{} : Hints(blobs);
    fe.Process(f, hints, &blobs);
  }
  std::vector<double> motion, colour, blob, total;
  motion.reserve(1 << 20);
  colour.reserve(1 << 20);
  blob.reserve(1 << 20);
  total.reserve(1 << 20);
  double found = 0;
  size_t i = 0;
  for (auto _ : state) {
    if (mode != kWholeImage) hints = Hints(blobs);
    fe.Process(frames[i++ % kFrames], hints, &blobs);
    const FrontEndTimings& t = fe.timings();
    if (motion.size() < motion.capacity()) {
      motion.push_back(t.motion_ms * 1e3);
      colour.push_back(t.colour_ms * 1e3);
      blob.push_back(t.blob_ms * 1e3);
      total.push_back(t.total_ms() * 1e3);
    }
    found += blobs.size();
  }
  state.counters["motion_us"] = Median(&motion);
  state.counters["colour_us"] = Median(&colour);
  state.counters["blob_us"] = Median(&blob);
  state.counters["total_us"] = Median(&total);
  state.counters["blobs"] = benchmark::Counter(found, benchmark::Counter::kAvgIterations);
  state.counters["lut_builds"] = fe.colour().lut_builds();
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_FrontEnd)
    ->ArgNames({"w", "h", "mode"})
    ->Args({640, 480, kFull})
    ->Args({640, 480, kNoMotion})
    ->Args({640, 480, kWholeImage})
    ->Args({1280, 720, kFull})
    ->Args({1280, 720, kNoMotion})
    ->Args({1280, 720, kWholeImage})
    ->Unit(benchmark::kMicrosecond);

// Two cameras, one after the other on one core: items_per_second = frame pairs/s
// of the front end alone.
void BM_FrontEndPair(benchmark::State& state) {
  cv::setNumThreads(1);
  const int w = state.range(0), h = state.range(1);
  const std::vector<cv::Mat>& left = Frames(w, h, 0);
  const std::vector<cv::Mat>& right = Frames(w, h, 1);
  CameraFrontEnd fe_l(FrontEndOptions{}, Markers(), w, h), fe_r(FrontEndOptions{}, Markers(), w, h);
  std::vector<Blob> bl, br;
  for (int f = 0; f < kFrames; ++f) {
    fe_l.Process(left[f], Hints(bl), &bl);
    fe_r.Process(right[f], Hints(br), &br);
  }
  size_t i = 0;
  std::vector<Eigen::Vector2d> hl, hr;
  for (auto _ : state) {
    hl = Hints(bl);
    hr = Hints(br);
    fe_l.Process(left[i % kFrames], hl, &bl);
    fe_r.Process(right[i % kFrames], hr, &br);
    ++i;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_FrontEndPair)
    ->ArgNames({"w", "h"})
    ->Args({640, 480})
    ->Args({1280, 720})
    ->Unit(benchmark::kMicrosecond);

// The stages alone, 640x480.
void BM_MotionFilter(benchmark::State& state) {
  cv::setNumThreads(1);
  const std::vector<cv::Mat>& frames = Frames(640, 480, 0);
  MotionFilterOptions o;
  o.colour = state.range(0) != 0;
  MotionFilter m(o, 640, 480);
  for (const cv::Mat& f : frames) m.Process(f);
  size_t i = 0;
  for (auto _ : state) m.Process(frames[i++ % kFrames]);
  state.SetLabel(o.colour ? "colour difference" : "luma difference");
}
BENCHMARK(BM_MotionFilter)->ArgName("colour")->Arg(1)->Arg(0)->Unit(benchmark::kMicrosecond);

void BM_GreyWorldUpdate(benchmark::State& state) {
  cv::setNumThreads(1);
  const std::vector<cv::Mat>& frames = Frames(640, 480, 0);
  ColourFilter f(ColourFilterOptions{}, Markers());
  size_t i = 0;
  for (auto _ : state) f.UpdateIllumination(frames[i++ % kFrames]);
}
BENCHMARK(BM_GreyWorldUpdate)->Unit(benchmark::kMicrosecond);

void BM_LutBuild(benchmark::State& state) {
  ColourFilter f(ColourFilterOptions{}, Markers());
  const std::vector<cv::Mat>& frames = Frames(640, 480, 0);
  cv::Mat labels = cv::Mat::zeros(480, 640, CV_8UC1);
  for (auto _ : state) {
    f.SetMarkers(Markers());  // invalidates the table
    f.Classify(frames[0], {cv::Rect(0, 0, 1, 1)}, &labels);
  }
}
BENCHMARK(BM_LutBuild)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace cvbar

BENCHMARK_MAIN();
