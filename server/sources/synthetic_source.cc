#include "server/sources/synthetic_source.h"

#include <cmath>
#include <cstdio>

#include "server/base/clock.h"

namespace cvbar {

namespace {

std::vector<std::string> RigNames(const SyntheticRig& rig) {
  std::vector<std::string> names;
  for (const auto& c : rig.rig().cameras) names.push_back(c.name);
  return names;
}

}  // namespace

Status SyntheticSource::Options::Check() const {
  // The config's ranges (frame_source.cc's tables), for a source built by hand.
  SourceConfig c;
  c.fps = fps;
  c.synthetic.frame_count = frame_count;
  c.synthetic.start_time_s = start_time_s;
  CVBAR_RETURN_IF_ERROR(CheckOptionFields("source", c));
  CVBAR_RETURN_IF_ERROR(CheckOptionFields("source.synthetic", c.synthetic));
  if (fps == 0) return InvalidArgument("source.fps: must be > 0");
  return OkStatus();
}

SyntheticSource::SyntheticSource(SyntheticRig rig, Options options)
    : rig_(std::move(rig)), options_(options), board_(RigNames(rig_)) {
  CVBAR_CHECK(options_.Check().ok());
}

Result<std::unique_ptr<SyntheticSource>> SyntheticSource::FromConfig(const SourceConfig& config) {
  CVBAR_RETURN_IF_ERROR(config.Check());
  SyntheticRigOptions ro;
  ro.camera_count =
      config.cameras.empty() ? config.synthetic.cameras : static_cast<int>(config.cameras.size());
  ro.seed = config.synthetic.seed;
  ro.noise_sigma = config.synthetic.noise_sigma;
  CVBAR_RETURN_IF_ERROR(ro.Check());
  Result<SyntheticScene> scene = SceneByName(config.synthetic.scenario, MakeSyntheticCameras(ro));
  if (!scene.ok()) return InvalidArgument("source.synthetic.scenario: " + scene.status().message());
  CVBAR_ASSIGN_OR_RETURN(SyntheticRig rig, SyntheticRig::Create(ro, std::move(scene).value()));
  Options o;
  o.fps = config.fps;
  o.realtime = config.realtime;
  o.frame_count = config.synthetic.frame_count;
  o.start_time_s = config.synthetic.start_time_s;
  CVBAR_RETURN_IF_ERROR(o.Check());
  return std::make_unique<SyntheticSource>(std::move(rig), o);
}

std::string SyntheticSource::Describe() const {
  char buf[200];
  const CameraModel& c = rig_.rig().cameras.front();
  std::snprintf(buf, sizeof(buf), "synthetic(%s, %d x %dx%d @ %g Hz, %s clock)",
                rig_.scene().name.c_str(), camera_count(), c.width, c.height, options_.fps,
                options_.realtime ? "real-time" : "virtual");
  return buf;
}

Status SyntheticSource::Start() {
  if (started_) return FailedPrecondition("synthetic source: already started");
  started_ = true;
  origin_ns_ = MonotonicNowNs();
  for (int c = 0; c < camera_count(); ++c) board_.SetConnected(c, true);
  return OkStatus();
}

double SyntheticSource::SceneTime(const FrameSet& set) const {
  if (!options_.realtime)
    return options_.start_time_s + static_cast<double>(set.seq) / options_.fps;
  return options_.start_time_s + NsToSeconds(set.t_capture_ns - origin_ns_);
}

Result<FrameSet> SyntheticSource::Next() {
  if (!started_) return FailedPrecondition("synthetic source: Next() before Start()");
  if (stop_.stopped()) return Status(StatusCode::kCancelled, "synthetic source: stopped");
  if (options_.frame_count >= 0 && delivered_ >= options_.frame_count) {
    return OutOfRange("synthetic source: end after " + std::to_string(options_.frame_count) +
                      " frame sets");
  }
  const double period_ns = 1e9 / options_.fps;
  FrameSet set;
  if (options_.realtime) {
    // Skip the sets whose exposure has already passed (the consumer was late).
    const int64_t now = MonotonicNowNs();
    const int64_t due = static_cast<int64_t>(std::floor((now - origin_ns_) / period_ns));
    if (due > next_k_) {
      for (int c = 0; c < camera_count(); ++c)
        board_.Dropped(c, static_cast<uint64_t>(due - next_k_));
      next_k_ = due;
    }
    const int64_t t_capture = origin_ns_ + std::llround(next_k_ * period_ns);
    if (!stop_.SleepUntil(t_capture))
      return Status(StatusCode::kCancelled, "synthetic source: stopped");
    set.t_capture_ns = t_capture;
  } else {
    set.t_capture_ns = std::llround((options_.start_time_s + next_k_ / options_.fps) * 1e9);
  }
  set.seq = static_cast<uint64_t>(next_k_);
  const std::vector<cv::Mat> images = rig_.Render(SceneTime(set), set.seq);
  const int64_t now = MonotonicNowNs();
  for (int c = 0; c < camera_count(); ++c) {
    CameraFrame f;
    f.image = images[static_cast<size_t>(c)];
    f.t_capture_ns = set.t_capture_ns;
    f.seq = set.seq;
    set.frames.push_back(std::move(f));
    board_.Delivered(c, now);
  }
  ++next_k_;
  ++delivered_;
  return set;
}

}  // namespace cvbar
