// The Cameras page's device routes (console.h): the V4L2 controls of a rig
// camera, read and set live on a second descriptor while the daemon streams
// (server/sources/v4l2_controls.h) and stored in the config file through
// ConsoleOptions::save_control, and one preview frame of a V4L2 device that
// is not in the rig.
//
// Device calls are USB control transfers (a misbehaving camera holds one
// for up to the kernel's 5 s timeout) and, for the preview, a stream start:
// they run off the io thread (Background), one at a time, with at most
// kMaxDeviceJobs waiting; beyond that the answer is 503.
#include <fcntl.h>
#include <linux/videodev2.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <climits>
#include <cstdlib>
#include <filesystem>
#include <mutex>

#include "server/base/clock.h"
#include "server/base/json.h"
#include "server/console/console.h"
#include "server/console/console_http.h"
#include "server/console/json_reader.h"
#include "server/sources/v4l2_controls.h"
#include "server/sources/v4l2_source.h"

namespace cvbar {

namespace {

constexpr int kMaxDeviceJobs = 4;
constexpr double kPreviewTimeoutS = 2.0;
constexpr size_t kMaxControlNameChars = 64;

std::atomic<int> device_jobs{0};  // queued or running, over every console
std::mutex device_mu;             // one device call at a time

// A device's failure as an answer: as any other (console_http.h), except
// that a device file we may not open or a camera that sends nothing is the
// device's trouble, not the client's: 503.
HttpResponse DeviceError(const Status& s) {
  if (s.code() == StatusCode::kPermissionDenied || s.code() == StatusCode::kDeadlineExceeded)
    return JsonError(503, s.message());
  return ErrorOf(s);
}

// "/dev/video" and one to four digits: nothing else is opened for a preview.
bool IsVideoDevicePath(const std::string& path) {
  const std::string prefix = "/dev/video";
  if (path.rfind(prefix, 0) != 0) return false;
  const std::string digits = path.substr(prefix.size());
  return !digits.empty() && digits.size() <= 4 &&
         std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; });
}

// The rig camera streaming from path (the config may name a /dev/v4l/by-id
// link to it), or -1.
int RigCameraOf(const std::string& path, const std::vector<std::string>& devices) {
  std::error_code ec;
  const std::filesystem::path want = std::filesystem::weakly_canonical(path, ec);
  for (size_t i = 0; i < devices.size(); ++i) {
    if (devices[i].empty()) continue;
    if (devices[i] == path) return static_cast<int>(i);
    const std::filesystem::path have = std::filesystem::weakly_canonical(devices[i], ec);
    if (!ec && have == want) return static_cast<int>(i);
  }
  return -1;
}

// The V4L2 capture devices of this machine (/dev/video*), by VIDIOC_QUERYCAP.
std::string DevicesJson(const std::vector<std::string>& in_rig) {
  std::vector<std::string> paths;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/dev", ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("video", 0) == 0) paths.push_back(e.path().string());
  }
  std::sort(paths.begin(), paths.end());
  JsonWriter w;
  w.BeginArray();
  for (const std::string& path : paths) {
    const int fd = ::open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) continue;
    v4l2_capability cap{};
    const bool ok = ::ioctl(fd, VIDIOC_QUERYCAP, &cap) == 0;
    ::close(fd);
    if (!ok) continue;
    const uint32_t caps =
        (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
    if (!(caps & V4L2_CAP_VIDEO_CAPTURE)) continue;
    w.BeginObject().Key("path").String(path);
    w.Key("card").String(reinterpret_cast<const char*>(cap.card));
    w.Key("driver").String(reinterpret_cast<const char*>(cap.driver));
    w.Key("in_rig").Bool(RigCameraOf(path, in_rig) >= 0);
    w.EndObject();
  }
  w.EndArray();
  return w.str();
}

void ControlJson(const V4l2Control& c, JsonWriter* w) {
  w->BeginObject().Key("name").String(c.name).Key("label").String(c.label);
  w->Key("id").Uint(c.id).Key("type").String(V4l2ControlTypeName(c.type));
  w->Key("min").Int(c.minimum).Key("max").Int(c.maximum).Key("step").Int(c.step);
  w->Key("default").Int(c.default_value).Key("value").Int(c.value);
  w->Key("read_only").Bool(c.read_only).Key("inactive").Bool(c.inactive);
  if (c.type == V4l2ControlType::kMenu || c.type == V4l2ControlType::kIntegerMenu) {
    w->Key("menu").BeginArray();
    for (const V4l2MenuItem& m : c.menu)
      w->BeginObject().Key("value").Int(m.index).Key("name").String(m.name).EndObject();
    w->EndArray();
  }
  w->EndObject();
}

// One frame of a device at 640x480, within kPreviewTimeoutS of the stream's
// start; frames the driver flags corrupt (the first ones, often) are skipped.
Result<cv::Mat> GrabFrame(const std::string& path) {
  V4l2Camera cam;
  V4l2Camera::Request req;
  req.device = path;
  req.fps = 30;
  req.buffers = 2;
  CVBAR_RETURN_IF_ERROR(cam.Open(req));
  const int64_t deadline = MonotonicNowNs() + SecondsToNs(kPreviewTimeoutS);
  std::string corrupt;  // the last corrupt frame's error, if any
  for (int64_t now = MonotonicNowNs(); now < deadline; now = MonotonicNowNs()) {
    uint64_t skipped = 0;
    Result<CameraFrame> frame = cam.Read(NsToSeconds(deadline - now), &skipped);
    if (frame.ok()) return frame->image;
    if (frame.status().code() == StatusCode::kDataLoss) {
      corrupt = frame.status().message();
    } else if (frame.status().code() != StatusCode::kDeadlineExceeded) {
      return frame.status();
    }
  }
  return Status(StatusCode::kDeadlineExceeded,
                path + ": no frame within 2 s" + (corrupt.empty() ? "" : " (" + corrupt + ")"));
}

}  // namespace

