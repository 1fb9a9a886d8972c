#include "client/pose/clock_sync.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace cvbar {

ClockSync::ClockSync(Options options) : options_(options) {
  if (options_.window < 1) options_.window = 1;
  if (!(options_.max_drift_ppm >= 0)) options_.max_drift_ppm = 0;
  if (!(options_.max_round_trip_s > 0)) options_.max_round_trip_s = Options{}.max_round_trip_s;
}

int64_t ClockSync::Offset(const ClockSample& s) {
  // Halve each difference first: the sum of two offsets of ~2^62 cannot overflow.
  const int64_t a = s.server_receive_ns - s.client_send_ns;
  const int64_t b = s.server_send_ns - s.client_receive_ns;
  return a / 2 + b / 2 + (a % 2 + b % 2) / 2;
}

int64_t ClockSync::Delay(const ClockSample& s) {
  const int64_t d =
      (s.client_receive_ns - s.client_send_ns) - (s.server_send_ns - s.server_receive_ns);
  return std::max<int64_t>(d, 0);  // clock granularity can make it slightly negative
}

Status ClockSync::Add(const ClockSample& s) {
  if (s.client_receive_ns < s.client_send_ns)
    return InvalidArgument("clock sample: client_receive_ns " +
                           std::to_string(s.client_receive_ns) + " is before client_send_ns " +
                           std::to_string(s.client_send_ns));
  if (s.server_send_ns < s.server_receive_ns)
    return InvalidArgument("clock sample: server_send_ns " + std::to_string(s.server_send_ns) +
                           " is before server_receive_ns " + std::to_string(s.server_receive_ns));
  // Every difference Offset() and Delay() take must fit in int64; the two
  // legs of Delay are then both in [0, 2^63) and their difference fits too.
  int64_t round_trip, hold, out_leg, back_leg;
  if (__builtin_sub_overflow(s.client_receive_ns, s.client_send_ns, &round_trip) ||
      __builtin_sub_overflow(s.server_send_ns, s.server_receive_ns, &hold) ||
      __builtin_sub_overflow(s.server_receive_ns, s.client_send_ns, &out_leg) ||
      __builtin_sub_overflow(s.server_send_ns, s.client_receive_ns, &back_leg))
    return InvalidArgument("clock sample: timestamps " + std::to_string(s.client_send_ns) + ", " +
                           std::to_string(s.server_receive_ns) + ", " +
                           std::to_string(s.server_send_ns) + ", " +
                           std::to_string(s.client_receive_ns) + " are more than 2^63 ns apart");
  if (static_cast<double>(round_trip) > options_.max_round_trip_s * 1e9)
    return InvalidArgument("clock sample: round trip of " + std::to_string(round_trip) +
                           " ns is longer than max_round_trip_s");
  samples_.push_back(s);
  while (samples_.size() > options_.window) samples_.pop_front();
  return OkStatus();
}

ClockEstimate ClockSync::Estimate(int64_t client_now_ns) const {
  ClockEstimate e;
  if (samples_.empty()) return e;
  // Minimum delay wins; among equal delays the newest (least drift).
  const ClockSample* best = nullptr;
  int64_t best_delay = std::numeric_limits<int64_t>::max();
  for (const ClockSample& s : samples_) {
    const int64_t d = Delay(s);
    if (d <= best_delay) {
      best_delay = d;
      best = &s;
    }
  }
  // In double: client_now_ns may be anything (no int64 difference taken).
  const double age_ns = std::max(
      0.0, static_cast<double>(client_now_ns) - static_cast<double>(best->client_receive_ns));
  e.offset_ns = Offset(*best);
  e.rtt_ns = best_delay;
  // best_delay / 2 is below 2^62; the drift term is clamped below 2^62 too,
  // so the sum fits and the conversion from double is defined.
  const double drift_ns = std::min(std::ceil(age_ns * options_.max_drift_ppm * 1e-6), 0x1p62);
  e.uncertainty_ns = best_delay / 2 + static_cast<int64_t>(drift_ns);
  e.samples = static_cast<int>(samples_.size());
  return e;
}

}  // namespace cvbar
