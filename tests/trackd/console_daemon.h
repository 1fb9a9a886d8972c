// A daemon on the synthetic rig serving the console on loopback, with a
// read and a control token, for the console's daemon-level tests; and
// one-request HTTP calls against it.
#pragma once

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fstream>
#include <thread>

#include "server/console/json_reader.h"
#include "server/trackd/config.h"
#include "server/trackd/daemon.h"
#include "tests/console/console_client.h"
#include "tests/temp_dir.h"

namespace cvbar::test {

constexpr char kRead[] = "read-token-0123456789";
constexpr char kControl[] = "control-token-0123456789";

struct Answer {
  int status = 0;
  std::string body;
};
// One request on its own connection; status 0 when none came back.
inline Answer Call(int port, const std::string& method, const std::string& target,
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
inline void SplitImage(const std::string& m, std::string* header, std::string* jpeg) {
  uint32_t n = 0;
  for (int k = 0; k < 4 && k < static_cast<int>(m.size()); ++k)
    n |= static_cast<uint32_t>(static_cast<uint8_t>(m[k])) << (8 * k);
  if (m.size() < 4 + n) return;
  *header = m.substr(4, n);
  *jpeg = m.substr(4 + n);
}

// A port that was free a moment ago (the console needs one before it starts).
inline int FreePort() {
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
  // The synthetic scene shown (server/sim/scenarios.h).
  virtual std::string Scenario() const { return "static"; }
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
    config.source.synthetic.scenario = Scenario();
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

}  // namespace cvbar::test
