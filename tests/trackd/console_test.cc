// The operator console served by a running daemon on the synthetic rig:
// tokens and roles (401, 403), live state and camera images over the
// WebSocket, and a teach from a console click that changes the daemon's
// config file -- while the daemon keeps tracking.
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "server/console/json_reader.h"
#include "server/trackd/config.h"
#include "server/trackd/daemon.h"
#include "tests/console/console_client.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

constexpr char kRead[] = "read-token-0123456789";
constexpr char kControl[] = "control-token-0123456789";

struct Answer {
  int status = 0;
  std::string body;
};
// One request on its own connection; status 0 when none came back.
Answer Call(int port, const std::string& method, const std::string& target,
            const std::string& body = "", const std::string& token = "") {
  consoletest::HttpClient client(port);
  if (!client.connected()) return {};
  const std::string auth = token.empty() ? "" : "Authorization: Bearer " + token + "\r\n";
  std::optional<consoletest::Response> r =
      client.Request(method, target, auth + "Content-Type: application/json\r\n", body);
  if (!r) return {};
  return {static_cast<int>(r->result_int()), r->body()};
}

// The console's binary image message: uint32 LE header length, JSON header, JPEG.
void SplitImage(const std::string& m, std::string* header, std::string* jpeg) {
  uint32_t n = 0;
  for (int k = 0; k < 4 && k < static_cast<int>(m.size()); ++k)
    n |= static_cast<uint32_t>(static_cast<uint8_t>(m[k])) << (8 * k);
  if (m.size() < 4 + n) return;
  *header = m.substr(4, n);
  *jpeg = m.substr(4 + n);
}

// A port that was free a moment ago (the console needs one before it starts).
int FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t n = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n);
  ::close(fd);
  return ntohs(a.sin_port);
}

class ConsoleDaemon : public ::testing::Test {
 protected:
  void SetUp() override {
    tokens_ = dir_.File("tokens");
    {
      std::ofstream t(tokens_);
      t << "read read-token-0123456789 lobby\ncontrol control-token-0123456789 operator\n";
    }
    ::chmod(tokens_.c_str(), 0600);
    config_path_ = dir_.File("trackd.yaml");
    {
      std::ofstream c(config_path_);
      c << EmbeddedDefaultConfigYaml();
    }
    DaemonConfig config = LoadConfig(config_path_).value();
    config.source.synthetic.scenario = "static";  // a red ball that holds still for the teach
    config.network.port = 0;
    config.network.token_file = tokens_;
    config.console.enabled = true;
    config.console.port = port_ = FreePort();
    config.stats_interval_s = 0;
    daemon_ = Daemon::Create(std::move(config), RunOptions{}).value();
    run_ = std::thread([this] { result_ = daemon_->Run(); });
    ASSERT_TRUE(consoletest::WaitUntil(
        [this] { return Call(port_, "GET", "/api/info", "", kRead).status == 200; }, 20.0))
        << "the console never answered on port " << port_;
  }
  void TearDown() override {
    daemon_->Stop();
    run_.join();
    EXPECT_TRUE(result_.ok()) << result_.message();
  }

  testing_util::TempDir dir_;
  std::string tokens_, config_path_;
  int port_ = 0;
  std::unique_ptr<Daemon> daemon_;
  std::thread run_;
  Status result_;
};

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

}  // namespace
}  // namespace cvbar
