// The whole tracking pipeline on the synthetic rig against its ground truth:
// accuracy (static marker, the seed's Table-3 bar test) and robustness
// (leaving the view, occlusion in one camera, a one-camera distractor,
// illumination change and colour cast, a marker that stops moving).
#include "server/vision/tracker.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "server/base/log.h"
#include "server/sim/synthetic_rig.h"
#include "tests/vision/tracker_scenes.h"

namespace cvbar {
namespace {

constexpr double kFps = 60.0;

using test::BarOptions;
using test::HeadOptions;
using test::SingleMarkerOptions;

struct Step {
  GroundTruth truth;
  PoseFrame poses;
};

std::vector<Step> RunScene(const SyntheticScene& scene, const TrackerOptions& options, int frames,
                           double t0 = 0.0) {
  SyntheticRig rig(SyntheticRigOptions{}, scene);
  auto tracker = Tracker::Create(options, rig.rig());
  EXPECT_TRUE(tracker.ok()) << tracker.status().ToString();
  std::vector<Step> steps;
  if (!tracker.ok()) return steps;
  for (int k = 0; k < frames; ++k) {
    const double t = t0 + k / kFps;
    steps.push_back({rig.Truth(t), (*tracker)->Process(test::RenderSet(rig, t, k))});
  }
  return steps;
}

double HeadError(const Step& s) {
  const ObjectPose* head = s.poses.Find("head");
  return (head->world_from_object.translation - s.truth.world_from_head.translation).norm();
}

TEST(Tracker, StaticMarkerIsAccurateToAMillimetre) {
  const TrackerOptions o = SingleMarkerOptions("red");
  const Eigen::Vector3d where(0.05, -0.03, 1.5);
  const std::vector<Step> steps = RunScene(StaticMarkerScene(where), o, 120);
  double sq = 0;
  for (const Step& s : steps) {
    const ObjectPose* p = s.poses.Find("ball");
    ASSERT_TRUE(p->tracked);
    sq += (p->world_from_object.translation - where).squaredNorm();
  }
  const double rms = std::sqrt(sq / steps.size());
  std::printf("static marker: RMS 3D error %.3f mm over %zu frames\n", rms * 1e3, steps.size());
  EXPECT_LT(rms, 0.001);
}

// The seed's Table 3: two markers 30 cm apart on a moving, rotating bar.
void BarTest(bool same_colour) {
  const std::vector<Step> steps = RunScene(BarScene(same_colour), BarOptions(same_colour), 300);
  std::vector<double> d;
  for (const Step& s : steps) {
    const ObjectPose* a = s.poses.Find("a");
    const ObjectPose* b = s.poses.Find("b");
    if (!a->tracked || !b->tracked) continue;
    d.push_back((a->world_from_object.translation - b->world_from_object.translation).norm());
  }
  ASSERT_GE(d.size(), steps.size() * 95 / 100);
  double mean = 0, var = 0;
  for (double x : d) mean += x;
  mean /= d.size();
  for (double x : d) var += (x - mean) * (x - mean);
  const double sd = std::sqrt(var / d.size());
  const double err = std::abs(mean - 0.30) / 0.30;
  std::printf("bar (%s): %zu frames, mean distance %.5f m, error %.4f %%, std %.3f mm\n",
              same_colour ? "same colour" : "two colours", d.size(), mean, err * 100, sd * 1e3);
  EXPECT_LT(err, 0.001);
  EXPECT_LT(sd, 0.0005);
}

TEST(Tracker, BarDistanceMatchesTable3TestTwoColours) { BarTest(false); }
TEST(Tracker, BarDistanceMatchesTable3TestSameColour) { BarTest(true); }

TEST(Tracker, HeadPoseFollowsTheMovingHead) {
  // Orientation comes from three markers 14 cm wide and 4 cm high. Depth at
  // 1.5 m costs z^2 / (f b) = 12.5 mm per pixel of disparity, so a 0.05 px
  // disparity error on the top marker tilts the head by ~0.6 mm * 1.2 / 40 mm
  // = 0.018 rad (pitch); yaw, over 14 cm, is four times better. Hence an RMS
  // bound of 0.02 rad and a worst-frame bound of 0.045 rad (2.6 degrees).
  const std::vector<Step> steps = RunScene(DefaultScene(), HeadOptions(), 120);
  double worst = 0, worst_angle = 0, sq_angle = 0;
  for (const Step& s : steps) {
    const ObjectPose* head = s.poses.Find("head");
    ASSERT_TRUE(head->tracked);
    EXPECT_EQ(head->dof, 6);
    worst = std::max(worst, HeadError(s));
    const Eigen::Quaterniond& truth = s.truth.world_from_head.rotation;
    const double angle = head->world_from_object.rotation.angularDistance(truth);
    worst_angle = std::max(worst_angle, angle);
    sq_angle += angle * angle;
  }
  const double rms_angle = std::sqrt(sq_angle / steps.size());
  std::printf("moving head: position max %.2f mm, orientation RMS %.2f deg max %.2f deg\n",
              worst * 1e3, rms_angle * 180 / M_PI, worst_angle * 180 / M_PI);
  EXPECT_LT(worst, 0.003);
  EXPECT_LT(rms_angle, 0.02);
  EXPECT_LT(worst_angle, 0.045);
}

TEST(Tracker, MarkerLeavingAndReenteringTheViewIsStaleThenRecovered) {
  const TrackerOptions o = SingleMarkerOptions("green");
  // From t = 0 (in view) through t = 1..3 (out of view) to t = 4 (back).
  const std::vector<Step> steps = RunScene(LeaveReenterScene(), o, static_cast<int>(4.2 * kFps));
  bool was_stale = false;
  for (size_t k = 0; k < steps.size(); ++k) {
    const double t = k / kFps;
    const ObjectPose* p = steps[k].poses.Find("ball");
    if (t > 1.5 && t < 2.5) {
      EXPECT_FALSE(p->tracked) << "t=" << t;
      EXPECT_GT(p->stale_age_s, 0.0);
      was_stale = true;
    }
    if (t > 3.8) {
      EXPECT_TRUE(p->tracked) << "t=" << t;
      const Eigen::Vector3d truth = steps[k].truth.FindMarker("ball.green")->centre_in_world;
      EXPECT_LT((p->world_from_object.translation - truth).norm(), 0.003) << "t=" << t;
    }
  }
  EXPECT_TRUE(was_stale);
}

TEST(Tracker, OcclusionInOneCameraGoesStaleThenRecovers) {
  // head.red is covered in camera 1 during [1, 2) s: two markers are left,
  // too few for 6-DoF, so the head keeps its last pose flagged stale.
  const std::vector<Step> steps =
      RunScene(OcclusionScene(1, 1.0, 2.0), HeadOptions(), static_cast<int>(1.4 * kFps), 0.8);
  for (size_t k = 0; k < steps.size(); ++k) {
    const double t = 0.8 + k / kFps;
    const ObjectPose* head = steps[k].poses.Find("head");
    if (t > 1.05 && t < 1.95) {
      EXPECT_FALSE(head->tracked) << "t=" << t;
      EXPECT_NEAR(head->stale_age_s, t - 1.0, 0.05) << "t=" << t;
    }
    if (t > 2.05) {
      EXPECT_TRUE(head->tracked) << "t=" << t;
      EXPECT_LT(HeadError(steps[k]), 0.003) << "t=" << t;
    }
  }
}

TEST(Tracker, SameColouredDistractorInOneCameraIsIgnored) {
  SyntheticRig probe(SyntheticRigOptions{}, EmptyScene());
  const std::vector<Step> steps = RunScene(DistractorScene(probe.rig(), 0), HeadOptions(), 60);
  for (const Step& s : steps) {
    ASSERT_TRUE(s.poses.Find("head")->tracked);
    EXPECT_LT(HeadError(s), 0.003);
  }
}

TEST(Tracker, IlluminationChangeAndColourCastKeepTheHead) {
  // 30 % darker from t = 0.5 s, a colour cast on top from t = 1.0 s.
  const std::vector<Step> steps =
      RunScene(IlluminationScene(0.5, 0.7, 1.0, {0.8, 1.0, 1.25}), HeadOptions(), 120);
  int tracked = 0;
  for (const Step& s : steps) {
    if (!s.poses.Find("head")->tracked) continue;
    ++tracked;
    EXPECT_LT(HeadError(s), 0.003);
  }
  EXPECT_GE(tracked, 117);  // a frame or two may be lost at the step change
  // In the last frames, under both changes, every frame is tracked.
  for (size_t k = steps.size() - 20; k < steps.size(); ++k)
    EXPECT_TRUE(steps[k].poses.Find("head")->tracked) << k;
}

TEST(Tracker, MarkerThatStopsMovingIsKept) {
  const TrackerOptions o = SingleMarkerOptions("blue");
  // Moving until t = 1 s, then still for 2 s: long after the motion filter
  // has absorbed it into the background.
  const std::vector<Step> steps = RunScene(StopScene(1.0), o, static_cast<int>(3 * kFps));
  for (size_t k = 0; k < steps.size(); ++k) {
    const ObjectPose* p = steps[k].poses.Find("ball");
    ASSERT_TRUE(p->tracked) << "frame " << k;
    const Eigen::Vector3d truth = steps[k].truth.FindMarker("ball.blue")->centre_in_world;
    EXPECT_LT((p->world_from_object.translation - truth).norm(), 0.003) << "frame " << k;
  }
}

TEST(Tracker, DeterministicBitForBit) {
  const std::vector<Step> a = RunScene(DefaultScene(), HeadOptions(), 20);
  const std::vector<Step> b = RunScene(DefaultScene(), HeadOptions(), 20);
  for (size_t k = 0; k < a.size(); ++k) {
    for (size_t i = 0; i < a[k].poses.objects.size(); ++i) {
      EXPECT_EQ(a[k].poses.objects[i].world_from_object.translation,
                b[k].poses.objects[i].world_from_object.translation);
      EXPECT_EQ(a[k].poses.objects[i].world_from_object.rotation.coeffs(),
                b[k].poses.objects[i].world_from_object.rotation.coeffs());
    }
  }
}

TEST(Tracker, OptionsNameTheWrongField) {
  TrackerOptions o = HeadOptions();
  o.objects[0].markers[2] = "head.violet";
  EXPECT_EQ(o.Check().message(), "objects[0].markers[2]: no marker named 'head.violet'");
  o = HeadOptions();
  o.objects[0].positions.pop_back();
  EXPECT_EQ(o.Check().message(), "objects[0].positions: need one position per marker (3)");
  o = HeadOptions();
  o.front_end.motion.still_y = o.front_end.motion.history_x + 1;
  EXPECT_NE(o.Check().message().find("motion.still_y"), std::string::npos);
  o = HeadOptions();
  o.objects[1].markers = {"head.red"};
  EXPECT_NE(o.Check().message().find("already belongs to objects[0]"), std::string::npos);
}

}  // namespace
}  // namespace cvbar

