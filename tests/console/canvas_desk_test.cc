// CanvasDesk on the simulated projector rig, small so that a run takes
// seconds: progress, the usable area, the PNGs, Accept's file, the
// patterns-folder path on the same captures, cancellation, refusals and
// one-line errors. Prints how long the runs took through the desk.
#include "server/console/canvas_desk.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <thread>
#include <vector>

#include "server/sim/canvas_rig.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

using testing_util::TempDir;

CanvasCommandOptions SmallRun() {
  CanvasCommandOptions o;
  o.projector_size = cv::Size(256, 192);
  o.sim_camera_size = cv::Size(480, 360);
  return o;
}

// The number after "key": at or after `from` in a JSON text; NaN if absent.
double Number(const std::string& json, const std::string& key, size_t from = 0) {
  const size_t k = json.find("\"" + key + "\":", from);
  if (k == std::string::npos) return std::nan("");
  return std::strtod(json.c_str() + k + key.size() + 3, nullptr);
}
// The string after "key": (no escapes in the values tested).
std::string Text(const std::string& json, const std::string& key) {
  const size_t k = json.find("\"" + key + "\":\"");
  if (k == std::string::npos) return "<absent>";
  const size_t b = k + key.size() + 4;
  return json.substr(b, json.find('"', b) - b);
}

struct Waited {
  std::string json;
  std::vector<int> steps, totals;
  double seconds = 0;  // measured here, start to the end of the poll
};

