// V4l2Source: one V4l2Camera per device, each read by its own capture thread
// that reconnects a camera that stops, and a FrameSynchronizer pairing their
// frames into sets for Next() (v4l2_source.h).
#include "server/sources/v4l2_source.h"

#include <algorithm>
#include <chrono>
#include <cstdio>

#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {

Status V4l2Source::Options::Check() const {
  if (devices.empty()) return InvalidArgument("source.cameras: need at least one camera");
  for (size_t i = 0; i < devices.size(); ++i) {
    if (devices[i].empty())
      return InvalidArgument("source.cameras[" + std::to_string(i) + "].device: missing");
  }
  // UVC cameras stream at most some hundreds of frames a second.
  if (!(fps > 0 && fps <= 1000))
    return InvalidArgument("source.fps: must be in (0, 1000] Hz for v4l2");
  CVBAR_RETURN_IF_ERROR(CheckOptionFields("source.v4l2", v4l2));  // frame_source.cc
  if (v4l2.width & 1) return InvalidArgument("source.v4l2.width: must be even (YUYV pairs pixels)");
  if (FourccFromName(v4l2.pixel_format) == 0)
    return InvalidArgument("source.v4l2.pixel_format: must be YUYV or MJPEG (got \"" +
                           v4l2.pixel_format + "\")");
  return OkStatus();
}

namespace {

FrameSyncOptions SyncOptionsFor(const V4l2Source::Options& o) {
  FrameSyncOptions s;
  s.camera_count = static_cast<int>(o.devices.size());
  const double period_ms = 1000.0 / o.fps;
  s.tolerance_ns = SecondsToNs(
      1e-3 * (o.v4l2.pair_tolerance_ms > 0 ? o.v4l2.pair_tolerance_ms : 0.5 * period_ms));
  s.max_wait_ns = SecondsToNs(1e-3 * (o.v4l2.max_wait_ms > 0 ? o.v4l2.max_wait_ms : 3 * period_ms));
  s.max_queue = static_cast<size_t>(std::max(4, o.v4l2.buffers * 2));
  return s;
}

// What camera c's device is opened with.
V4l2Camera::Request RequestFor(const V4l2Source::Options& o, size_t c) {
  V4l2Camera::Request req;
  req.device = o.devices[c];
  req.format = {FourccFromName(o.v4l2.pixel_format), o.v4l2.width, o.v4l2.height};
  req.fps = o.fps;
  req.buffers = o.v4l2.buffers;
  if (c < o.controls.size()) req.controls = o.controls[c];
  return req;
}

}  // namespace

V4l2Source::V4l2Source(Options options)
    : options_([&] {
        CVBAR_CHECK(options.Check().ok());
        return std::move(options);
      }()),
      board_([&] {
        std::vector<SourceCameraConfig> cams(options_.devices.size());
        for (size_t i = 0; i < cams.size(); ++i)
          cams[i].name = i < options_.names.size() && !options_.names[i].empty()
                             ? options_.names[i]
                             : options_.devices[i];
        return CameraNames(cams, static_cast<int>(cams.size()));
      }()),
      sync_(SyncOptionsFor(options_)) {}

V4l2Source::~V4l2Source() { Stop(); }

std::string V4l2Source::Describe() const {
  std::string s = "v4l2(";
  for (size_t i = 0; i < options_.devices.size(); ++i) {
    s += (i ? ", " : "") + (i < described_.size() ? described_[i] : options_.devices[i]);
  }
  return s + ")";
}

Status V4l2Source::Start() {
  if (started_) return FailedPrecondition("v4l2: already started");
  // Open every camera here so that configuration errors come back to the caller.
  std::vector<std::unique_ptr<V4l2Camera>> cams;
  for (size_t i = 0; i < options_.devices.size(); ++i) {
    auto cam = std::make_unique<V4l2Camera>();
    CVBAR_RETURN_IF_ERROR(cam->Open(RequestFor(options_, i)));
    described_.push_back(cam->Describe());
    CVBAR_LOG(kInfo, "sources", "opened %s", described_.back().c_str());
    board_.SetConnected(static_cast<int>(i), true);
    cams.push_back(std::move(cam));
  }
  started_ = true;
  last_frame_ns_ = MonotonicNowNs();
  for (size_t i = 0; i < cams.size(); ++i) {
    threads_.emplace_back(&V4l2Source::CaptureLoop, this, static_cast<int>(i), std::move(cams[i]));
  }
  return OkStatus();
}

