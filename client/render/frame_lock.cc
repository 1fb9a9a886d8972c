// The frame lock (client/render/frame_lock.h): the schedule's integer
// arithmetic, the rate from Hz, and FrameLock over its own PoseClient.
#include "client/render/frame_lock.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <thread>
#include <utility>

namespace cvbar {
namespace {

using i128 = __int128;
constexpr int64_t kNsPerS = 1'000'000'000;
constexpr int64_t kMaxLeadNs = kNsPerS;
constexpr int64_t kMaxBarrierAheadNs = 900'000'000;  // inside the daemon's 1 s window

}  // namespace

Result<FrameRate> FrameRateFromHz(double hz) {
  if (!std::isfinite(hz) || hz < 1 || hz > 1000)
    return InvalidArgument("frame_lock.rate: must be in [1, 1000] Hz, got " + std::to_string(hz));
  const double n = std::round(hz);
  if (std::abs(hz - n) < 1e-6) return FrameRate{static_cast<uint32_t>(n), 1};
  const double m = std::round(hz * 1.001);
  if (std::abs(m * 1000 / 1001 - hz) < 1e-4)
    return FrameRate{static_cast<uint32_t>(m) * 1000, 1001};
  return FrameRate{static_cast<uint32_t>(std::round(hz * 1000)), 1000};
}

Status LockSchedule::Check() const {
  if (rate.num < 1 || rate.den < 1)
    return InvalidArgument("frame_lock.rate: numerator and denominator must be >= 1, got " +
                           std::to_string(rate.num) + "/" + std::to_string(rate.den));
  if (rate.num < rate.den || rate.num > uint64_t{1000} * rate.den)
    return InvalidArgument("frame_lock.rate: must be in [1, 1000] frames/s, got " +
                           std::to_string(rate.num) + "/" + std::to_string(rate.den));
  if (epoch_ns < 0)
    return InvalidArgument("frame_lock.epoch_ns: must be >= 0, got " + std::to_string(epoch_ns));
  return OkStatus();
}

int64_t LockDisplayNs(const LockSchedule& s, uint64_t k) {
  const i128 t = s.epoch_ns + static_cast<i128>(k) * kNsPerS * s.rate.den / s.rate.num;
  return t > std::numeric_limits<int64_t>::max() ? std::numeric_limits<int64_t>::max()
                                                 : static_cast<int64_t>(t);
}

uint64_t LockFrameAtOrAfter(const LockSchedule& s, int64_t daemon_ns) {
  // floor(k * 1e9 * den / num) >= d  <=>  k * 1e9 * den >= d * num (d an
  // integer), so k = ceil(d * num / (1e9 * den)).
  const i128 d = static_cast<i128>(daemon_ns) - s.epoch_ns;
  if (d <= 0) return 0;
  const i128 step = static_cast<i128>(kNsPerS) * s.rate.den;
  const i128 k = (d * s.rate.num + step - 1) / step;
  return k > std::numeric_limits<uint64_t>::max() ? std::numeric_limits<uint64_t>::max()
                                                  : static_cast<uint64_t>(k);
}

LockedFrame NextLockedFrame(const LockSchedule& s, const ClockEstimate& clock,
                            int64_t client_now_ns, int64_t lead_ns, std::optional<uint64_t> after) {
  const i128 target = static_cast<i128>(client_now_ns) + clock.offset_ns + lead_ns;
  const int64_t target_ns = static_cast<int64_t>(std::clamp<i128>(
      target, std::numeric_limits<int64_t>::min(), std::numeric_limits<int64_t>::max()));
  LockedFrame f;
  f.index = LockFrameAtOrAfter(s, target_ns);
  if (after && f.index <= *after) f.index = *after + 1;
  if (after) f.skipped = f.index - *after - 1;
  f.display_daemon_ns = LockDisplayNs(s, f.index);
  f.display_client_ns = f.display_daemon_ns - clock.offset_ns;
  return f;
}

Status FrameLock::Options::Check() const {
  CVBAR_RETURN_IF_ERROR((LockSchedule{rate, epoch_ns}.Check()));
  const bool printable = std::all_of(group.begin(), group.end(), [](char c) {
    return static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) <= 0x7e;
  });
  if (group.size() > 64 || !printable)
    return InvalidArgument(
        "frame_lock.group: must be 1..64 printable ASCII characters (\"\": no "
        "barrier), got " +
        std::to_string(group.size()) + " bytes");
  if (members < 1 || members > 64)
    return InvalidArgument("frame_lock.members: must be in [1, 64], got " +
                           std::to_string(members));
  if (clock_sync_interval_ms < 10)
    return InvalidArgument("frame_lock.clock_sync_interval_ms: must be >= 10, got " +
                           std::to_string(clock_sync_interval_ms));
  return OkStatus();
}

Result<std::unique_ptr<FrameLock>> FrameLock::Create(const PoseClient::Options& client,
                                                     const Options& options) {
  return Create(std::make_unique<PoseClient>(client), options);
}

Result<std::unique_ptr<FrameLock>> FrameLock::Create(std::unique_ptr<PoseClient> client,
                                                     const Options& options) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  if (!client->connected()) CVBAR_RETURN_IF_ERROR(client->Connect());
  if (!client->clock().valid()) CVBAR_RETURN_IF_ERROR(client->SyncClock(4));
  if (!client->clock().valid())
    return FailedPrecondition("frame lock: no clock estimate of the daemon");
  return std::unique_ptr<FrameLock>(new FrameLock(std::move(client), options));
}

FrameLock::FrameLock(std::unique_ptr<PoseClient> client, const Options& options)
    : client_(std::move(client)),
      options_(options),
      schedule_{options.rate, options.epoch_ns},
      last_sync_ns_(client_->NowNs()) {}

Result<LockedFrame> FrameLock::Next(int64_t lead_ns) {
  if (lead_ns < 0 || lead_ns > kMaxLeadNs)
    return InvalidArgument("frame_lock.lead_ns: must be in [0, 1 s], got " +
                           std::to_string(lead_ns) + " ns");
  const int64_t now = client_->NowNs();
  if (options_.group.empty() &&
      now - last_sync_ns_ >= int64_t{options_.clock_sync_interval_ms} * 1'000'000) {
    CVBAR_RETURN_IF_ERROR(client_->SyncClock(1));
    last_sync_ns_ = now;
  }
  const ClockEstimate clock = client_->clock();
  if (!clock.valid()) return FailedPrecondition("frame lock: no clock estimate of the daemon");
  std::optional<uint64_t> after;
  if (have_last_) after = last_;
  const LockedFrame f = NextLockedFrame(schedule_, clock, client_->NowNs(), lead_ns, after);
  have_last_ = true;
  last_ = f.index;
  if (options_.pace) {
    const int64_t wait_ns = f.display_client_ns - lead_ns - client_->NowNs();
    if (wait_ns > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait_ns));
  }
  return f;
}

Result<BarrierOutcome> FrameLock::Ready(uint64_t k) {
  if (options_.group.empty()) return BarrierOutcome{};
  const int64_t daemon_now = client_->ToDaemonTime(client_->NowNs());
  SwapBarrierRequest r;
  r.group = options_.group;
  r.frame = k;
  r.members = options_.members;
  r.deadline_ns =
      std::clamp(LockDisplayNs(schedule_, k), daemon_now, daemon_now + kMaxBarrierAheadNs);
  CVBAR_ASSIGN_OR_RETURN(const SwapBarrierResult got, client_->SwapBarrier(r));
  return BarrierOutcome{got.complete, got.arrived, got.release_ns,
                        client_->ToClientTime(got.release_ns)};
}

}  // namespace cvbar
