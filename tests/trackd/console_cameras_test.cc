// The Cameras page's device routes on a daemon running the synthetic rig,
// which has no V4L2 device: the controls answer 404 saying so, setting one
// needs `control` and a body whose bad field is named, and the preview
// opens only /dev/videoN paths (no camera exists on the build machine, so
// a real device's answers are not tested here).
#include "tests/trackd/console_daemon.h"

namespace cvbar {
namespace {

using test::Answer;
using test::Call;
using test::ConsoleDaemon;
using test::kControl;
using test::kRead;

std::string ErrorText(const Answer& a) {
  Result<JsonValue> v = ParseJson(a.body);
  if (!v.ok()) return "not JSON: " + a.body;
  Result<std::string> e = v->GetString("error", 1000);
  return e.ok() ? *e : "no error field: " + a.body;
}

TEST_F(ConsoleDaemon, SyntheticCamerasHaveNoControls) {
  const Answer a = Call(port_, "GET", "/api/camera/controls?camera=0", "", kRead);
  EXPECT_EQ(a.status, 404);
  EXPECT_EQ(ErrorText(a).rfind("camera 0 (left) is not a V4L2 device (source: synthetic(", 0), 0u)
      << a.body;
  EXPECT_NE(ErrorText(a).find("it has no camera controls"), std::string::npos) << a.body;
  const Answer bad = Call(port_, "GET", "/api/camera/controls?camera=7", "", kRead);
  EXPECT_EQ(bad.status, 400);
  EXPECT_EQ(ErrorText(bad), "camera: must be an integer in [0, 1], not '7'");
  EXPECT_EQ(Call(port_, "GET", "/api/camera/controls", "", kRead).status, 400);
  EXPECT_EQ(Call(port_, "GET", "/api/camera/controls?camera=0").status, 401);
}

TEST_F(ConsoleDaemon, SettingAControlNeedsControlAndAGoodBody) {
  const std::string body = R"({"camera":0,"name":"gain","value":10})";
  EXPECT_EQ(Call(port_, "POST", "/api/camera/control", body, kRead).status, 403);
  auto error_of = [this](const std::string& b) {
    const Answer a = Call(port_, "POST", "/api/camera/control", b, kControl);
    EXPECT_EQ(a.status, 400) << b << " -> " << a.body;
    return ErrorText(a);
  };
  EXPECT_EQ(error_of(R"({"name":"gain","value":10})"),
            "camera: missing (must be an integer in [0, 1])");
  EXPECT_EQ(error_of(R"({"camera":2,"name":"gain","value":10})"),
            "camera: must be an integer in [0, 1], not 2");
  EXPECT_EQ(error_of(R"({"camera":0,"value":10})"), "name: missing (a string)");
  EXPECT_EQ(error_of(R"({"camera":0,"name":"zoom","value":10})")
                .rfind("name: unknown control 'zoom' (known: exposure_auto, ", 0),
            0u);
  EXPECT_EQ(error_of(R"({"camera":0,"name":"gain"})"),
            "value: missing (must be an integer in [-2147483648, 2147483647])");
  EXPECT_NE(error_of(R"({"camera":0,"name":"gain","value":"ten"})").find("value: "),
            std::string::npos);
  EXPECT_NE(error_of(R"({"camera":0,"name":"gain","value":1.5})").find("value: "),
            std::string::npos);
  EXPECT_NE(error_of("{not json").find("json: "), std::string::npos);
  // A good body on a synthetic camera: there is no device to set it on.
  const Answer none = Call(port_, "POST", "/api/camera/control", body, kControl);
  EXPECT_EQ(none.status, 404);
  EXPECT_NE(ErrorText(none).find("is not a V4L2 device"), std::string::npos) << none.body;
}

TEST_F(ConsoleDaemon, DevicePreviewOpensOnlyVideoDevicePaths) {
  for (const std::string path :
       {"../etc/passwd", "/dev/video0/../../etc/passwd", "/dev/null", "/dev/video", "/dev/videoX",
        "/dev/video1%20", "/dev/video%2e%2e", "/etc/passwd", "/dev/video12345"}) {
    const Answer a = Call(port_, "GET", "/api/device.jpg?path=" + path, "", kRead);
    EXPECT_EQ(a.status, 400) << path;
    EXPECT_EQ(ErrorText(a).rfind("path: must be /dev/video<N>, not '", 0), 0u) << a.body;
  }
  EXPECT_EQ(ErrorText(Call(port_, "GET", "/api/device.jpg", "", kRead)), "path: missing");
  // No such device on this machine: the open's own error.
  const Answer missing = Call(port_, "GET", "/api/device.jpg?path=/dev/video99", "", kRead);
  EXPECT_EQ(missing.status, 404) << missing.body;
  EXPECT_EQ(ErrorText(missing), "/dev/video99: cannot open: No such file or directory");
  EXPECT_EQ(Call(port_, "GET", "/api/device.jpg?path=/dev/video99").status, 401);
}

}  // namespace
}  // namespace cvbar
