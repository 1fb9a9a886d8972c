// Time in cvbar: int64 nanoseconds on the host's CLOCK_MONOTONIC, the clock
// V4L2 drivers stamp buffers with. Capture times are mid-exposure where the
// source knows the exposure. Cross-host clock sync is a later addition to the
// pose service; until then times are comparable only on the daemon's host.
#pragma once

#include <cstdint>
#include <ctime>

namespace cvbar {

inline int64_t MonotonicNowNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

inline double NsToSeconds(int64_t ns) { return static_cast<double>(ns) * 1e-9; }
inline int64_t SecondsToNs(double s) { return static_cast<int64_t>(s * 1e9); }

}  // namespace cvbar
