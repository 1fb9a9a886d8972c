#include "server/sources/frame_source.h"

#include "server/sim/scenarios.h"
#include "server/sources/file_sources.h"
#include "server/sources/pose_generator.h"
#include "server/sources/recording.h"
#include "server/sources/synthetic_source.h"
#include "server/sources/v4l2_controls.h"
#include "server/sources/v4l2_source.h"

namespace cvbar {

namespace {

std::string CameraField(size_t i, const char* field) {
  return "source.cameras[" + std::to_string(i) + "]." + field;
}

std::vector<std::string> Names(const SourceConfig& c) {
  std::vector<std::string> names;
  for (const auto& cam : c.cameras) names.push_back(cam.name);
  return names;
}

}  // namespace

// One row per option, laid out as in server/trackd/parameters.cc.
// clang-format off
// Rates: the fastest source is the pose generator's load test; 10 kHz keeps
// its period at 100 us, which clock_nanosleep still meets.
template <>
const std::vector<OptionField<SourceConfig>>& OptionFieldsOf() {
  using O = SourceConfig;
  static const std::vector<OptionField<O>> f = {
      {"fps", &O::fps, {0, 10000, "Hz"}, kFileOnly, "frame rate (0: video, the file's rate)"},
      {"realtime", &O::realtime, kBool, kFileOnly, "pace delivery in real time"},
      // File indices are printf'd into names of at most 9 digits (an int).
      {"start_index", &O::start_index, {0, 1e9, "index"}, kFileOnly, "images: first file index"},
      // Each object is a row of every PoseFrame; 1000 fill the largest frame.
      {"objects", &O::objects, {1, 1000, "objects"}, kFileOnly, "poses: how many objects"},
  };
  return f;
}

template <>
const std::vector<OptionField<SyntheticSourceConfig>>& OptionFieldsOf() {
  using O = SyntheticSourceConfig;
  static const std::vector<OptionField<O>> f = {
      // Each camera is an image rendered per set (kMaxSourceCameras).
      {"cameras", &O::cameras, {1, kMaxSourceCameras, "cameras"}, kFileOnly,
       "cameras when source.cameras is empty"},
      // 1e9 sets: half a year at 60 Hz.
      {"frame_count", &O::frame_count, {-1, 1e9, "sets"}, kFileOnly,
       "sets before the end (-1: endless)"},
      // Scene time: t * 1e9 stays an exact nanosecond count up to 1e6 s
      // (2^53 ns is 104 days), and the scenes repeat within minutes.
      {"start_time_s", &O::start_time_s, {0, 1e6, "s"}, kFileOnly, "scene time of the first set"},
      // 8-bit images: a sigma of 50 grey levels already buries a marker.
      {"noise_sigma", &O::noise_sigma, {0, 50, "grey levels"}, kFileOnly, "sensor noise"},
  };
  return f;
}

template <>
const std::vector<OptionField<V4l2SourceConfig>>& OptionFieldsOf() {
  using O = V4l2SourceConfig;
  static const std::vector<OptionField<O>> f = {
      // No camera the front end accepts is wider than 4096 pixels (the
      // tracking ranges assume it); below 16 no marker is more than a pixel.
      // Bounded here, before any buffer is sized from them.
      {"width", &O::width, {16, 4096, "pixels"}, kFileOnly, "requested width (even)"},
      {"height", &O::height, {16, 4096, "pixels"}, kFileOnly, "requested height"},
      // A ring of fewer than 2 drops every other frame; 32 is half a second
      // at 60 Hz, more latency than tracking can use.
      {"buffers", &O::buffers, {2, 32, "buffers"}, kFileOnly, "mmap buffers per camera"},
      // Frames a second apart are no pair; a camera a further 10 s late is
      // gone (frame_timeout_s reopens it).
      {"pair_tolerance_ms", &O::pair_tolerance_ms, {0, 1000, "ms"}, kFileOnly,
       "largest timestamp spread in a set (0: half a frame period)"},
      {"max_wait_ms", &O::max_wait_ms, {0, 10000, "ms"}, kFileOnly,
       "a late camera is left out after this (0: three frame periods)"},
      // 10 ms is a frame period at 100 Hz: shorter reopens a healthy camera;
      // an hour without a frame or a retry is no longer live tracking.
      {"frame_timeout_s", &O::frame_timeout_s, {0.01, 3600, "s"}, kFileOnly,
       "no frame this long: the camera is reopened"},
      {"reconnect_interval_s", &O::reconnect_interval_s, {0.01, 3600, "s"}, kFileOnly,
       "between reopen attempts"},
  };
  return f;
}

// clang-format on

Status SourceConfig::Check() const {
  const bool files = kind == "images" || kind == "video";
  if (kind != "synthetic" && !files && kind != "v4l2" && kind != "recording" && kind != "poses") {
    return InvalidArgument(
        "source.kind: must be one of synthetic, images, video, v4l2, recording, poses (got \"" +
        kind + "\")");
  }
  CVBAR_RETURN_IF_ERROR(CheckOptionFields("source", *this));
  CVBAR_RETURN_IF_ERROR(CheckOptionFields("source.synthetic", synthetic));
  CVBAR_RETURN_IF_ERROR(CheckOptionFields("source.v4l2", v4l2));
  if (cameras.size() > static_cast<size_t>(kMaxSourceCameras))
    return InvalidArgument("source.cameras: at most " + std::to_string(kMaxSourceCameras) +
                           " cameras, not " + std::to_string(cameras.size()));
  if (kind != "video" && fps == 0)
    return InvalidArgument("source.fps: must be > 0 for kind " + kind +
                           " (0, the file's own rate, is for video)");
  if (kind == "synthetic") {
    bool known = false;
    std::string list;
    for (const auto& n : SceneNames()) {
      known = known || n == synthetic.scenario;
      list += (list.empty() ? "" : ", ") + n;
    }
    if (!known) {
      return InvalidArgument("source.synthetic.scenario: unknown \"" + synthetic.scenario +
                             "\" (known: " + list + ")");
    }
  }
  if (kind == "images" || kind == "video" || kind == "v4l2") {
    if (cameras.empty()) return InvalidArgument("source.cameras: need at least one camera");
    for (size_t i = 0; i < cameras.size(); ++i) {
      const SourceCameraConfig& c = cameras[i];
      if (kind == "images") {
        if (c.pattern.empty()) return InvalidArgument(CameraField(i, "pattern") + ": missing");
        const Status st = CheckFramePattern(c.pattern);
        if (!st.ok()) return InvalidArgument(CameraField(i, "pattern") + ": " + st.message());
      } else if (kind == "video") {
        if (c.path.empty()) return InvalidArgument(CameraField(i, "path") + ": missing");
      } else if (c.device.empty()) {
        return InvalidArgument(CameraField(i, "device") + ": missing");
      }
    }
  }
  for (size_t i = 0; i < cameras.size(); ++i) {
    for (const auto& [name, value] : cameras[i].controls) {
      const std::string field = CameraField(i, "controls") + "." + name;
      if (V4l2ControlIdOf(name) == 0)
        return InvalidArgument(field + ": unknown control (known: " + V4l2ControlNameList() + ")");
      if (value < INT32_MIN || value > INT32_MAX)
        return InvalidArgument(field +
                               ": must be a 32-bit integer (V4L2 control values are), not " +
                               std::to_string(value));
    }
  }
  if (kind == "v4l2") {
    V4l2Source::Options o;
    for (const auto& c : cameras) o.devices.push_back(c.device);
    o.v4l2 = v4l2;
    o.fps = fps;
    CVBAR_RETURN_IF_ERROR(o.Check());
  }
  if (kind == "recording" && recording.path.empty())
    return InvalidArgument("source.recording.path: missing");
  return OkStatus();
}

Result<std::unique_ptr<FrameSource>> MakeFrameSource(const SourceConfig& config) {
  CVBAR_RETURN_IF_ERROR(config.Check());
  if (config.kind == "synthetic") {
    CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<SyntheticSource> s, SyntheticSource::FromConfig(config));
    return std::unique_ptr<FrameSource>(std::move(s));
  }
  if (config.kind == "images") {
    ImageSequenceSource::Options o;
    for (const auto& c : config.cameras) o.patterns.push_back(c.pattern);
    o.names = Names(config);
    o.start_index = config.start_index;
    o.fps = config.fps;
    o.realtime = config.realtime;
    o.timestamps_path = config.timestamps_path;
    return std::unique_ptr<FrameSource>(std::make_unique<ImageSequenceSource>(std::move(o)));
  }
  if (config.kind == "video") {
    VideoFileSource::Options o;
    for (const auto& c : config.cameras) o.paths.push_back(c.path);
    o.names = Names(config);
    o.fps = config.fps;
    o.realtime = config.realtime;
    o.timestamps_path = config.timestamps_path;
    return std::unique_ptr<FrameSource>(std::make_unique<VideoFileSource>(std::move(o)));
  }
  if (config.kind == "v4l2") {
    V4l2Source::Options o;
    for (const auto& c : config.cameras) {
      o.devices.push_back(c.device);
      o.controls.push_back(c.controls);
    }
    o.names = Names(config);
    o.v4l2 = config.v4l2;
    o.fps = config.fps;
    return std::unique_ptr<FrameSource>(std::make_unique<V4l2Source>(std::move(o)));
  }
  if (config.kind == "poses") {
    PoseGeneratorSource::Options o;
    o.objects = config.objects;
    o.fps = config.fps;
    o.realtime = config.realtime;
    return std::unique_ptr<FrameSource>(std::make_unique<PoseGeneratorSource>(o));
  }
  RecordingSource::Options o;
  o.path = config.recording.path;
  o.realtime = config.realtime;
  return std::unique_ptr<FrameSource>(std::make_unique<RecordingSource>(std::move(o)));
}

}  // namespace cvbar
