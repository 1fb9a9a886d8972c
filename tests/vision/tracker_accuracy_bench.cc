// Accuracy of the tracker on the synthetic rig against its ground truth, as
// scripts/bench prints it (figures, not pass/fail: tests/vision/tracker_test.cc
// asserts the targets):
//   static marker at 1.5 m: RMS 3D error
//   the seed's Table-3 test: two markers 30 cm apart on a moving, rotating bar,
//   1000 frames: mean distance, its error, standard deviation
//   the default scene's head: position and orientation error
#include <cmath>
#include <cstdio>
#include <vector>

#include "tests/vision/tracker_scenes.h"

namespace cvbar {
namespace {

constexpr double kFps = 60.0;

template <typename Fn>
void Run(const SyntheticScene& scene, const TrackerOptions& options, int frames, Fn on_frame) {
  SyntheticRig rig(SyntheticRigOptions{}, scene);
  auto tracker = Tracker::Create(options, rig.rig()).value();
  for (int k = 0; k < frames; ++k) {
    const double t = k / kFps;
    on_frame(rig.Truth(t), tracker->Process(test::RenderSet(rig, t, k)));
  }
}

struct MeanSd {
  double sum = 0, sq = 0, max = 0;
  int n = 0;
  void Add(double x) {
    sum += x;
    sq += x * x;
    max = std::max(max, std::abs(x));
    ++n;
  }
  double mean() const { return sum / n; }
  double sd() const { return std::sqrt(std::max(0.0, sq / n - mean() * mean())); }
  double rms() const { return std::sqrt(sq / n); }
};

void StaticMarker() {
  const Eigen::Vector3d where(0.05, -0.03, 1.5);
  MeanSd e;
  Run(StaticMarkerScene(where), test::SingleMarkerOptions("red"), 300,
      [&](const GroundTruth&, const PoseFrame& p) {
        if (p.objects[0].tracked)
          e.Add((p.objects[0].world_from_object.translation - where).norm());
      });
  std::printf("static marker at 1.5 m:   RMS 3D error %.3f mm over %d frames (target <= 1 mm)\n",
              e.rms() * 1e3, e.n);
}

void Bar(bool same_colour) {
  MeanSd d;
  int frames = 1000;
  Run(BarScene(same_colour), test::BarOptions(same_colour), frames,
      [&](const GroundTruth&, const PoseFrame& p) {
        if (p.objects[0].tracked && p.objects[1].tracked)
          d.Add((p.objects[0].world_from_object.translation -
                 p.objects[1].world_from_object.translation)
                    .norm());
      });
  std::printf(
      "bar 0.30 m, %-14s %d/%d frames, mean %.5f m, error %.4f %% (target <= 0.1 %%), "
      "std %.3f mm (target <= 0.5 mm)\n",
      same_colour ? "same colour:" : "two colours:", d.n, frames, d.mean(),
      std::abs(d.mean() - 0.3) / 0.3 * 100, d.sd() * 1e3);
}

void Head() {
  MeanSd pos, ang;
  int frames = 600, tracked = 0;
  Run(DefaultScene(), test::HeadOptions(), frames, [&](const GroundTruth& t, const PoseFrame& p) {
    const ObjectPose& h = p.objects[0];
    if (!h.tracked) return;
    ++tracked;
    pos.Add((h.world_from_object.translation - t.world_from_head.translation).norm());
    ang.Add(h.world_from_object.rotation.angularDistance(t.world_from_head.rotation));
  });
  std::printf(
      "head (default scene):     tracked %d/%d, position RMS %.2f mm max %.2f mm, "
      "orientation RMS %.2f deg max %.2f deg\n",
      tracked, frames, pos.rms() * 1e3, pos.max * 1e3, ang.rms() * 180 / M_PI,
      ang.max * 180 / M_PI);
}

}  // namespace
}  // namespace cvbar

int main() {
  cvbar::StaticMarker();
  cvbar::Bar(false);
  cvbar::Bar(true);
  cvbar::Head();
  return 0;
}
