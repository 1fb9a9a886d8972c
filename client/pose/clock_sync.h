// ClockSync: estimates the offset between a client's clock and the daemon's
// CLOCK_MONOTONIC from NTP-style four-timestamp exchanges (pure, no I/O).
//
// One exchange: the client sends at t0 (its clock), the daemon reads the query
// at t1 and answers at t2 (daemon clock), the client reads the answer at t3.
// With offset θ defined by daemon = client + θ:
//   θ = ((t1 - t0) + (t2 - t3)) / 2      the offset, exact when both legs take
//                                        equally long
//   δ = (t3 - t0) - (t2 - t1)            the round trip spent on the wire
// Whatever the asymmetry of the two legs, the true offset lies within δ/2 of
// θ. So, as NTP's clock filter does, the estimate is θ of the sample with the
// smallest δ among the last `window` exchanges, and its uncertainty is that
// δ/2 plus `max_drift_ppm` times the age of the sample (the two clocks may run
// at slightly different rates since it was taken).
//
// The daemon's timestamps come off the network, so a sample is checked before
// any arithmetic on it: every difference above must fit in int64 (no signed
// overflow, whatever the daemon sends) and the round trip must be plausible
// (at most max_round_trip_s); anything else is refused and leaves the window
// unchanged.
//
//   ClockSync sync;
//   sync.Add({t0, t1, t2, t3});
//   ClockEstimate e = sync.Estimate(now);  // daemon_ns = client_ns + e.offset_ns
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>

#include "server/base/status.h"

namespace cvbar {

// One exchange, ns: t0, t3 on the client's clock; t1, t2 on the daemon's.
struct ClockSample {
  int64_t client_send_ns = 0;     // t0
  int64_t server_receive_ns = 0;  // t1
  int64_t server_send_ns = 0;     // t2
  int64_t client_receive_ns = 0;  // t3
};

// What a client knows about the daemon's clock.
struct ClockEstimate {
  int64_t offset_ns = 0;       // daemon = client + offset_ns
  int64_t uncertainty_ns = 0;  // |true offset - offset_ns| <= this (when samples > 0)
  int samples = 0;             // exchanges in the window; 0: no estimate yet
  int64_t rtt_ns = 0;          // δ of the chosen sample (the best round trip)
  bool valid() const { return samples > 0; }
};

class ClockSync {
 public:
  struct Options {
    size_t window = 16;          // exchanges kept (the filter's memory); >= 1
    double max_drift_ppm = 100;  // assumed worst rate difference of the clocks; >= 0
    // Longer exchanges are refused: a reply after this long says nothing
    // useful about the offset (its bound would be seconds wide). > 0.
    double max_round_trip_s = 10;
  };

  ClockSync() : ClockSync(Options{}) {}
  explicit ClockSync(Options options);

  // INVALID_ARGUMENT for an impossible sample (the answer came back before it
  // was sent: t3 < t0, or t2 < t1), one whose differences overflow int64 (the
  // clocks more than 2^63 ns apart: hostile or broken timestamps), or one
  // whose round trip t3 - t0 is over max_round_trip_s; the window is
  // unchanged then.
  Status Add(const ClockSample& sample);
  // The estimate at `client_now_ns` (ages the uncertainty; any client_now_ns
  // is safe, the uncertainty saturates); samples = 0 when nothing was added.
  ClockEstimate Estimate(int64_t client_now_ns) const;
  void Reset() { samples_.clear(); }
  size_t size() const { return samples_.size(); }

  // The two per-exchange figures, for tests and logs; of a sample Add
  // accepts (others may overflow: a bug).
  static int64_t Offset(const ClockSample& s);
  static int64_t Delay(const ClockSample& s);  // clamped at 0

 private:
  Options options_;
  std::deque<ClockSample> samples_;  // oldest first
};

}  // namespace cvbar
