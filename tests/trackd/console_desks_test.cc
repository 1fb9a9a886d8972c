// Calibrating from the console of a running daemon: on the synthetic rig's
// board scene, camera 0's calibration is collected from the live frames,
// run, reported and accepted through the routes; the simulated canvas
// calibration runs with progress and its pictures and file come back.
#include <opencv2/imgcodecs.hpp>

#include "tests/trackd/console_daemon.h"

namespace cvbar {
namespace {

using test::Answer;
using test::Call;
using test::kControl;
using test::kRead;

// The "calib" or "canvas" block of a state read over /api/calib/start's
// answers is not enough: poll the state through the WebSocket.
class ConsoleBoard : public test::ConsoleDaemon {
 protected:
  std::string Scenario() const override { return "board"; }
  // The next state message's `block`.
  std::optional<JsonValue> Block(consoletest::WsClient& ws, const std::string& block) {
    for (int i = 0; i < 100; ++i) {
      std::optional<consoletest::WsClient::Message> m = ws.Read(10.0);
      if (!m) return std::nullopt;
      if (m->binary) continue;
      Result<JsonValue> v = ParseJson(m->data);
      if (!v.ok() || v->Find(block) == nullptr) continue;
      return *v->Find(block);
    }
    return std::nullopt;
  }
};

TEST_F(ConsoleBoard, CalibratesACameraFromItsLiveFrames) {
  EXPECT_EQ(Call(port_, "POST", "/api/calib/start", R"({"camera":0,"views":6})", kRead).status,
            403);
  EXPECT_EQ(Call(port_, "POST", "/api/calib/start", R"({"camera":3})", kControl).status, 400);
  EXPECT_EQ(Call(port_, "GET", "/api/calib/report.png", "", kRead).status, 409) << "no result yet";
  const Answer start =
      Call(port_, "POST", "/api/calib/start", R"({"camera":0,"views":6})", kControl);
  ASSERT_EQ(start.status, 200) << start.body;
  consoletest::WsClient ws;
  ASSERT_FALSE(ws.Connect(port_, "/ws", {{"Authorization", std::string("Bearer ") + kRead}}));
  // The board holds still in a new pose every 1.4 s of scene time.
  std::optional<JsonValue> calib;
  int kept = 0, max_still = 0;
  for (int i = 0; i < 2000; ++i) {
    calib = Block(ws, "calib");
    ASSERT_TRUE(calib);
    kept = calib->Find("kept") ? static_cast<int>(calib->Find("kept")->number()) : 0;
    if (calib->Find("still_frames"))
      max_still = std::max(max_still, static_cast<int>(calib->Find("still_frames")->number()));
    if (kept >= 6) break;
  }
  ASSERT_GE(kept, 6) << "views kept from the live frames";
  EXPECT_GT(max_still, 0) << "hold-still progress shown";
  EXPECT_EQ(calib->GetString("state", 16).value(), "ready");
  ASSERT_EQ(Call(port_, "POST", "/api/calib/run", "", kControl).status, 200);
  for (int i = 0; i < 400; ++i) {
    calib = Block(ws, "calib");
    ASSERT_TRUE(calib);
    const std::string state = calib->GetString("state", 16).value();
    if (state == "done" || state == "failed") break;
  }
  ASSERT_EQ(calib->GetString("state", 16).value(), "done")
      << calib->GetStringOr("error", 999, "").value();
  const JsonValue* result = calib->Find("result");
  ASSERT_NE(result, nullptr);
  // The synthetic camera: fx = fy = 600, principal point (319.5, 239.5).
  EXPECT_NEAR(result->Find("fx")->number(), 600.0, 12.0);
  EXPECT_NEAR(result->Find("cx")->number(), 319.5, 8.0);
  EXPECT_LT(result->Find("rms_px")->number(), 0.5);
  const Answer report = Call(port_, "GET", "/api/calib/report.png", "", kRead);
  ASSERT_EQ(report.status, 200);
  const cv::Mat png =
      cv::imdecode(std::vector<uint8_t>(report.body.begin(), report.body.end()), cv::IMREAD_COLOR);
  EXPECT_FALSE(png.empty());
  const Answer accepted = Call(port_, "POST", "/api/calib/accept", "", kControl);
  ASSERT_EQ(accepted.status, 200) << accepted.body;
  const std::string written = ParseJson(accepted.body).value().GetString("written", 4096).value();
  EXPECT_TRUE(std::filesystem::exists(written)) << written;
  EXPECT_EQ(std::filesystem::path(written).parent_path(), std::filesystem::path(dir_.path()))
      << "beside the config file";
}

TEST_F(ConsoleBoard, RunsTheSimulatedCanvasCalibration) {
  const Answer start = Call(port_, "POST", "/api/canvas/start", "{}", kControl);
  ASSERT_EQ(start.status, 200) << start.body;
  EXPECT_EQ(Call(port_, "POST", "/api/canvas/start", "{}", kControl).status, 409)
      << "one run at a time";
  consoletest::WsClient ws;
  ASSERT_FALSE(ws.Connect(port_, "/ws", {{"Authorization", std::string("Bearer ") + kRead}}));
  std::optional<JsonValue> canvas;
  double last_step = 0;
  bool monotonic = true;
  for (int i = 0; i < 4000; ++i) {
    canvas = Block(ws, "canvas");
    ASSERT_TRUE(canvas);
    const double step = canvas->Find("step") ? canvas->Find("step")->number() : 0;
    monotonic &= step >= last_step;
    last_step = step;
    const std::string state = canvas->GetString("state", 16).value();
    if (state == "done" || state == "failed") break;
  }
  ASSERT_EQ(canvas->GetString("state", 16).value(), "done")
      << canvas->GetStringOr("error", 999, "").value();
  EXPECT_TRUE(monotonic) << "progress never goes back";
  EXPECT_EQ(last_step, canvas->Find("steps")->number());
  for (const char* png : {"/api/canvas/usable.png", "/api/canvas/displacement.png?projector=1"}) {
    const Answer a = Call(port_, "GET", png, "", kRead);
    ASSERT_EQ(a.status, 200) << png;
    EXPECT_FALSE(
        cv::imdecode(std::vector<uint8_t>(a.body.begin(), a.body.end()), cv::IMREAD_COLOR).empty());
  }
  EXPECT_EQ(Call(port_, "GET", "/api/canvas/displacement.png?projector=9", "", kRead).status, 400);
  const Answer accepted = Call(port_, "POST", "/api/canvas/accept", "", kControl);
  ASSERT_EQ(accepted.status, 200) << accepted.body;
  EXPECT_TRUE(std::filesystem::exists(dir_.File("canvas.yml")));
  EXPECT_EQ(ParseJson(accepted.body).value().GetString("written", 4096).value(),
            dir_.File("canvas.yml"))
      << "the answer is the state after the write";
}

}  // namespace
}  // namespace cvbar
