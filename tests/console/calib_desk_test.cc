// CalibDesk on the synthetic rig's "board" scenario: frames rendered at a
// sequence of scene times are offered as the console would; views are kept
// only while the board holds still, each a new pose; the coverage counts
// their corners; the calibration finds the synthetic camera's intrinsics;
// the report decodes; Accept writes a file the reader loads back; bad
// input and too few views fail with one clear line.
#include "server/console/calib_desk.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "calib/calibration_files.h"
#include "server/console/json_reader.h"
#include "server/sim/synthetic_rig.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

using testing_util::TempDir;

constexpr double kMove = 0.6, kHold = 0.8;

// The member at a dotted path ("result.fx") of the desk's JSON state
// (which must parse), or null when absent.
JsonValue At(const std::string& json, const std::string& path) {
  Result<JsonValue> root = ParseJson(json);
  EXPECT_TRUE(root.ok()) << root.status().message() << ": " << json;
  if (!root.ok()) return JsonValue();
  JsonValue v = *root;
  for (size_t at = 0; at <= path.size();) {
    const size_t dot = std::min(path.find('.', at), path.size());
    const JsonValue* next = v.Find(path.substr(at, dot - at));
    if (!next) return JsonValue();
    JsonValue member = *next;  // not v = *next: *next lives inside v
    v = std::move(member);
    at = dot + 1;
  }
  return v;
}
double Field(const std::string& json, const std::string& path) {
  const JsonValue v = At(json, path);
  return v.type() == JsonValue::Type::kNumber ? v.number() : NAN;
}
std::string Text(const std::string& json, const std::string& path) {
  return At(json, path).string();
}
std::vector<int> Cells(const std::string& json) {
  std::vector<int> out;
  const JsonValue cells = At(json, "coverage.cells");
  for (const JsonValue& c : cells.items()) out.push_back(static_cast<int>(c.number()));
  return out;
}

class CalibDeskTest : public ::testing::Test {
 protected:
  CalibDeskTest()
      : rig_(SyntheticRigOptions{},
             SceneByName("board", MakeSyntheticCameras(SyntheticRigOptions{})).value()) {}

