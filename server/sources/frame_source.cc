#include "server/sources/frame_source.h"

#include "server/sim/scenarios.h"
#include "server/sources/file_sources.h"
#include "server/sources/pose_generator.h"
#include "server/sources/recording.h"
#include "server/sources/synthetic_source.h"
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

Status SourceConfig::Check() const {
  const bool files = kind == "images" || kind == "video";
  if (kind != "synthetic" && !files && kind != "v4l2" && kind != "recording" && kind != "poses") {
    return InvalidArgument(
        "source.kind: must be one of synthetic, images, video, v4l2, recording, poses (got \"" +
        kind + "\")");
  }
  if (kind == "video" ? !(fps >= 0) : !(fps > 0 && fps <= 10000))
    return InvalidArgument(kind == "video" ? "source.fps: must be >= 0 (0: the file's rate)"
                                           : "source.fps: must be in (0, 10000]");
  if (kind == "synthetic") {
    if (cameras.empty() && synthetic.cameras < 1)
      return InvalidArgument("source.synthetic.cameras: must be >= 1");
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
    if (!(synthetic.noise_sigma >= 0 && synthetic.noise_sigma <= 50))
      return InvalidArgument("source.synthetic.noise_sigma: must be in [0, 50]");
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
  if (kind == "images" && start_index < 0)
    return InvalidArgument("source.start_index: must be >= 0");
  if (kind == "v4l2") {
    V4l2Source::Options o;
    for (const auto& c : cameras) o.devices.push_back(c.device);
    o.v4l2 = v4l2;
    o.fps = fps;
    CVBAR_RETURN_IF_ERROR(o.Check());
  }
  if (kind == "recording" && recording.path.empty())
    return InvalidArgument("source.recording.path: missing");
  if (kind == "poses" && !(objects >= 1 && objects <= 1000))
    return InvalidArgument("source.objects: must be in [1, 1000], got " + std::to_string(objects));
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
    for (const auto& c : config.cameras) o.devices.push_back(c.device);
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