namespace cvbar {
namespace {

TEST(Tracker, HeadGivesBothEyesIpdApart) {
  SyntheticRig rig(SyntheticRigOptions{}, DefaultScene());
  auto tracker = Tracker::Create(HeadOptions(), rig.rig()).value();
  const PoseFrame p = tracker->Process(test::RenderSet(rig, 0.5, 30));
  const ObjectPose* left = p.Find("head.left_eye");
  const ObjectPose* right = p.Find("head.right_eye");
  ASSERT_TRUE(left && right);
  EXPECT_TRUE(left->tracked);
  EXPECT_NEAR((right->world_from_object.translation - left->world_from_object.translation).norm(),
              0.064, 1e-9);
  const GroundTruth t = rig.Truth(0.5);
  EXPECT_LT((left->world_from_object.translation - t.left_eye_in_world).norm(), 0.005);
  EXPECT_LT((right->world_from_object.translation - t.right_eye_in_world).norm(), 0.005);
  const std::vector<ObjectInfo> objects = tracker->Objects();
  ASSERT_EQ(objects.size(), 4u);
  // The head is a rigid body: its description carries the marker layout.
  const TrackerOptions options = HeadOptions();
  const ObjectSpec& spec = options.objects[0];
  EXPECT_EQ(objects[0].dof, 6);
  ASSERT_EQ(objects[0].markers_in_object.size(), spec.positions.size());
  for (size_t i = 0; i < spec.positions.size(); ++i)
    EXPECT_TRUE(objects[0].markers_in_object[i].isApprox(spec.positions[i]));
  EXPECT_TRUE(objects[2].markers_in_object.empty());  // an eye
}

// Collects warnings while alive (SetLogSinkForTest), restores stderr after.
class CapturedWarnings {
 public:
  CapturedWarnings() {
    SetLogSinkForTest([this](LogLevel level, const std::string& module, const std::string& msg) {
      if (level == LogLevel::kWarn) lines_.push_back(module + ": " + msg);
    });
  }
  ~CapturedWarnings() { SetLogSinkForTest(nullptr); }
  const std::vector<std::string>& lines() const { return lines_; }

