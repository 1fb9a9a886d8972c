// sd_notify without libsystemd: datagrams to $NOTIFY_SOCKET, received here on
// a real unix datagram socket, from NotifySystemd and from a running daemon.
#include "server/trackd/sd_notify.h"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstring>
#include <string>
#include <thread>

#include "server/trackd/config.h"
#include "server/trackd/daemon.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

// A bound AF_UNIX datagram socket standing in for the service manager.
class NotifyListener {
 public:
  explicit NotifyListener(const std::string& path) : path_(path) {
    fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, path.c_str(), sizeof(addr.sun_path) - 1);
    bound_ = fd_ >= 0 && bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0;
    timeval tv{30, 0};  // a bound on a hung test, not a timing assertion
    setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
    setenv("NOTIFY_SOCKET", path.c_str(), 1);
  }
  ~NotifyListener() {
    unsetenv("NOTIFY_SOCKET");
    if (fd_ >= 0) close(fd_);
  }
  bool bound() const { return bound_; }
  // The next datagram, or "" when none came.
  std::string Receive() {
    char buf[512];
    const ssize_t n = recv(fd_, buf, sizeof(buf), 0);
    return n > 0 ? std::string(buf, static_cast<size_t>(n)) : std::string();
  }

 private:
  std::string path_;
  int fd_ = -1;
  bool bound_ = false;
};

TEST(SdNotify, WithoutNotifySocketNothingIsSent) {
  unsetenv("NOTIFY_SOCKET");
  EXPECT_TRUE(NotifySystemd("READY=1").ok());
  setenv("NOTIFY_SOCKET", "", 1);
  EXPECT_TRUE(NotifySystemd("READY=1").ok());
  unsetenv("NOTIFY_SOCKET");
}

TEST(SdNotify, SendsTheStateAsOneDatagram) {
  testing_util::TempDir dir;
  NotifyListener manager(dir.File("notify"));
  ASSERT_TRUE(manager.bound());
  ASSERT_TRUE(NotifySystemd("READY=1\nSTATUS=hello").ok());
  EXPECT_EQ(manager.Receive(), "READY=1\nSTATUS=hello");
}

TEST(SdNotify, BadSocketNamesAreErrorsNamingTheVariable) {
  setenv("NOTIFY_SOCKET", "relative/notify", 1);
  Status s = NotifySystemd("READY=1");
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("NOTIFY_SOCKET"), std::string::npos) << s.message();
  setenv("NOTIFY_SOCKET", "/nonexistent/cvbar-notify", 1);
  s = NotifySystemd("READY=1");
  EXPECT_EQ(s.code(), StatusCode::kUnavailable);
  EXPECT_NE(s.message().find("/nonexistent/cvbar-notify"), std::string::npos) << s.message();
  unsetenv("NOTIFY_SOCKET");
}

// Type=notify: READY=1 comes once the pose server listens (its port is in
// STATUS), STOPPING=1 when the run ends.
TEST(SdNotify, TheDaemonIsReadyOnceItServesAndSaysWhenItStops) {
  testing_util::TempDir dir;
  NotifyListener manager(dir.File("notify"));
  ASSERT_TRUE(manager.bound());
  DaemonConfig config = DefaultConfig();
  config.network.port = 0;
  config.stats_interval_s = 0;
  Result<std::unique_ptr<Daemon>> daemon = Daemon::Create(config, RunOptions{});
  ASSERT_TRUE(daemon.ok()) << daemon.status().message();
  Status run_status;
  std::thread run([&] { run_status = (*daemon)->Run(); });
  const std::string ready = manager.Receive();
  const int port = (*daemon)->port();
  (*daemon)->Stop();
  run.join();
  EXPECT_TRUE(run_status.ok()) << run_status.message();
  ASSERT_GT(port, 0);
  EXPECT_EQ(ready, "READY=1\nSTATUS=serving cvbar.v1 on 127.0.0.1:" + std::to_string(port));
  EXPECT_EQ(manager.Receive(), "STOPPING=1");
}

}  // namespace
}  // namespace cvbar
