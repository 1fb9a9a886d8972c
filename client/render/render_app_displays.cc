// cvbar-render's display options (render_app.h, render_app_compose.h):
// --list-displays, the display sink's windows from --screen, --window-at and
// the screen config, the late correction's depth and the --timing file.
#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "client/display/direct_display.h"
#include "client/display/wayland_window.h"
#include "client/display/x11_window.h"
#include "client/render/render_app.h"
#include "client/render/render_app_compose.h"
#include "client/render/run_report.h"
#include "server/base/cli.h"

namespace cvbar {
namespace {

std::string ListX11() {
  const char* display = std::getenv("DISPLAY");
  if (display == nullptr || *display == '\0') return "x11: $DISPLAY is not set\n";
  Result<std::vector<X11Output>> outputs = ListX11Outputs();
  if (!outputs.ok()) return "x11: " + outputs.status().message() + "\n";
  std::string text;
  Appendf(&text, "x11 %s: %zu RandR outputs\n", display, outputs->size());
  for (const X11Output& o : *outputs) {
    if (o.active) {
      Appendf(&text, "  %s: %dx%d+%d+%d, %.2f Hz%s\n", o.name.c_str(), o.width, o.height, o.x, o.y,
              o.refresh_hz, o.connected ? "" : " (not connected)");
    } else {
      Appendf(&text, "  %s: %s\n", o.name.c_str(), o.connected ? "connected, off" : "disconnected");
    }
  }
  return text;
}

std::string ListDirect() {
  Result<VulkanInstance> instance =
      VulkanInstanceBuilder()
          .AppName("cvbar-render")
          .Extensions({VK_KHR_SURFACE_EXTENSION_NAME, VK_KHR_DISPLAY_EXTENSION_NAME})
          .Build();
  if (!instance.ok()) return "direct: " + instance.status().message() + "\n";
  uint32_t n = 0;
  vkEnumeratePhysicalDevices(instance->handle(), &n, nullptr);
  std::vector<VkPhysicalDevice> devices(n);
  vkEnumeratePhysicalDevices(instance->handle(), &n, devices.data());
  std::string text;
  for (uint32_t i = 0; i < n; ++i) {
    VkPhysicalDeviceProperties props;
    vkGetPhysicalDeviceProperties(devices[i], &props);
    Result<std::vector<DirectDisplayInfo>> displays = ListDirectDisplays(devices[i]);
    if (!displays.ok()) {
      Appendf(&text, "direct, device %u %s: %s\n", i, props.deviceName,
              displays.status().message().c_str());
      continue;
    }
    Appendf(&text, "direct, device %u %s: %zu VK_KHR_display displays\n", i, props.deviceName,
            displays->size());
    for (const DirectDisplayInfo& d : *displays)
      Appendf(&text, "  %s: %dx%d, %.2f Hz\n", d.name.c_str(), d.width, d.height, d.refresh_hz);
  }
  if (n == 0) text = "direct: no Vulkan device\n";
  return text;
}

}  // namespace

Result<LateCorrectionChoice> ParseLateCorrection(const std::string& text) {
  LateCorrectionChoice c;
  if (text == "off")
    c.kind = LateCorrectionChoice::kOff;
  else if (text == "auto")
    c.kind = LateCorrectionChoice::kAuto;
  else if (text == "front")
    c.kind = LateCorrectionChoice::kFront;
  else if (text == "centre" || text == "center")
    c.kind = LateCorrectionChoice::kCentre;
  else if (text == "back")
    c.kind = LateCorrectionChoice::kBack;
  else if (cli::ParseValue(text, &c.metres).ok() && c.metres >= -1 && c.metres <= 1)
    c.kind = LateCorrectionChoice::kMetres;
  else
    return InvalidArgument("'" + text + "' is not off|auto|front|centre|back or metres in [-1, 1]");
  return c;
}

Result<std::string> ListDisplays() {
  std::string text = ListX11();
  const char* wayland = std::getenv("WAYLAND_DISPLAY");
  if (wayland == nullptr || *wayland == '\0') {
    text += "wayland: $WAYLAND_DISPLAY is not set\n";
  } else if (Result<std::vector<WaylandOutput>> outputs = ListWaylandOutputs(); !outputs.ok()) {
    text += "wayland: " + outputs.status().message() + "\n";
  } else {
    Appendf(&text, "wayland %s: %zu outputs\n", wayland, outputs->size());
    text += FormatWaylandOutputs(*outputs);
  }
  text += ListDirect();
  return text;
}

std::optional<double> LateCorrectionDepth(const LateCorrectionChoice& choice,
                                          const VolumeInfo& info, const VolumePlacement& placement,
                                          const CanvasGeometry& canvas, DvrMode mode) {
  if (choice.kind == LateCorrectionChoice::kOff) return std::nullopt;
  if (choice.kind == LateCorrectionChoice::kMetres) return choice.metres;
  if (choice.kind == LateCorrectionChoice::kAuto && mode == DvrMode::kMip) return std::nullopt;
  // The box's extent along the canvas normal.
  const Eigen::Vector3d normal = canvas.normal();
  double lo = 1e9, hi = -1e9;
  for (const Eigen::Vector3d& corner : BoxCorners(info, placement)) {
    const double d = normal.dot(corner - canvas.lower_left);
    lo = std::min(lo, d);
    hi = std::max(hi, d);
  }
  if (choice.kind == LateCorrectionChoice::kBack) return lo;
  if (choice.kind == LateCorrectionChoice::kCentre) return 0.5 * (lo + hi);
  return hi;  // front, and auto for composite rendering
}

Result<std::unique_ptr<DisplaySink>> OpenDisplaySinkFor(const RenderAppOptions& o,
                                                        const std::vector<ScreenOutput>& outputs,
                                                        const std::vector<WarpMap>& maps) {
  DisplaySinkOptions d;
  CVBAR_ASSIGN_OR_RETURN(d.backend, ParseDisplayBackend(o.display_backend));
  d.direct = o.direct;
  d.present_barrier = !o.barrier_group.empty();
  // Without projectors: the two eyes side by side at --width x --height.
  const size_t n = outputs.empty() ? 2 : outputs.size();
  if (o.screens.size() > n)
    return InvalidArgument("--screen: " + std::to_string(o.screens.size()) + " screens for " +
                           std::to_string(n) + " outputs");
  for (size_t i = 0; i < n; ++i) {
    DisplayOutput out;
    out.mode = o.present_mode;
    WindowPlacement& p = out.placement;
    p.title = "cvbar-render output " + std::to_string(i);
    if (outputs.empty()) {
      p.width = o.width;
      p.height = o.height;
      p.x = o.window_x + int(i) * o.width;
      p.y = o.window_y;
      p.title += i == 0 ? " (left eye)" : " (right eye)";
    } else {
      const ScreenOutput& s = outputs[i];
      p.width = maps[i].width_px;
      p.height = maps[i].height_px;
      p.x = o.window_x + s.offset_x_px;
      p.y = o.window_y + s.offset_y_px;
      p.screen = s.screen;
      if (s.present) out.mode = *s.present;
      p.title += " (projector " + std::to_string(s.projector) + ", " + EyeName(s.eye) + " eye)";
    }
    if (i < o.screens.size()) p.screen = o.screens[i];
    d.outputs.push_back(out);
  }
  return DisplaySink::Open(d);
}

Result<std::unique_ptr<TimingCsv>> TimingCsv::Open(const std::string& path) {
  const std::string tmp = path + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "w");
  if (f == nullptr)
    return Unavailable(path + ": cannot write the frame times (" + std::strerror(errno) + ")");
  std::fputs(
      "index,capture_ns,sampled_ns,render_start_ns,render_end_ns,warp_end_ns,shown_ns,target_ns\n",
      f);
  return std::unique_ptr<TimingCsv>(new TimingCsv(path, f));
}

TimingCsv::~TimingCsv() {
  if (f_ == nullptr) return;
  std::fclose(f_);
  std::remove((path_ + ".tmp").c_str());
}

void TimingCsv::Add(const FrameTimes& t) {
  std::fprintf(f_, "%llu,%lld,%lld,%lld,%lld,%lld,%lld,%lld\n", (unsigned long long)t.index,
               (long long)t.capture_ns, (long long)t.sampled_ns, (long long)t.render_start_ns,
               (long long)t.render_end_ns, (long long)t.warp_end_ns, (long long)t.shown_ns,
               (long long)t.target_ns);
  ++rows_;
}

Status TimingCsv::Finish() {
  const std::string tmp = path_ + ".tmp";
  const bool failed = std::ferror(f_) != 0;
  const bool closed = std::fclose(f_) == 0;
  f_ = nullptr;
  if (failed || !closed || std::rename(tmp.c_str(), path_.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    return Unavailable(path_ + ": cannot write the frame times (" + why + ")");
  }
  return OkStatus();
}

}  // namespace cvbar
