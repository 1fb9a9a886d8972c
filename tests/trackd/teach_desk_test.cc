// The teach desk: a request is queued by the caller (the network thread),
// fitted by the tracking thread between frame sets and stored by the desk's
// worker; nobody waits for anybody else.
#include "server/trackd/teach_desk.h"

#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <future>
#include <mutex>

#include "tests/vision/tracker_scenes.h"

namespace cvbar {
namespace {

// A request for the red ball of the static scene, seen by camera 0.
TeachRequest BallRequest(const SyntheticRig& rig) {
  Eigen::Vector2d px;
  EXPECT_TRUE(rig.rig().cameras[0].Project({0, 0, 1.5}, &px));
  TeachRequest r;
  r.camera = 0;
  r.x = static_cast<int>(px.x()) - 3;
  r.y = static_cast<int>(px.y()) - 3;
  r.width = r.height = 7;
  r.marker = "ball";
  return r;
}

// A store that blocks until released, like a slow disk.
struct SlowStore {
  std::mutex mu;
  std::condition_variable cv;
  bool released = false;
  std::vector<MarkerSpec> stored;
  Status Store(const std::vector<MarkerSpec>& markers) {
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [this] { return released; });
    stored = markers;
    return OkStatus();
  }
  void Release() {
    std::lock_guard<std::mutex> lock(mu);
    released = true;
    cv.notify_all();
  }
};

TEST(TeachDesk, NeitherTheCallerNorTheTrackerWaitsForTheDisk) {
  SyntheticRig rig(SyntheticRigOptions{}, StaticMarkerScene());
  auto tracker = Tracker::Create(test::SingleMarkerOptions("red"), rig.rig()).value();
  SlowStore slow;
  TeachDesk desk([&](const std::vector<MarkerSpec>& m) { return slow.Store(m); });
  const FrameSet set = test::RenderSet(rig, 0.0, 0);
  tracker->Process(set);
  ASSERT_TRUE(desk.Push(set).ok());

  std::promise<Result<TeachResult>> answer;
  std::future<Result<TeachResult>> answered = answer.get_future();
  desk.Submit(BallRequest(rig), [&](Result<TeachResult> r) { answer.set_value(std::move(r)); });
  // Submit returned at once; nothing is fitted until the tracking thread serves.
  EXPECT_EQ(answered.wait_for(std::chrono::milliseconds(50)), std::future_status::timeout);
  const MarkerColour before = tracker->options().markers[0].colour;
  desk.Serve(tracker.get());  // returns although the store is blocked
  const MarkerColour after = tracker->options().markers[0].colour;
  EXPECT_TRUE(after.hue_min != before.hue_min || after.sat_min != before.sat_min ||
              after.val_min != before.val_min);
  // The tracker keeps running while the store waits.
  tracker->Process(test::RenderSet(rig, 1.0 / 60, 1));
  EXPECT_EQ(answered.wait_for(std::chrono::milliseconds(50)), std::future_status::timeout);
  slow.Release();
  ASSERT_EQ(answered.wait_for(std::chrono::seconds(10)), std::future_status::ready);
  Result<TeachResult> r = answered.get();
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->marker, "ball");
  ASSERT_EQ(slow.stored.size(), 1u);
  EXPECT_EQ(slow.stored[0].name, "ball");
  EXPECT_DOUBLE_EQ(slow.stored[0].colour.hue_min, r->hue_min);
  EXPECT_TRUE(desk.Stop().ok());
}

TEST(TeachDesk, EveryMarkerOfTheRetunedColourIsStored) {
  SyntheticRig rig(SyntheticRigOptions{}, StaticMarkerScene());
  TrackerOptions options = test::SingleMarkerOptions("red");
  options.markers.push_back(test::Marker("spare", "red"));  // same colour class
  options.markers.push_back(test::Marker("other", "green"));
  auto tracker = Tracker::Create(options, rig.rig()).value();
  std::vector<std::string> stored;
  TeachDesk desk([&](const std::vector<MarkerSpec>& m) {
    for (const MarkerSpec& s : m) stored.push_back(s.name);
    return OkStatus();
  });
  const FrameSet set = test::RenderSet(rig, 0.0, 0);
  ASSERT_TRUE(desk.Push(set).ok());
  std::promise<Result<TeachResult>> answer;
  desk.Submit(BallRequest(rig), [&](Result<TeachResult> r) { answer.set_value(std::move(r)); });
  desk.Serve(tracker.get());
  ASSERT_TRUE(answer.get_future().get().ok());
  EXPECT_EQ(stored, (std::vector<std::string>{"ball", "spare"}));
  EXPECT_TRUE(desk.Stop().ok());
}

TEST(TeachDesk, AFailedStoreIsReportedAndAFullQueueRefuses) {
  SyntheticRig rig(SyntheticRigOptions{}, StaticMarkerScene());
  auto tracker = Tracker::Create(test::SingleMarkerOptions("red"), rig.rig()).value();
  TeachDesk desk([](const std::vector<MarkerSpec>&) { return Unavailable("disk full"); });
  ASSERT_TRUE(desk.Push(test::RenderSet(rig, 0.0, 0)).ok());
  std::promise<Result<TeachResult>> answer;
  desk.Submit(BallRequest(rig), [&](Result<TeachResult> r) { answer.set_value(std::move(r)); });
  desk.Serve(tracker.get());
  const Result<TeachResult> failed = answer.get_future().get();
  ASSERT_FALSE(failed.ok());
  EXPECT_NE(failed.status().message().find("not stored: disk full"), std::string::npos);

  std::atomic<int> refused{0}, cancelled{0};
  for (size_t i = 0; i < TeachDesk::kMaxPending + 3; ++i) {
    desk.Submit(BallRequest(rig), [&](Result<TeachResult> r) {
      if (r.status().code() == StatusCode::kResourceExhausted) ++refused;
      if (r.status().code() == StatusCode::kCancelled) ++cancelled;
    });
  }
  EXPECT_EQ(refused.load(), 3);
  EXPECT_TRUE(desk.Stop().ok());  // the queued ones are answered, not lost
  EXPECT_EQ(cancelled.load(), static_cast<int>(TeachDesk::kMaxPending));
}

}  // namespace
}  // namespace cvbar
