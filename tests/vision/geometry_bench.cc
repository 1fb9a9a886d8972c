// Time of each geometric stage of the tracker per frame set: correspondence,
// triangulation (DLT + LM refinement), rigid-body fit, pose filter and
// history, and all of them chained. Two scenes:
//   <cameras>/<markers> = 2/4: one 4-marker head target, colours {0,0,1,1};
//                         4/8: two 4-marker targets, colours {0,1,2,3} each,
//                              so every colour is shared by two markers.
// Blobs are exact projections plus 0.1 px Gaussian noise; 64 pre-generated
// frames with random target poses are cycled.
//
//   build/bench/geometry_bench --benchmark_min_time=0.2
#include <benchmark/benchmark.h>

#include <random>

#include "server/vision/camera.h"
#include "server/vision/correspondence.h"
#include "server/vision/pose_filter.h"
#include "server/vision/pose_history.h"
#include "server/vision/rigid_body.h"
#include "server/vision/triangulation.h"

namespace cvbar {
namespace {

constexpr int kFrames = 64;
constexpr int64_t kFrameNs = 16'666'667;

struct Scene {
  Rig rig;
  std::vector<Matrix34d> P;
  std::vector<RigidBodyModel> bodies;
  std::vector<int> expected_per_colour;
  std::vector<std::vector<BlobObservation>> frames;
};

Scene MakeScene(int cameras, int markers) {
  Scene s;
  for (int i = 0; i < cameras; ++i) {
    const double a = -0.45 + 0.9 * i / (cameras - 1);
    const Eigen::Vector3d centre(1.6 * std::sin(a), i % 2 ? 0.35 : -0.05, 1.6 * std::cos(a));
    s.rig.cameras.push_back(
        LookAtCamera("cam" + std::to_string(i), 640, 480, 600.0, centre, Eigen::Vector3d::Zero()));
    s.P.push_back(s.rig.cameras.back().ProjectionMatrix());
  }
  const std::vector<Eigen::Vector3d> shape = {
      {0, 0, 0}, {0.09, 0, 0.01}, {0.02, 0.07, 0}, {0.05, 0.03, 0.05}};
  const int num_bodies = markers / 4;
  for (int b = 0; b < num_bodies; ++b) {
    RigidBodyModel m;
    m.name = "body" + std::to_string(b);
    const std::vector<int> colours =
        num_bodies == 1 ? std::vector<int>{0, 0, 1, 1} : std::vector<int>{0, 1, 2, 3};
    for (int i = 0; i < 4; ++i) m.markers.push_back({colours[i], shape[i]});
    s.bodies.push_back(m);
  }
  s.expected_per_colour = num_bodies == 1 ? std::vector<int>{2, 2} : std::vector<int>{2, 2, 2, 2};
  std::mt19937 gen(7);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> noise(0, 0.1);
  for (int f = 0; f < kFrames; ++f) {
    std::vector<BlobObservation> blobs;
    for (int b = 0; b < num_bodies; ++b) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() =
          Eigen::AngleAxisd(0.6 * u(gen), Eigen::Vector3d(u(gen), u(gen), u(gen)).normalized())
              .toRotationMatrix();
      T.translation() = Eigen::Vector3d(0.15 * u(gen) + 0.2 * b - 0.1, 0.15 * u(gen), 0.2 * u(gen));
      for (const auto& m : s.bodies[b].markers) {
        for (int c = 0; c < cameras; ++c) {
          Eigen::Vector2d px;
          if (!s.rig.cameras[c].Project(T * m.position_in_body, &px)) continue;
          blobs.push_back({c, m.colour, px + Eigen::Vector2d(noise(gen), noise(gen)), 30.0});
        }
      }
    }
    s.frames.push_back(std::move(blobs));
  }
  return s;
}

const Scene& GetScene(int cameras, int markers) {
  static const Scene s24 = MakeScene(2, 4);
  static const Scene s48 = MakeScene(4, 8);
  return cameras == 2 ? s24 : s48;
}

CorrespondenceMatcher Matcher(const Scene& s) {
  return std::move(CorrespondenceMatcher::Create(s.rig, s.expected_per_colour)).value();
}

std::vector<MarkerCandidate> TriangulateAll(const Scene& s,
                                            const std::vector<MatchedMarker>& matches) {
  std::vector<MarkerCandidate> out;
  std::vector<Matrix34d> P;
  std::vector<Eigen::Vector2d> px;
  for (const auto& m : matches) {
    P.clear();
    px.clear();
    for (const auto& [cam, x] : m.views) {
      P.push_back(s.P[cam]);
      px.push_back(x);
    }
    const Triangulation t = Triangulate(P, px);
    if (t.ok) out.push_back({m.marker, t.point_in_world});
  }
  return out;
}

void Args(benchmark::internal::Benchmark* b) {
  b->ArgNames({"cameras", "markers"})->Args({2, 4})->Args({4, 8});
}

void BM_Correspondence(benchmark::State& state) {
  const Scene& s = GetScene(state.range(0), state.range(1));
  const CorrespondenceMatcher matcher = Matcher(s);
  int f = 0;
  size_t matched = 0;
  for (auto _ : state) {
    auto m = matcher.Match(s.frames[f++ % kFrames]);
    matched += m.size();
    benchmark::DoNotOptimize(m);
  }
  state.counters["markers_matched"] = static_cast<double>(matched) / state.iterations();
}
BENCHMARK(BM_Correspondence)->Apply(Args);

// All markers of a frame: DLT + LM + outlier test.
void BM_Triangulation(benchmark::State& state) {
  const Scene& s = GetScene(state.range(0), state.range(1));
  const CorrespondenceMatcher matcher = Matcher(s);
  std::vector<std::vector<MatchedMarker>> matches;
  for (const auto& f : s.frames) matches.push_back(matcher.Match(f));
  int f = 0;
  for (auto _ : state) {
    auto c = TriangulateAll(s, matches[f++ % kFrames]);
    benchmark::DoNotOptimize(c);
  }
}
BENCHMARK(BM_Triangulation)->Apply(Args);

// One marker, linear only, by number of views.
void BM_TriangulateDltOneMarker(benchmark::State& state) {
  const Scene& s = GetScene(state.range(0), 0);
  const Eigen::Vector3d X(0.03, -0.02, 0.05);
  std::vector<Eigen::Vector2d> px;
  for (const auto& c : s.rig.cameras) {
    Eigen::Vector2d p;
    c.Project(X, &p);
    px.push_back(p + Eigen::Vector2d(0.1, -0.05));
  }
  for (auto _ : state) benchmark::DoNotOptimize(TriangulateDlt(s.P, px));
}
BENCHMARK(BM_TriangulateDltOneMarker)->ArgName("cameras")->Arg(2)->Arg(4);

// One marker, DLT + LM refinement, by number of views.
void BM_TriangulateOneMarker(benchmark::State& state) {
  const Scene& s = GetScene(state.range(0), 0);
  const Eigen::Vector3d X(0.03, -0.02, 0.05);
  std::vector<Eigen::Vector2d> px;
  for (const auto& c : s.rig.cameras) {
    Eigen::Vector2d p;
    c.Project(X, &p);
    px.push_back(p + Eigen::Vector2d(0.1, -0.05));
  }
  for (auto _ : state) benchmark::DoNotOptimize(Triangulate(s.P, px));
}
BENCHMARK(BM_TriangulateOneMarker)->ArgName("cameras")->Arg(2)->Arg(4);

void BM_RigidBody(benchmark::State& state) {
  const Scene& s = GetScene(state.range(0), state.range(1));
  const CorrespondenceMatcher matcher = Matcher(s);
  std::vector<RigidBodyFitter> fitters;
  for (const auto& b : s.bodies) fitters.push_back(std::move(RigidBodyFitter::Create(b)).value());
  std::vector<std::vector<MarkerCandidate>> candidates;
  for (const auto& f : s.frames) candidates.push_back(TriangulateAll(s, matcher.Match(f)));
  int f = 0;
  size_t fitted = 0;
  for (auto _ : state) {
    const auto& c = candidates[f++ % kFrames];
    for (const auto& fitter : fitters) {
      auto fit = fitter.Fit(c);
      fitted += fit.ok();
      benchmark::DoNotOptimize(fit);
    }
  }
  state.counters["bodies_fitted"] = static_cast<double>(fitted) / state.iterations();
}
BENCHMARK(BM_RigidBody)->Apply(Args);

// Filter + history of every body (position and orientation).
void BM_FilterAndHistory(benchmark::State& state) {
  const int bodies = state.range(1) / 4;
  FilterOptions options;
  options.kind = state.range(0) == 0 ? FilterOptions::kOneEuro : FilterOptions::kKalman;
  std::vector<PoseFilter> filters(bodies, PoseFilter(options));
  std::vector<PoseHistory> histories(bodies);
  int64_t t = 0;
  for (auto _ : state) {
    t += kFrameNs;
    for (int b = 0; b < bodies; ++b) {
      const double s = t * 1e-9;
      const Rigid3d measured(Eigen::Quaterniond(Eigen::AngleAxisd(s, Eigen::Vector3d::UnitY())),
                             Eigen::Vector3d(0.1 * std::sin(s), 0.05 * b, 0.1 * std::cos(s)));
      const auto p = filters[b].Update(t, measured, 6);
      benchmark::DoNotOptimize(histories[b].Push(*p));
      benchmark::DoNotOptimize(histories[b].At(t - kFrameNs / 2));
    }
  }
}
BENCHMARK(BM_FilterAndHistory)
    ->ArgNames({"kalman", "markers"})
    ->Args({0, 4})
    ->Args({1, 4})
    ->Args({0, 8})
    ->Args({1, 8});

// Everything chained, as the tracker runs it after the blob filter.
void BM_GeometryPipeline(benchmark::State& state) {
  const Scene& s = GetScene(state.range(0), state.range(1));
  const CorrespondenceMatcher matcher = Matcher(s);
  std::vector<RigidBodyFitter> fitters;
  for (const auto& b : s.bodies) fitters.push_back(std::move(RigidBodyFitter::Create(b)).value());
  std::vector<PoseFilter> filters(s.bodies.size(), PoseFilter(FilterOptions{}));
  std::vector<PoseHistory> histories(s.bodies.size());
  int64_t t = 0;
  int f = 0;
  for (auto _ : state) {
    t += kFrameNs;
    const auto matches = matcher.Match(s.frames[f++ % kFrames]);
    const auto candidates = TriangulateAll(s, matches);
    for (size_t b = 0; b < fitters.size(); ++b) {
      const auto fit = fitters[b].Fit(candidates);
      if (!fit.ok()) continue;
      const auto p = filters[b].Update(t, fit->world_from_body, 6);
      benchmark::DoNotOptimize(histories[b].Push(*p));
    }
  }
  state.counters["frame_sets_per_s"] =
      benchmark::Counter(state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_GeometryPipeline)->Apply(Args);

}  // namespace
}  // namespace cvbar

BENCHMARK_MAIN();