  CalibDeskOptions Options() const {
    CalibDeskOptions o;
    o.cameras = {"left", "right"};
    o.rig_path = dir_ / "{camera}.yml";
    return o;
  }
  Rigid3d BoardPose(double t) const { return rig_.Truth(t).FindProp("board")->world_from_prop; }
  // Renders camera `camera` at `hz` from t0 for `frames` frames, offering
  // each and waiting for its detection; the times at which a view was kept.
  std::vector<double> Feed(CalibDesk* desk, int camera, double t0, int frames, double hz,
                           int stop_at_kept = 1 << 30) {
    std::vector<double> kept_at;
    int kept = static_cast<int>(Field(desk->StateJson(), "kept"));
    for (int k = 0; k < frames && kept < stop_at_kept; ++k) {
      const double t = t0 + k / hz;
      desk->Offer(camera, rig_.RenderCamera(camera, t, static_cast<uint64_t>(k)),
                  static_cast<int64_t>(t * 1e9));
      desk->WaitIdle();
      const std::string json = desk->StateJson();
      const int now = static_cast<int>(Field(json, "kept"));
      detect_ms_.push_back(Field(json, "detect_ms"));
      if (now > kept) kept_at.push_back(t);
      kept = now;
    }
    return kept_at;
  }
  std::string WaitDone(CalibDesk* desk) {
    for (int i = 0; i < 6000; ++i) {  // the calibration takes ~0.1-1 s; no deadline asserted
      const std::string state = Text(desk->StateJson(), "state");
      if (state != "calibrating") return state;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return "calibrating";
  }

  TempDir dir_;
  SyntheticRig rig_;
  std::vector<double> detect_ms_;  // each fed frame's detection, for the printout
};

TEST_F(CalibDeskTest, KeepsStillDistinctViewsAndCalibratesTheCamera) {
  CalibDesk desk(Options());
  ASSERT_TRUE(desk.Start(0, 12, {640, 480}).ok());
  EXPECT_EQ(Text(desk.StateJson(), "state"), "collecting");
  const std::vector<double> kept_at = Feed(&desk, 0, 0.0, 400, 10.0, 12);
  const std::string json = desk.StateJson();
  ASSERT_EQ(kept_at.size(), 12u) << json;
  EXPECT_EQ(Text(json, "state"), "ready");
  // Each view was kept while the board held still, in a hold of its own.
  std::vector<Rigid3d> poses;
  for (double t : kept_at) {
    const Rigid3d p = BoardPose(t), before = BoardPose(t - 0.15);
    EXPECT_LT((p.translation - before.translation).norm(), 1e-12) << "kept at " << t << " s";
    for (const Rigid3d& q : poses)
      EXPECT_GT((p.translation - q.translation).norm() + p.rotation.angularDistance(q.rotation),
                0.02)
          << "kept at " << t << " s: a pose already kept";
    poses.push_back(p);
  }
  // Coverage: every kept corner counted once, spread over the image.
  const std::vector<int> cells = Cells(json);
  ASSERT_EQ(cells.size(), 48u);
  int sum = 0, used = 0;
  for (int n : cells) sum += n, used += n > 0;
  EXPECT_EQ(sum, 12 * 54);
  EXPECT_GE(used, 12);
  EXPECT_EQ(Field(json, "still_needed"), 3);
  std::vector<double> ms = detect_ms_;
  std::sort(ms.begin(), ms.end());
  std::printf(
      "12 views kept by t = %.1f s (%zu frames), %d of 48 cells covered, detection "
      "median %.1f ms, max %.1f ms\n",
      kept_at.back(), ms.size(), used, ms[ms.size() / 2], ms.back());

  ASSERT_TRUE(desk.Run().ok());
  ASSERT_EQ(WaitDone(&desk), "done") << desk.StateJson();
  const std::string done = desk.StateJson();
  // The synthetic camera: f = 600 px, principal point at the image centre.
  EXPECT_NEAR(Field(done, "result.fx"), 600.0, 600.0 * 0.02) << done;
  EXPECT_NEAR(Field(done, "result.fy"), 600.0, 600.0 * 0.02) << done;
  EXPECT_NEAR(Field(done, "result.cx"), 319.5, 4.0) << done;
  EXPECT_NEAR(Field(done, "result.cy"), 239.5, 4.0) << done;
  EXPECT_LT(Field(done, "result.rms_px"), 0.3) << done;
  const double uncertainty = Field(done, "result.uncertainty_px");
  EXPECT_GT(uncertainty, 0) << done;
  EXPECT_LT(uncertainty, 2.0) << done;
  std::printf("fx %.2f fy %.2f cx %.2f cy %.2f rms %.3f px, uncertainty %.3f px, %.2f s\n",
              Field(done, "result.fx"), Field(done, "result.fy"), Field(done, "result.cx"),
              Field(done, "result.cy"), Field(done, "result.rms_px"), uncertainty,
              Field(done, "result.seconds"));

  Result<std::string> png = desk.ReportPng();
  ASSERT_TRUE(png.ok()) << png.status().message();
  const cv::Mat report =
      cv::imdecode(std::vector<uchar>(png->begin(), png->end()), cv::IMREAD_COLOR);
  EXPECT_FALSE(report.empty());

  Result<std::string> written = desk.Accept();
  ASSERT_TRUE(written.ok()) << written.status().message();
  EXPECT_EQ(*written, dir_ / "left.yml");
  EXPECT_EQ(Text(desk.StateJson(), "written"), *written);
  Result<CameraCalibration> back = LoadCameraCalibration(*written);
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_NEAR(back->camera_matrix.at<double>(0, 0), Field(done, "result.fx"), 1e-3);
  EXPECT_NEAR(back->camera_matrix.at<double>(1, 1), Field(done, "result.fy"), 1e-3);
  EXPECT_NEAR(back->camera_matrix.at<double>(0, 2), Field(done, "result.cx"), 1e-3);
  EXPECT_NEAR(back->camera_matrix.at<double>(1, 2), Field(done, "result.cy"), 1e-3);
  EXPECT_EQ(back->image_size, cv::Size(640, 480));

  desk.Discard();
  EXPECT_EQ(Text(desk.StateJson(), "state"), "idle");
  EXPECT_FALSE(desk.ReportPng().ok());
}

TEST_F(CalibDeskTest, RunWithTooFewViewsSaysSo) {
  CalibDesk desk(Options());
  ASSERT_TRUE(desk.Start(1, 10, {640, 480}).ok());
  // One hold of the right camera: one view.
  EXPECT_EQ(Feed(&desk, 1, kMove, 8, 10.0).size(), 1u);
  const Status st = desk.Run();
  EXPECT_EQ(st.code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(st.message(), "calib run: 1 views kept, need at least 5");
  EXPECT_EQ(Text(desk.StateJson(), "state"), "collecting");
  const JsonValue view_list = At(desk.StateJson(), "views");
  const std::vector<JsonValue>& views = view_list.items();
  ASSERT_EQ(views.size(), 1u);
  EXPECT_EQ(views[0].Find("name")->string(), "right#view 0");
  EXPECT_EQ(views[0].Find("corners")->number(), 54);
  // Frames of the other camera, of another size: not taken.
  desk.Offer(0, rig_.RenderCamera(0, kMove + 0.5, 1), 0);
  desk.Offer(1, cv::Mat(240, 320, CV_8UC3, cv::Scalar::all(0)), 0);
  desk.WaitIdle();
  EXPECT_EQ(Field(desk.StateJson(), "frames.bad"), 1);
  EXPECT_FALSE(desk.Accept().ok());
}

TEST_F(CalibDeskTest, DropsFramesWhileADetectionRuns) {
  CalibDesk desk(Options());
  ASSERT_TRUE(desk.Start(0, 5, {640, 480}).ok());
  const cv::Mat frame = rig_.RenderCamera(0, kMove + 0.4, 3);
  for (int k = 0; k < 10; ++k) desk.Offer(0, frame, k);
  desk.WaitIdle();
  const std::string json = desk.StateJson();
  EXPECT_EQ(Field(json, "frames.offered"), 10);
  EXPECT_EQ(Field(json, "frames.detected") + Field(json, "frames.dropped"), 10) << json;
  EXPECT_GE(Field(json, "frames.dropped"), 1) << json;  // a VGA detection outlasts 9 copies
  EXPECT_TRUE(At(json, "board_found").boolean()) << json;
}

TEST_F(CalibDeskTest, BadStartsAreOneLine) {
  CalibDesk desk(Options());
  const Status camera = desk.Start(2, 10, {640, 480});
  EXPECT_EQ(camera.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(camera.message(), "calib start: camera 2: must be in [0, 2)");
  const Status few = desk.Start(0, 4, {640, 480});
  EXPECT_EQ(few.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(few.message(), "calib start: views 4: must be in [5, 1000]");
  EXPECT_EQ(desk.Start(0, 1001, {640, 480}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(desk.Start(0, 10, {0, 0}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(Text(desk.StateJson(), "state"), "idle");
  EXPECT_EQ(desk.Run().code(), StatusCode::kFailedPrecondition);
  CalibDeskOptions bad = Options();
  bad.coverage_cols = 0;
  EXPECT_EQ(bad.Check().code(), StatusCode::kInvalidArgument);
  desk.Stop();
  EXPECT_EQ(desk.Start(0, 10, {640, 480}).code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace cvbar