void Console::RegisterCameraRoutes() {
  ConsoleServer& s = *server_;
  const int cameras = static_cast<int>(setup_.rig.cameras.size());

  // Runs job off the io thread, one device call at a time.
  auto device_job = [this](Reply reply, std::function<HttpResponse()> job) {
    if (device_jobs.fetch_add(1) >= kMaxDeviceJobs) {
      device_jobs.fetch_sub(1);
      return reply(JsonError(503, "busy: " + std::to_string(kMaxDeviceJobs) +
                                      " device requests in progress; ask again in a moment"));
    }
    Background([reply, job = std::move(job)] {
      HttpResponse answer;
      {
        std::lock_guard<std::mutex> lock(device_mu);
        answer = job();
      }
      device_jobs.fetch_sub(1);
      reply(std::move(answer));
    });
  };
  s.Route("GET", "/api/devices", Role::kRead, [this](const HttpRequest&, Reply reply) {
    reply(JsonResponse(200, DevicesJson(setup_.devices)));
  });
  // The device of rig camera c, or why there is none.
  auto device_of = [this](int c) -> Result<std::string> {
    if (c < static_cast<int>(setup_.devices.size()) && !setup_.devices[c].empty())
      return setup_.devices[c];
    return NotFound("camera " + std::to_string(c) + " (" + setup_.rig.cameras[c].name +
                    ") is not a V4L2 device (source: " + setup_.source +
                    "): it has no camera controls");
  };

  s.Route("GET", "/api/camera/controls", Role::kRead,
          [this, cameras, device_job, device_of](const HttpRequest& r, Reply reply) {
            Result<int> camera = QueryInt(r, "camera", 0, cameras - 1);
            if (!camera.ok()) return reply(JsonError(400, camera.status().message()));
            Result<std::string> device = device_of(*camera);
            if (!device.ok()) return reply(JsonError(404, device.status().message()));
            device_job(reply, [c = *camera, path = *device] {
              Result<std::vector<V4l2Control>> list = ListV4l2Controls(path);
              if (!list.ok()) return DeviceError(list.status());
              JsonWriter w;
              w.BeginObject().Key("camera").Int(c).Key("device").String(path);
              w.Key("controls").BeginArray();
              for (const V4l2Control& control : *list) ControlJson(control, &w);
              w.EndArray().EndObject();
              return JsonResponse(200, w.str());
            });
          });

  s.Route("POST", "/api/camera/control", Role::kControl,
          [this, cameras, device_job, device_of](const HttpRequest& r, Reply reply) {
            Result<JsonValue> body = ParseJson(r.body);
            if (!body.ok()) return reply(JsonError(400, body.status().message()));
            Result<int> camera = body->GetInt("camera", 0, cameras - 1);
            if (!camera.ok()) return reply(JsonError(400, camera.status().message()));
            Result<std::string> name = body->GetString("name", kMaxControlNameChars);
            if (!name.ok()) return reply(JsonError(400, name.status().message()));
            if (V4l2ControlIdOf(*name) == 0)
              return reply(JsonError(400, "name: unknown control '" + *name +
                                              "' (known: " + V4l2ControlNameList() + ")"));
            Result<int> value = body->GetInt("value", INT_MIN, INT_MAX);
            if (!value.ok()) return reply(JsonError(400, value.status().message()));
            Result<std::string> device = device_of(*camera);
            if (!device.ok()) return reply(JsonError(404, device.status().message()));
            device_job(reply, [this, c = *camera, path = *device, n = *name, v = *value] {
              Result<V4l2Control> now = SetV4l2Control(path, n, v);
              if (!now.ok()) return DeviceError(now.status());
              const bool save = static_cast<bool>(options_.save_control);
              if (save) {
                const Status saved = options_.save_control(c, n, now->value);
                if (!saved.ok())
                  return JsonError(500, path + ": control " + n + " set to " +
                                            std::to_string(now->value) +
                                            " live, but not saved: " + saved.message());
              }
              JsonWriter w;
              w.BeginObject().Key("camera").Int(c).Key("device").String(path);
              w.Key("control");
              ControlJson(*now, &w);
              w.Key("saved").Bool(save).EndObject();
              return JsonResponse(200, w.str());
            });
          });

  s.Route("GET", "/api/device.jpg", Role::kRead,
          [this, device_job](const HttpRequest& r, Reply reply) {
            auto it = r.query.find("path");
            if (it == r.query.end()) return reply(JsonError(400, "path: missing"));
            const std::string path = it->second;
            if (!IsVideoDevicePath(path))
              return reply(
                  JsonError(400, "path: must be /dev/video<N>, not '" + path.substr(0, 64) + "'"));
            const int in_rig = RigCameraOf(path, setup_.devices);
            if (in_rig >= 0)
              return reply(JsonError(409, path + " is camera " + std::to_string(in_rig) +
                                              " of the rig and streams there: see its tile"));
            device_job(reply, [this, path] {
              Result<cv::Mat> image = GrabFrame(path);
              if (!image.ok()) return DeviceError(image.status());
              HttpResponse out{200, "image/jpeg", EncodeJpeg(*image, options_.jpeg_quality), {}};
              out.headers.emplace_back("Cache-Control", "no-store");
              return out;
            });
          });
}

}  // namespace cvbar
