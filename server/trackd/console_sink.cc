// Copying the tracker's output for the console (console_sink.h).
#include "server/trackd/console_sink.h"

#include <cstdio>
#include <filesystem>

#include "server/base/clock.h"
#include "server/sources/synthetic_source.h"

namespace cvbar {

Result<std::unique_ptr<ConsoleSink>> ConsoleSink::Create(const DaemonConfig& config, const Rig& rig,
                                                         const FrameSource& source,
                                                         PoseService* service) {
  const ConsoleConfig& cc = config.console;
  ConsoleOptions o;
  o.bind = cc.bind_address;
  o.port = cc.port;
  o.root = cc.root;
  o.image_rate_hz = cc.image_rate_hz;
  o.state_rate_hz = cc.state_rate_hz;
  o.jpeg_quality = cc.jpeg_quality;
  o.max_connections = cc.max_connections;
  if (!config.network.token_file.empty()) {
    CVBAR_ASSIGN_OR_RETURN(TokenTable tokens, LoadTokenFile(config.network.token_file));
    o.tokens = std::move(tokens);
  }
  if (config.path.front() != '<') {
    // Beside the config file ("trackd.yaml" alone: the working directory).
    const std::filesystem::path dir = std::filesystem::path(config.path).parent_path();
    o.calibration_dir = (dir.empty() ? std::filesystem::path(".") : dir).string();
    o.save_control = [path = config.path](int camera, const std::string& name, int64_t value) {
      return StoreCameraControl(path, camera, name, value);
    };
  }

  ConsoleSetup setup;
  setup.name = config.name;
  setup.source = source.Describe();
  setup.rig = rig;
  setup.canvas_width_m = config.canvas.width_m;
  setup.canvas_height_m = config.canvas.height_m;
  if (config.source.kind == "v4l2")
    for (const SourceCameraConfig& c : config.source.cameras) setup.devices.push_back(c.device);

  std::unique_ptr<ConsoleSink> sink(new ConsoleSink());
  sink->synthetic_ = dynamic_cast<const SyntheticSource*>(&source);
  setup.synthetic = sink->synthetic_ != nullptr;
  CVBAR_ASSIGN_OR_RETURN(sink->console_, Console::Create(std::move(o), std::move(setup), service));
  Status started = sink->console_->Start();
  if (!started.ok()) return Status(started.code(), "console: " + started.message());
  std::fprintf(stderr, "cvbar-trackd: console on http://%s:%d/\n", cc.bind_address.c_str(),
               sink->console_->port());
  return sink;
}

Status ConsoleSink::Push(const TrackerOutput& out) {
  const int64_t now = MonotonicNowNs();
  if (!console_->FrameDue(now)) return OkStatus();
  auto frame = std::make_shared<ConsoleFrame>();
  frame->seq = out.frames.seq;
  frame->t_capture_ns = out.frames.t_capture_ns;
  frame->poses = out.poses;
  frame->stats = out.stats;
  if (const Tracker* t = out.tracker) {
    frame->markers = t->candidates();
    frame->colours = t->colours();
    frame->marker_specs = t->options().markers;
    frame->images = console_->ImagesDue(now);
    const int n = static_cast<int>(t->rig().cameras.size());
    frame->cameras.resize(n);
    for (int c = 0; c < n; ++c) {
      CameraSample& s = frame->cameras[c];
      s.blobs = t->blobs(c);
      s.gains = t->front_end(c).gains();
      if (c < static_cast<int>(out.frames.frames.size())) {
        const CameraFrame& f = out.frames.frames[c];
        s.seq = f.seq;
        s.t_capture_ns = f.t_capture_ns;
        // Copies: the source may reuse its buffers for the next frame.
        if (frame->images && f.ok()) {
          s.image = f.image.clone();
          s.motion_mask = t->front_end(c).motion().moving_mask().clone();
        }
      }
    }
  }
  if (synthetic_) {
    const GroundTruth truth = synthetic_->TruthFor(out.frames);
    if (truth.has_head)
      frame->truth =
          ConsoleTruth{truth.world_from_head, truth.left_eye_in_world, truth.right_eye_in_world};
  }
  console_->Offer(std::move(frame));
  return OkStatus();
}

Status ConsoleSink::Stop() {
  console_->Stop();
  return OkStatus();
}

}  // namespace cvbar
