#include "client/pose/clock_sync.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace cvbar {

ClockSync::ClockSync(Options options) : options_(options) {
  if (options_.window < 1) options_.window = 1;
  if (!(options_.max_drift_ppm >= 0)) options_.max_drift_ppm = 0;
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
  const double age_ns = std::max(0.0, static_cast<double>(client_now_ns - best->client_receive_ns));
  e.offset_ns = Offset(*best);
  e.rtt_ns = best_delay;
  e.uncertainty_ns =
      best_delay / 2 + static_cast<int64_t>(std::ceil(age_ns * options_.max_drift_ppm * 1e-6));
  e.samples = static_cast<int>(samples_.size());
  return e;
}

}  // namespace cvbar
