// The operator console served by a running daemon on the synthetic rig:
// tokens and roles (401, 403), live state and camera images over the
// WebSocket, and a teach from a console click that changes the daemon's
// config file -- while the daemon keeps tracking.
#include <opencv2/imgcodecs.hpp>

#include "tests/trackd/console_daemon.h"

namespace cvbar {
namespace {

using test::Answer;
using test::Call;
using test::ConsoleDaemon;
using test::kControl;
using test::kRead;
using test::SplitImage;

TEST_F(ConsoleDaemon, TokensAndRolesGuardEveryRoute) {
  EXPECT_EQ(Call(port_, "GET", "/api/info").status, 401);
  EXPECT_EQ(Call(port_, "GET", "/api/info", "", "wrong-token-0123456789").status, 401);
  const Answer info = Call(port_, "GET", "/api/info", "", kRead);
  ASSERT_EQ(info.status, 200);
  JsonValue v = ParseJson(info.body).value();
  EXPECT_EQ(v.GetString("role", 16).value(), "read");
  EXPECT_EQ(v.Find("cameras")->items().size(), 2u);
  const std::string teach =
      R"({"camera":0,"x":10,"y":10,"width":5,"height":5,"marker":"head.red"})";
  EXPECT_EQ(Call(port_, "POST", "/api/teach", teach, kRead).status, 403);
  EXPECT_EQ(Call(port_, "POST", "/api/set", R"({"key":"a","value":"1"})", kRead).status, 403);
  // Bad fields are named.
  const Answer bad = Call(port_, "POST", "/api/teach",
                          R"({"camera":5,"x":1,"y":1,"width":1,"height":1})", kControl);
  EXPECT_EQ(bad.status, 400);
  EXPECT_NE(bad.body.find("camera: must be an integer in [0, 1], not 5"), std::string::npos)
      << bad.body;
  EXPECT_EQ(Call(port_, "POST", "/api/teach", "{not json", kControl).status, 400);
}

TEST_F(ConsoleDaemon, StreamsStateAndImagesAndTeachesFromAClick) {
  consoletest::WsClient ws;
  ASSERT_FALSE(ws.Connect(port_, "/ws", {{"Authorization", std::string("Bearer ") + kControl}}));
  ASSERT_TRUE(ws.WriteText(
      R"({"type":"watch","views":[{"camera":0,"view":"colour","colour":"all","blobs":true}]})"));
  std::optional<JsonValue> state;
  std::string jpeg, header;
  for (int i = 0; i < 400 && (!state || jpeg.empty()); ++i) {
    std::optional<consoletest::WsClient::Message> m = ws.Read(10.0);
    ASSERT_TRUE(m) << "the console stopped sending";
    if (m->binary) {
      SplitImage(m->data, &header, &jpeg);
      continue;
    }
    JsonValue v = ParseJson(m->data).value();
    ASSERT_EQ(v.GetString("type", 16).value(), "state") << m->data;
    if (!v.Find("blobs")->items().empty() && !v.Find("blobs")->items()[0].items().empty())
      state = v;
  }
  ASSERT_TRUE(state) << "no state with a blob in camera 0";
  ASSERT_FALSE(jpeg.empty()) << "no camera image";
  const cv::Mat image =
      cv::imdecode(std::vector<uint8_t>(jpeg.begin(), jpeg.end()), cv::IMREAD_COLOR);
  EXPECT_EQ(image.cols, 640);
  EXPECT_EQ(image.rows, 480);
  JsonValue h = ParseJson(header).value();
  EXPECT_EQ(h.GetString("view", 16).value(), "colour");

  // The ball, where camera 0 sees it: teach head.red from a 7x7 box there.
  const JsonValue& blob = state->Find("blobs")->items()[0].items()[0];
  const int x = static_cast<int>(blob.Find("x")->number()) - 3;
  const int y = static_cast<int>(blob.Find("y")->number()) - 3;
  const std::string box = "\"camera\":0,\"x\":" + std::to_string(x) +
                          ",\"y\":" + std::to_string(y) + ",\"width\":7,\"height\":7";
  const Answer preview = Call(port_, "POST", "/api/teach/preview", "{" + box + "}", kRead);
  ASSERT_EQ(preview.status, 200) << preview.body;
  const Answer taught =
      Call(port_, "POST", "/api/teach", "{" + box + ",\"marker\":\"head.red\"}", kControl);
  ASSERT_EQ(taught.status, 200) << taught.body;
  const double hue_min = ParseJson(taught.body).value().Find("hue_min")->number();
  const double hue_max = ParseJson(taught.body).value().Find("hue_max")->number();
  // The config file holds the taught colour (stored by the teach desk's worker).
  bool stored = false;
  for (int i = 0; i < 100 && !stored; ++i) {
    const DaemonConfig c = LoadConfig(config_path_).value();
    for (const MarkerSpec& m : c.tracker.markers)
      stored |= m.name == "head.red" && std::abs(m.colour.hue_min - hue_min) < 0.01 &&
                std::abs(m.colour.hue_max - hue_max) < 0.01;
    if (!stored) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(stored) << "head.red not stored as " << taught.body;
  // And the daemon kept tracking throughout.
  const Answer still = Call(port_, "GET", "/api/info", "", kRead);
  EXPECT_EQ(still.status, 200);
  EXPECT_GT(daemon_->GetStats().frames, 0u);
}

// Hostile browsers cost the daemon nothing: slowloris connections that
// never finish their request, garbage and oversized requests, and a
// WebSocket that never reads, all at once, while tracking goes on at the
// rig's rate and a good client is still answered.
TEST_F(ConsoleDaemon, HostileClientsDoNotTouchTracking) {
  std::vector<std::unique_ptr<consoletest::HttpClient>> slow;
  for (int i = 0; i < 8; ++i) {
    slow.push_back(std::make_unique<consoletest::HttpClient>(port_));
    ASSERT_TRUE(slow.back()->Write("GET /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: "));
  }
  consoletest::HttpClient garbage(port_);
  ASSERT_TRUE(garbage.Write("\x16\x03\x01 not http at all\r\n\r\n"));
  consoletest::HttpClient huge(port_);
  ASSERT_TRUE(
      huge.Write("GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + std::string(64 << 10, 'a')));
  consoletest::WsClient deaf;  // watches both cameras, never reads
  ASSERT_FALSE(
      deaf.Connect(port_, "/ws", {{"Authorization", std::string("Bearer ") + kRead}}, 4096));
  ASSERT_TRUE(deaf.WriteText(
      R"({"type":"watch","views":[{"camera":0,"view":"colour"},{"camera":1,"view":"colour"}]})"));

  const uint64_t frames_before = daemon_->GetStats().frames;
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const Answer info = Call(port_, "GET", "/api/info", "", kRead);
  EXPECT_EQ(info.status, 200) << "a good client is answered meanwhile";
  // Tracking went on (60 frame sets a second on the rig; a stall would
  // leave the count where it was).
  EXPECT_GT(daemon_->GetStats().frames, frames_before + 10);
  EXPECT_TRUE(garbage.ClosedByServer()) << "malformed: answered 400 and closed";
  EXPECT_TRUE(huge.ClosedByServer()) << "oversized header: 431 and closed";
}

}  // namespace
}  // namespace cvbar
