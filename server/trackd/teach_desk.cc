#include "server/trackd/teach_desk.h"

#include "server/base/log.h"

namespace cvbar {

TeachDesk::TeachDesk(Store store) : store_(std::move(store)) {
  worker_ = std::thread([this] { WorkerLoop(); });
}

TeachDesk::~TeachDesk() { (void)Stop(); }

void TeachDesk::Submit(const TeachRequest& request, Done done) {
  bool stopping;
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping = stopping_;
    if (!stopping && pending_.size() < kMaxPending) {
      pending_.push_back({request, std::move(done)});
      return;
    }
  }
  done(stopping ? Status(StatusCode::kCancelled, "teach: the daemon is stopping")
                : ResourceExhausted("teach: " + std::to_string(kMaxPending) +
                                    " requests are already waiting"));
}

Status TeachDesk::Push(const FrameSet& frames) {
  latest_ = frames;  // cv::Mat shares pixels: no copy
  return OkStatus();
}

void TeachDesk::Serve(Tracker* tracker) {
  std::deque<Pending> work;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (pending_.empty()) return;
    work.swap(pending_);
  }
  for (Pending& p : work) {
    Result<TeachResult> r = tracker->Teach(latest_, p.request);
    if (!r.ok()) {
      p.done(r.status());
      continue;
    }
    CVBAR_LOG(kInfo, "trackd", "taught '%s': hue %.0f..%.0f sat >= %.0f val >= %.0f",
              r->marker.c_str(), r->hue_min, r->hue_max, r->sat_min, r->val_min);
    // Every marker of the taught marker's colour class was retuned with it.
    std::vector<MarkerSpec> retuned;
    const std::vector<MarkerSpec>& markers = tracker->options().markers;
    const MarkerColour* taught = nullptr;
    for (const MarkerSpec& m : markers)
      if (m.name == p.request.marker) taught = &m.colour;
    for (const MarkerSpec& m : markers)
      if (taught && m.colour == *taught) retuned.push_back(m);
    std::lock_guard<std::mutex> lock(mu_);
    jobs_.push_back([this, result = *r, retuned = std::move(retuned), done = std::move(p.done)] {
      Status s = store_ ? store_(retuned) : OkStatus();
      if (!s.ok()) {
        CVBAR_LOG(kWarn, "trackd", "teach: tracking retuned but not stored: %s",
                  s.ToString().c_str());
        done(Status(s.code(), "teach: tracking retuned but not stored: " + s.message()));
        return;
      }
      done(result);
    });
    cv_.notify_one();
  }
}

void TeachDesk::WorkerLoop() {
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    cv_.wait(lock, [this] { return stopping_ || !jobs_.empty(); });
    if (jobs_.empty()) return;  // stopping, and every store done
    std::function<void()> job = std::move(jobs_.front());
    jobs_.pop_front();
    lock.unlock();
    job();
    lock.lock();
  }
}

Status TeachDesk::Stop() {
  std::deque<Pending> cancelled;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_ && !worker_.joinable()) return OkStatus();
    stopping_ = true;
    cancelled.swap(pending_);
  }
  cv_.notify_all();
  for (Pending& p : cancelled)
    p.done(Status(StatusCode::kCancelled, "teach: the daemon is stopping"));
  if (worker_.joinable()) worker_.join();
  latest_ = FrameSet{};
  return OkStatus();
}

}  // namespace cvbar