// Polls StateJson every 2 ms until it leaves "running" (generous deadline).
Waited WaitWhileRunning(const CanvasDesk& desk) {
  Waited w;
  const auto t0 = std::chrono::steady_clock::now();
  const auto deadline = t0 + std::chrono::minutes(5);
  for (;;) {
    w.json = desk.StateJson();
    w.steps.push_back(static_cast<int>(Number(w.json, "step")));
    w.totals.push_back(static_cast<int>(Number(w.json, "steps")));
    if (Text(w.json, "state") != "running" || std::chrono::steady_clock::now() > deadline) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  w.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return w;
}

// An image decoded from PNG bytes, and whether it has more than one value.
cv::Mat Decode(const std::string& png) {
  return cv::imdecode(
      cv::Mat(1, static_cast<int>(png.size()), CV_8U, const_cast<char*>(png.data())),
      cv::IMREAD_UNCHANGED);
}
bool NotConstant(const cv::Mat& image) {
  cv::Mat grey;
  cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  double lo = 0, hi = 0;
  cv::minMaxLoc(grey, &lo, &hi);
  return hi > lo;
}

TEST(CanvasDesk, SimulatedRunCountsUpAndYieldsTheAreaImagesAndFile) {
  TempDir d;
  const std::string out = d / "canvas.yml";
  CanvasDesk desk({.output_path = out, .work_folder = d / "work"});
  EXPECT_EQ(Text(desk.StateJson(), "state"), "idle");
  ASSERT_TRUE(desk.StartSimulated(SmallRun()).ok());
  // Refused while running (a run takes at least a second at this size).
  EXPECT_EQ(desk.StartSimulated(SmallRun()).code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(desk.StartFromPatterns(d.path(), out).code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(desk.UsablePng().status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(desk.Accept().code(), StatusCode::kFailedPrecondition);
  const Waited w = WaitWhileRunning(desk);
  ASSERT_EQ(Text(w.json, "state"), "done") << w.json;
  std::printf(
      "simulated run through the desk (2 x 256x192 projectors, 480x360 camera): %.2f s "
      "(desk: %.3f s), %zu polls\n",
      w.seconds, Number(w.json, "seconds"), w.steps.size());
  EXPECT_EQ(Text(w.json, "error"), "");
  EXPECT_EQ(Text(w.json, "source"), "simulated");
  EXPECT_EQ(Text(w.json, "stage"), "maps");
  EXPECT_EQ(Number(w.json, "projectors"), 2);
  PatternSet set;
  set.width = 256;
  set.height = 192;
  const int total = 2 * static_cast<int>(set.Names().size()) + 3 * 2;
  for (size_t i = 1; i < w.steps.size(); ++i) EXPECT_LE(w.steps[i - 1], w.steps[i]);
  for (int t : w.totals) EXPECT_TRUE(t == 0 || t == total) << t;
  EXPECT_EQ(w.steps.back(), total);
  EXPECT_EQ(w.totals.back(), total);
  EXPECT_GT(w.steps.size(), 2u);  // it was seen running

  // The usable rectangle: non-empty, on the 2 x 1.5 m canvas (centre at 0).
  const size_t usable = w.json.find("\"usable\":");
  const double x = Number(w.json, "x", usable), y = Number(w.json, "y", usable);
  const double width = Number(w.json, "width", usable), height = Number(w.json, "height", usable);
  EXPECT_GT(width, 0.5);
  EXPECT_GT(height, 0.5);
  EXPECT_GE(x, -1.0);
  EXPECT_LE(x + width, 1.0);
  EXPECT_GE(y, -0.75);
  EXPECT_LE(y + height, 0.75);
  // Per projector: its frame and the usable cells' pixels inside it.
  size_t at = w.json.find("\"projector_areas\":");
  ASSERT_NE(at, std::string::npos) << w.json;
  for (int p = 0; p < 2; ++p) {
    at = w.json.find("\"name\":\"p" + std::to_string(p) + "\"", at);
    ASSERT_NE(at, std::string::npos) << w.json;
    EXPECT_EQ(Number(w.json, "width", at), 256);
    EXPECT_EQ(Number(w.json, "height", at), 192);
    const size_t u = w.json.find("\"usable\":", at);
    const double ux = Number(w.json, "x", u), uy = Number(w.json, "y", u);
    const double uw = Number(w.json, "width", u), uh = Number(w.json, "height", u);
    EXPECT_GT(uw, 50) << w.json;
    EXPECT_GT(uh, 50) << w.json;
    EXPECT_GE(ux, -0.5);
    EXPECT_GE(uy, -0.5);
    EXPECT_LE(ux + uw, 255.5);
    EXPECT_LE(uy + uh, 191.5);
    EXPECT_GT(Number(w.json, "valid_cells", at), 0);
    EXPECT_GT(Number(w.json, "displacement_max_px", at), 0);
  }

  // The images.
  Result<std::string> usable_png = desk.UsablePng();
  ASSERT_TRUE(usable_png.ok()) << usable_png.status().message();
  const cv::Mat usable_image = Decode(*usable_png);
  EXPECT_EQ(usable_image.size(), cv::Size(480, 360));
  EXPECT_EQ(usable_image.channels(), 3);
  EXPECT_TRUE(NotConstant(usable_image));
  EXPECT_EQ(desk.DisplacementPng(2).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(desk.DisplacementPng(-1).status().code(), StatusCode::kInvalidArgument);

  // Accept: the file loads, with the grid the displacement images show.
  ASSERT_TRUE(desk.Accept().ok());
  EXPECT_EQ(Text(desk.StateJson(), "written"), out);
  Result<CanvasCalibration> file = LoadCanvasCalibration(out);
  ASSERT_TRUE(file.ok()) << file.status().message();
  ASSERT_EQ(file->projectors.size(), 2u);
  EXPECT_NEAR(file->width_m(), width, 1e-3);
  for (int p = 0; p < 2; ++p) {
    Result<std::string> png = desk.DisplacementPng(p);
    ASSERT_TRUE(png.ok()) << png.status().message();
    const cv::Mat image = Decode(*png);
    EXPECT_EQ(image.size(), file->projectors[p].canvas_to_projector.size());
    EXPECT_EQ(image.channels(), 3);
    EXPECT_TRUE(NotConstant(image));
  }
  for (const auto& entry : std::filesystem::directory_iterator(d.path()))
    EXPECT_TRUE(entry.path() == out || entry.path() == d / "work") << entry.path();

  // The same captures as a patterns folder: the same usable area.
  const std::string caps = d / "work/simulated";
  ASSERT_TRUE(desk.StartFromPatterns(caps, caps + "/camera_rig.yaml", SmallRun()).ok());
  const Waited again = WaitWhileRunning(desk);
  ASSERT_EQ(Text(again.json, "state"), "done") << again.json;
  std::printf("the same captures as a patterns folder through the desk: %.2f s\n", again.seconds);
  EXPECT_EQ(Text(again.json, "source"), "patterns");
  EXPECT_EQ(again.totals.back(), 6);
  EXPECT_EQ(Number(again.json, "width", again.json.find("\"usable\":")), width);
  desk.Discard();
  EXPECT_EQ(Text(desk.StateJson(), "state"), "idle");
  EXPECT_EQ(desk.UsablePng().status().code(), StatusCode::kFailedPrecondition);
}

TEST(CanvasDesk, StopCancelsARunAtItsNextStep) {
  TempDir d;
  CanvasDesk desk({.output_path = d / "canvas.yml", .work_folder = d / "work"});
  ASSERT_TRUE(desk.StartSimulated(SmallRun()).ok());
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::minutes(2);
  while (Number(desk.StateJson(), "step") < 1 && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  desk.Stop();
  const std::string json = desk.StateJson();
  EXPECT_EQ(Text(json, "state"), "failed") << json;
  EXPECT_EQ(Text(json, "error"), "canvas: cancelled");
  EXPECT_LT(Number(json, "step"), Number(json, "steps"));
  EXPECT_EQ(desk.Accept().code(), StatusCode::kFailedPrecondition);
  EXPECT_FALSE(std::filesystem::exists(d / "canvas.yml"));
  // A new run starts after a cancelled one; the destructor cancels it.
  EXPECT_TRUE(desk.StartSimulated(SmallRun()).ok());
}

TEST(CanvasDesk, BadFolderCameraOrOptionsFailInOneLineNamingThem) {
  TempDir d;
  CanvasDesk desk({.output_path = d / "canvas.yml", .work_folder = {}});
  Status s = desk.StartFromPatterns(d / "nope", d / "rig.yaml", SmallRun());
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), d / "nope" + ": not a folder (of pattern captures)");
  // A camera file that is not there: the run fails naming it.
  std::filesystem::create_directories(d / "caps");
  ASSERT_TRUE(desk.StartFromPatterns(d / "caps", d / "rig.yaml", SmallRun()).ok());
  Waited w = WaitWhileRunning(desk);
  EXPECT_EQ(Text(w.json, "state"), "failed");
  EXPECT_NE(Text(w.json, "error").find(d / "rig.yaml"), std::string::npos) << w.json;
  // A real camera, an empty folder: the first missing capture is named.
  CanvasRigOptions ro;
  ro.camera_width = 480;
  ro.camera_height = 360;
  const CanvasRig rig(ro);
  Rig r;
  r.cameras = {rig.camera(), rig.projectors()[0]};
  ASSERT_TRUE(SaveRig(r, d / "rig.yaml").ok());
  ASSERT_TRUE(desk.StartFromPatterns(d / "caps", d / "rig.yaml", SmallRun()).ok());
  w = WaitWhileRunning(desk);
  EXPECT_EQ(Text(w.json, "state"), "failed");
  const std::string error = Text(w.json, "error");
  EXPECT_EQ(error.find(d / "caps/p0_white.png"), 0u) << error;
  EXPECT_EQ(error.find('\n'), std::string::npos);
  EXPECT_EQ(error.find("\\n"), std::string::npos);
  // Options: the field named, nothing started.
  CanvasCommandOptions bad = SmallRun();
  bad.projectors = 5;
  s = desk.StartSimulated(bad);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("--projectors"), std::string::npos) << s.message();
  CanvasDesk nowhere({});
  s = nowhere.StartSimulated(SmallRun());
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message().find("output_path: "), 0u) << s.message();
  EXPECT_EQ(Text(nowhere.StateJson(), "state"), "idle");
}

}  // namespace
}  // namespace cvbar