void V4l2Source::CaptureLoop(int camera, std::unique_ptr<V4l2Camera> cam) {
  const size_t c = static_cast<size_t>(camera);
  const V4l2Camera::Request req = RequestFor(options_, c);
  int64_t last_ok = MonotonicNowNs();
  auto disconnect = [&](const std::string& why) {
    cam->Close();
    board_.SetConnected(camera, false);
    board_.SetError(camera, why);
    CVBAR_LOG(kWarn, "sources", "%s; reconnecting every %.1f s", why.c_str(),
              options_.v4l2.reconnect_interval_s);
    std::lock_guard<std::mutex> lock(mu_);
    sync_.SetConnected(camera, false);
  };
  while (!stop_.stopped()) {
    if (!cam->is_open()) {
      if (!stop_.SleepFor(options_.v4l2.reconnect_interval_s)) break;
      const Status st = cam->Open(req);
      if (!st.ok()) {
        board_.SetError(camera, st.message());
        continue;
      }
      CVBAR_LOG(kInfo, "sources", "reconnected %s", cam->Describe().c_str());
      board_.SetConnected(camera, true);
      {
        std::lock_guard<std::mutex> lock(mu_);
        sync_.SetConnected(camera, true);
      }
      last_ok = MonotonicNowNs();
    }
    uint64_t skipped = 0;
    Result<CameraFrame> r = cam->Read(0.1, &skipped);
    if (skipped > 0) board_.Dropped(camera, skipped);
    const int64_t now = MonotonicNowNs();
    if (r.ok()) {
      last_ok = now;
      std::lock_guard<std::mutex> lock(mu_);
      sync_.Push(camera, std::move(r).value());
      last_frame_ns_ = now;
      cv_.notify_all();
      continue;
    }
    switch (r.status().code()) {
      case StatusCode::kDeadlineExceeded:
        if (NsToSeconds(now - last_ok) > options_.v4l2.frame_timeout_s) {
          char why[200];
          std::snprintf(why, sizeof(why), "%s: no frame for %.1f s", req.device.c_str(),
                        options_.v4l2.frame_timeout_s);
          disconnect(why);
        }
        break;
      case StatusCode::kDataLoss:
        board_.Dropped(camera);
        board_.SetError(camera, r.status().message());
        break;
      default:
        disconnect(r.status().message());
        break;
    }
  }
  cam->Close();
  board_.SetConnected(camera, false);
}

Result<FrameSet> V4l2Source::Next() {
  if (!started_) return FailedPrecondition("v4l2: Next() before Start()");
  std::unique_lock<std::mutex> lock(mu_);
  while (true) {
    if (stop_.stopped()) return Status(StatusCode::kCancelled, "v4l2: stopped");
    const int64_t now = MonotonicNowNs();
    std::vector<uint64_t> dropped_before(options_.devices.size());
    for (size_t c = 0; c < dropped_before.size(); ++c)
      dropped_before[c] = sync_.dropped(static_cast<int>(c));
    std::optional<FrameSet> set = sync_.Pop(now);
    for (size_t c = 0; c < dropped_before.size(); ++c) {
      const uint64_t d = sync_.dropped(static_cast<int>(c)) - dropped_before[c];
      if (d > 0) board_.Dropped(static_cast<int>(c), d);
    }
    if (set) {
      for (size_t c = 0; c < set->frames.size(); ++c) {
        if (set->frames[c].ok()) {
          board_.Delivered(static_cast<int>(c), now);
        } else {
          board_.Dropped(static_cast<int>(c));
        }
      }
      return std::move(*set);
    }
    if (NsToSeconds(now - last_frame_ns_) > options_.v4l2.frame_timeout_s) {
      last_frame_ns_ = now;
      char msg[120];
      std::snprintf(msg, sizeof(msg), "v4l2: no camera delivered a frame for %.1f s",
                    options_.v4l2.frame_timeout_s);
      return Unavailable(msg);
    }
    cv_.wait_for(lock, std::chrono::milliseconds(5));
  }
}

void V4l2Source::Stop() {
  stop_.Stop();
  cv_.notify_all();
  for (auto& t : threads_)
    if (t.joinable()) t.join();
  threads_.clear();
}

}  // namespace cvbar
