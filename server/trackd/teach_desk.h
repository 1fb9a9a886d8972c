// TeachDesk: teaching a marker's colour (cvbar-pose teach) without stalling
// the pose stream. The work is split over the three threads that own its
// parts, so the network thread never waits for the tracker or the disk:
//   network thread   Submit(request, done) queues the request and returns
//   tracking thread  Serve(tracker), between frame sets: fits the colour on
//                    the latest frame set (kept by Push(), a FrameSetSink)
//                    and retunes the live tracker, which only this thread
//                    touches, so no lock is taken around Process()
//   worker thread    stores the retuned markers (`store`: the config file,
//                    validated before it replaces the old one), then calls
//                    done with the fit, or with the storing error
// At most kMaxPending requests wait; more get RESOURCE_EXHAUSTED at once.
// Stop() answers requests still queued with CANCELLED, finishes the stores
// already begun and joins the worker.
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "server/base/service_types.h"
#include "server/trackd/sink.h"
#include "server/vision/tracker.h"

namespace cvbar {

class TeachDesk final : public FrameSetSink {
 public:
  static constexpr size_t kMaxPending = 16;
  using Done = std::function<void(Result<TeachResult>)>;
  // Saves the markers whose colour a teach changed; empty: nothing is saved.
  using Store = std::function<Status(const std::vector<MarkerSpec>& retuned)>;

  explicit TeachDesk(Store store);
  ~TeachDesk() override;

  void Submit(const TeachRequest& request, Done done);  // any thread
  void Serve(Tracker* tracker);                         // tracking thread
  Status Push(const FrameSet& frames) override;         // tracking thread
  Status Stop() override;

 private:
  struct Pending {
    TeachRequest request;
    Done done;
  };
  void WorkerLoop();

  Store store_;
  FrameSet latest_;  // tracking thread only
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Pending> pending_;             // waiting for the tracking thread
  std::deque<std::function<void()>> jobs_;  // waiting for the worker
  bool stopping_ = false;
  std::thread worker_;
};

}  // namespace cvbar
