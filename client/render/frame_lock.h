// Frame lock: renderers on several display machines (a CAVE's walls, the two
// projectors of a passive stereo pair) change frames together.
//
// The schedule needs no talking: every member of a lock group presents frame
// k for the display time
//   t(k) = epoch_ns + floor(k * 1e9 * rate.den / rate.num)      (daemon clock)
// on cvbar-trackd's CLOCK_MONOTONIC (epoch 0 by default: the daemon clock's
// zero), with the exact integer arithmetic above (128-bit), so members that
// agree on the daemon's time agree on k and on t(k) to the nanosecond. Each
// member maps its own clock to the daemon's with its pose client's clock
// estimate (client/pose/clock_sync.h: daemon_ns = client_ns + offset_ns).
// Before rendering, a member asks for the next frame: the smallest k whose
// t(k) is at least now + lead (lead: its render time plus a margin) and after
// the frame it showed last; a member that fell behind so skips indices (the
// frames it dropped to rejoin), it never shows a frame late.
//
// The swap barrier (optional; server/net/README.md, "Swap barrier") closes
// the remaining gap: after rendering k, each member reports it and waits
// until every member has (or until t(k): a member that falls behind never
// holds the others past the display time), then presents. Incomplete: some
// member did not make it; present anyway (or drop k) and carry on.
//
//   FrameLock::Options lo{.rate = {60, 1}, .group = "cave", .members = 4};
//   CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<FrameLock> lock, FrameLock::Create(pose_options, lo));
//   for (;;) {  // Next returns at f's display time minus the lead (Options::pace)
//     CVBAR_ASSIGN_OR_RETURN(LockedFrame f, lock->Next(render_ns + margin_ns));
//     Render(f.display_client_ns);
//     CVBAR_ASSIGN_OR_RETURN(BarrierOutcome b, lock->Ready(f.index));
//     Present();  // at the refresh nearest f.display_client_ns
//   }
//
// FrameLock uses a PoseClient connection of its own (not the renderer's pose
// stream, whose reads run on their own thread): the same host, port and
// token; it blocks in Ready() for at most the time until t(k) plus a query's
// round trip. Not thread-safe: one frame loop per FrameLock.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "client/pose/clock_sync.h"
#include "client/pose/pose_client.h"
#include "server/base/service_types.h"
#include "server/base/status.h"

namespace cvbar {

// Frames per second as a fraction: {60, 1}, {60000, 1001} (59.94 Hz).
struct FrameRate {
  uint32_t num = 60;
  uint32_t den = 1;
};

// The nearest fraction a display's rate in Hz names: an integer n (within
// 1e-6), n * 1000 / 1001 (NTSC-style, within 1e-4 Hz), else millihertz.
// INVALID_ARGUMENT "frame_lock.rate: ..." outside [1, 1000] Hz.
Result<FrameRate> FrameRateFromHz(double hz);

// The schedule shared by a lock group.
struct LockSchedule {
  FrameRate rate;
  int64_t epoch_ns = 0;  // t(0), daemon clock
  // INVALID_ARGUMENT naming the field: rate num and den >= 1, between 1 and
  // 1000 frames/s; epoch >= 0.
  Status Check() const;
};

// t(k), daemon clock (saturates at INT64_MAX).
int64_t LockDisplayNs(const LockSchedule& schedule, uint64_t k);
// The smallest k with t(k) >= daemon_ns (0 for times before the epoch).
uint64_t LockFrameAtOrAfter(const LockSchedule& schedule, int64_t daemon_ns);

// A frame to render: its index and display time on both clocks.
struct LockedFrame {
  uint64_t index = 0;
  int64_t display_daemon_ns = 0;
  int64_t display_client_ns = 0;  // display_daemon_ns - offset_ns
  uint64_t skipped = 0;           // indices passed over since the previous frame
};

// The smallest k after `after` (none: any k) with t(k) >= client_now_ns +
// clock.offset_ns + lead_ns (the caller checks that `clock` is valid).
LockedFrame NextLockedFrame(const LockSchedule& schedule, const ClockEstimate& clock,
                            int64_t client_now_ns, int64_t lead_ns,
                            std::optional<uint64_t> after = std::nullopt);

// How the swap barrier released frame k.
struct BarrierOutcome {
  bool complete = true;           // every member had k (true without a barrier)
  uint32_t arrived = 1;           // members whose report of k counted (0: this one was late)
  int64_t release_daemon_ns = 0;  // 0 without a barrier
  int64_t release_client_ns = 0;
};

class FrameLock {
 public:
  struct Options {
    FrameRate rate;
    int64_t epoch_ns = 0;
    std::string group = "";  // swap barrier group (1..64 printable characters); "": no barrier
    uint32_t members = 1;    // renderers in the group, [1, 64]
    // Without a barrier nothing else talks to the daemon: Next() runs one
    // clock exchange when the last was this long ago (ms, >= 10).
    int clock_sync_interval_ms = 1000;
    // Next() sleeps until the frame's display time minus the lead, so a
    // loop that presents without waiting for a refresh (a file or shared
    // memory sink) keeps the schedule instead of running ahead. false: it
    // returns at once (a swap chain's present paces the loop).
    bool pace = true;
    // INVALID_ARGUMENT naming the field ("frame_lock.members: ...").
    Status Check() const;
  };

  // Connects `client` (clock sync on connect: its burst must be >= 1) and
  // checks `options`. kUnavailable when the daemon does not answer;
  // FAILED_PRECONDITION when it gave no clock estimate.
  static Result<std::unique_ptr<FrameLock>> Create(const PoseClient::Options& client,
                                                   const Options& options);
  // Takes a client (connected or not; Create's checks apply).
  static Result<std::unique_ptr<FrameLock>> Create(std::unique_ptr<PoseClient> client,
                                                   const Options& options);

  // The next frame to render: NextLockedFrame after the previous one, with
  // lead_ns in [0, 1 s] (INVALID_ARGUMENT otherwise); with Options::pace it
  // returns at its display time minus lead_ns. kUnavailable when the clock
  // exchange found the connection lost.
  Result<LockedFrame> Next(int64_t lead_ns);
  // Frame k is rendered: with a barrier, reports it and waits for the
  // release, at most until t(k) (held within the daemon's 1 s window: a t(k)
  // already past is sent as now, one further than 0.9 s ahead as now + 0.9 s);
  // without a barrier, complete at once. The PoseClient's
  // errors pass through (kUnavailable, INVALID_ARGUMENT naming the field).
  Result<BarrierOutcome> Ready(uint64_t k);

  const LockSchedule& schedule() const { return schedule_; }
  PoseClient& client() { return *client_; }

 private:
  FrameLock(std::unique_ptr<PoseClient> client, const Options& options);

  std::unique_ptr<PoseClient> client_;
  Options options_;
  LockSchedule schedule_;
  bool have_last_ = false;
  uint64_t last_ = 0;
  int64_t last_sync_ns_ = 0;  // client clock
};

}  // namespace cvbar
