#include "server/sources/pose_generator.h"

#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>

#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {

namespace {

constexpr double kTwoPi = 6.283185307179586;
// Amplitudes (m, rad) and frequencies (Hz) of the paths in the header.
constexpr double kAx = 0.20, kFx = 0.25;
constexpr double kAy = 0.15, kFy = 0.40;
constexpr double kZ0 = 0.60, kAz = 0.10, kFz = 0.15;
constexpr double kAa = 0.5, kFa = 0.20;
// Longest single sleep, so that Stop() wakes Next() soon.
constexpr int64_t kMaxSleepNs = 50'000'000;

bool SixDof(int i) { return i % 2 == 0; }

}  // namespace

ObjectInfo PoseGenerator::Info(int i) const {
  if (i == 0) return {"head", "head", 6};
  if (i == 1) return {"wand", "point", 3};
  return {"object" + std::to_string(i), SixDof(i) ? "rigid" : "point", SixDof(i) ? 6 : 3};
}

ObjectPose PoseGenerator::Pose(int i, int64_t t_ns) const {
  const double t = NsToSeconds(t_ns);
  const double p = kTwoPi * i / objects_;
  const double wx = kTwoPi * kFx, wy = kTwoPi * kFy, wz = kTwoPi * kFz;
  ObjectPose o;
  o.name = Info(i).name;
  o.dof = Info(i).dof;
  o.tracked = true;
  o.world_from_object.translation = {kAx * std::sin(wx * t + p), kAy * std::sin(wy * t + 2 * p),
                                     kZ0 + kAz * std::sin(wz * t + p)};
  o.velocity_in_world = {kAx * wx * std::cos(wx * t + p), kAy * wy * std::cos(wy * t + 2 * p),
                         kAz * wz * std::cos(wz * t + p)};
  if (o.dof == 6) {
    const double wa = kTwoPi * kFa;
    const double a = kAa * std::sin(wa * t + p);
    o.world_from_object.rotation = Eigen::Quaterniond(std::cos(a / 2), 0, std::sin(a / 2), 0);
    o.angular_velocity_in_world = {0, kAa * wa * std::cos(wa * t + p), 0};
  }
  o.raw_world_from_object = o.world_from_object;
  return o;
}

PoseFrame PoseGenerator::Frame(uint64_t seq, int64_t t_ns) const {
  PoseFrame f;
  f.seq = seq;
  f.t_capture_ns = t_ns;
  f.objects.reserve(objects_);
  for (int i = 0; i < objects_; ++i) f.objects.push_back(Pose(i, t_ns));
  return f;
}

PoseGeneratorSource::PoseGeneratorSource(Options options)
    : options_(options), generator_(options.objects) {
  period_ns_ = std::max<int64_t>(1, std::llround(1e9 / options_.fps));
}

std::string PoseGeneratorSource::Describe() const {
  char buf[128];
  std::snprintf(buf, sizeof buf, "poses(%d objects @ %g Hz, %s)", options_.objects, options_.fps,
                options_.realtime ? "CLOCK_MONOTONIC" : "virtual clock");
  return buf;
}

Status PoseGeneratorSource::Start() {
  if (started_) return FailedPrecondition("poses source: already started");
  started_ = true;
  t0_ns_ = options_.realtime ? MonotonicNowNs() : 0;
  return OkStatus();
}

void PoseGeneratorSource::Stop() {
  stop_ = true;
  if (missed_ > 0 && !reported_.exchange(true))
    CVBAR_LOG(kWarn, "sources",
              "poses source: %llu of %llu deadlines missed (the consumer was late)",
              static_cast<unsigned long long>(missed_.load()),
              static_cast<unsigned long long>(missed_.load() + delivered_.load()));
}

std::vector<ObjectInfo> PoseGeneratorSource::Objects() const {
  std::vector<ObjectInfo> v;
  for (int i = 0; i < generator_.objects(); ++i) v.push_back(generator_.Info(i));
  return v;
}

Result<FrameSet> PoseGeneratorSource::Next() {
  if (!started_) return FailedPrecondition("poses source: Next() before Start()");
  if (options_.max_frames >= 0 && static_cast<int64_t>(delivered_.load()) >= options_.max_frames)
    return OutOfRange("poses source: " + std::to_string(delivered_.load()) +
                      " frame sets delivered");
  // Deadline k: t0 + k / fps, computed from k (not by adding periods) so
  // rounding never accumulates.
  auto deadline = [this](uint64_t k) {
    return t0_ns_ + static_cast<int64_t>(std::llround(static_cast<double>(k) * 1e9 / options_.fps));
  };
  int64_t due = deadline(k_);
  if (options_.realtime) {
    const int64_t now = MonotonicNowNs();
    if (now - due > period_ns_) {  // more than a period late: skip, do not burst
      const uint64_t late_k =
          static_cast<uint64_t>(std::floor(static_cast<double>(now - t0_ns_) * options_.fps / 1e9));
      missed_ += late_k - k_;
      k_ = late_k;
      due = deadline(k_);
    }
    for (;;) {
      if (stop_) return Status(StatusCode::kCancelled, "poses source: stopped");
      const int64_t left = due - MonotonicNowNs();
      if (left <= 0) break;
      const int64_t wake = left > kMaxSleepNs ? MonotonicNowNs() + kMaxSleepNs : due;
      timespec ts{static_cast<time_t>(wake / 1'000'000'000),
                  static_cast<long>(wake % 1'000'000'000)};
      const int rc = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
      if (rc != 0 && rc != EINTR) return Internal("poses source: clock_nanosleep failed");
    }
  } else if (stop_) {
    return Status(StatusCode::kCancelled, "poses source: stopped");
  }
  FrameSet set;
  set.seq = delivered_++;
  set.t_capture_ns = due;
  ++k_;
  return set;
}

}  // namespace cvbar