 private:
  std::vector<std::string> lines_;
};

TEST(Tracker, WrongSizeFramesAreSkippedCountedAndWarnedOncePerCamera) {
  SyntheticRig rig(SyntheticRigOptions{}, DefaultScene());
  auto tracker = Tracker::Create(HeadOptions(), rig.rig()).value();
  const CameraModel& right = rig.rig().cameras[1];
  constexpr int kBad = 7;
  CapturedWarnings warnings;
  for (int k = 0; k < kBad + 3; ++k) {
    FrameSet set = test::RenderSet(rig, k / kFps, static_cast<uint64_t>(k));
    if (k < kBad) {  // camera 1 switched to half resolution for a while
      cv::resize(set.frames[1].image, set.frames[1].image, cv::Size(), 0.5, 0.5);
      set.frames[1].origin = "frames/right_" + std::to_string(k) + ".png";
    }
    tracker->Process(set);
  }
  EXPECT_EQ(tracker->stats().camera_bad_size_frames, (std::vector<int>{0, kBad}));
  EXPECT_EQ(tracker->stats().camera_missing_frames, (std::vector<int>{0, 0}));
  ASSERT_EQ(warnings.lines().size(), 1u);
  const std::string& w = warnings.lines()[0];
  for (const std::string& part :
       {"camera '" + right.name + "'",
        std::to_string(right.width / 2) + "x" + std::to_string(right.height / 2),
        std::to_string(right.width) + "x" + std::to_string(right.height),
        std::string("(frames/right_0.png)")}) {
    EXPECT_NE(w.find(part), std::string::npos) << part << " not in: " << w;
  }
  // Once the size is right again the camera is used: the head is tracked.
  const PoseFrame p =
      tracker->Process(test::RenderSet(rig, (kBad + 3) / kFps, static_cast<uint64_t>(kBad + 3)));
  EXPECT_TRUE(p.Find("head")->tracked);
}

}  // namespace
}  // namespace cvbar
