// HealthSink: the daemon's running figures (frame count, rate over 1 s
// windows, capture -> publish latency, the pipeline's per-stage cost) and
// the health line logged every interval_s:
//   trackd: 60.0 frame sets/s, pipeline 0.512 ms (motion 0.101 colour 0.132
//   blobs 0.090), latency 5.21 ms, reprojection 0.081 px, 2 clients
// A TrackerSink. The figures are kept typed (DaemonStats) and read under one
// short lock from any thread; the network layer flattens them for the wire.
#pragma once

#include <cstdint>
#include <functional>
#include <mutex>

#include "server/base/service_types.h"
#include "server/trackd/sink.h"

namespace cvbar {

class HealthSink final : public TrackerSink {
 public:
  struct Options {
    double interval_s = 5.0;  // between health lines; 0: none
    // Capture times are on this host's CLOCK_MONOTONIC (live or paced
    // sources), so capture -> publish is a latency; offline it is not.
    bool capture_clock_is_local = true;
  };
  // `all_stats` gives the complete figures for the health line (the daemon's
  // GetStats, which also asks the source and the server).
  HealthSink(Options options, std::function<DaemonStats()> all_stats);

  Status Push(const TrackerOutput& output) override;
  // Fills frames, rate, latency, reprojection, blob/point counts, the
  // pipeline's cost and each camera's missing / bad-size counts.
  void Fill(DaemonStats* stats) const;
  uint64_t frames() const;

 private:
  Options options_;
  std::function<DaemonStats()> all_stats_;
  int64_t next_log_ns_ = 0;
  mutable std::mutex mu_;
  TrackerStats tracker_;
  uint64_t frames_ = 0;
  double rate_hz_ = 0.0;
  double latency_ms_ = 0.0;  // smoothed
  int64_t window_start_ns_ = 0;
  uint64_t window_frames_ = 0;
};

}  // namespace cvbar
