// Frame timing, latency statistics and the vblank clock (frame_timing.h).
#include "client/render/frame_timing.h"

#include <algorithm>
#include <cstdio>

namespace cvbar {
namespace {

double Percentile(std::vector<int64_t> v, double q) {
  if (v.empty()) return 0;
  const size_t k = std::min(v.size() - 1, size_t(q * double(v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + long(k), v.end());
  return double(v[k]);
}

}  // namespace

void LatencyStats::Add(const FrameTimes& t) {
  if (frames_.size() >= max_frames_) frames_.erase(frames_.begin());
  frames_.push_back(t);
}

bool LatencyStats::has_capture() const {
  return !frames_.empty() && std::all_of(frames_.begin(), frames_.end(),
                                         [](const FrameTimes& t) { return t.capture_ns > 0; });
}

double LatencyStats::PercentileMs(int64_t (FrameTimes::*stage)() const, double q) const {
  std::vector<int64_t> v;
  v.reserve(frames_.size());
  for (const FrameTimes& t : frames_) v.push_back((t.*stage)());
  return 1e-6 * Percentile(std::move(v), q);
}

std::string LatencyStats::Format(const std::string& clock) const {
  char line[512];
  const char* what = has_capture() ? "motion-to-photon" : "sample-to-photon";
  const char* from = has_capture() ? "capture -> shown" : "no capture time: sample -> shown";
  std::snprintf(line, sizeof line,
                "render: %s p50 %.1f ms, p99 %.1f ms over %zu frames (%s, %s); p50 pose age "
                "%.1f, submit %.1f, render %.1f, warp %.1f, present %.1f ms",
                what, PercentileMs(&FrameTimes::total, 0.5), PercentileMs(&FrameTimes::total, 0.99),
                frames_.size(), from, clock.c_str(), PercentileMs(&FrameTimes::pose_age, 0.5),
                PercentileMs(&FrameTimes::submit, 0.5), PercentileMs(&FrameTimes::render, 0.5),
                PercentileMs(&FrameTimes::warp, 0.5), PercentileMs(&FrameTimes::present, 0.5));
  std::string text = line;
  if (has_capture()) {
    std::snprintf(line, sizeof line, "; sample -> shown p50 %.1f ms, p99 %.1f ms",
                  PercentileMs(&FrameTimes::sample_to_shown, 0.5),
                  PercentileMs(&FrameTimes::sample_to_shown, 0.99));
    text += line;
  }
  return text + "\n";
}

std::string LatencyStats::OverlayLine() const {
  LatencyStats recent(120);
  const size_t from = frames_.size() > 120 ? frames_.size() - 120 : 0;
  for (size_t i = from; i < frames_.size(); ++i) recent.Add(frames_[i]);
  char line[48];
  std::snprintf(line, sizeof line, "M2P %.0f/%.0f MS", recent.PercentileMs(&FrameTimes::total, 0.5),
                recent.PercentileMs(&FrameTimes::total, 0.99));
  return line;
}

void VblankClock::Observe(int64_t shown_ns, uint64_t msc) {
  if (last_shown_ns_ > 0 && shown_ns > last_shown_ns_) {
    const int64_t dt = shown_ns - last_shown_ns_;
    double period = 0;
    if (msc > last_msc_ && last_msc_ > 0)
      period = double(dt) / double(msc - last_msc_);
    else if (msc == 0)
      period = double(dt);
    if (period > 0) {
      if (periods_.size() >= 32) periods_.erase(periods_.begin());
      periods_.push_back(period);
    }
  }
  last_shown_ns_ = shown_ns;
  last_msc_ = msc;
}

int64_t VblankClock::period_ns() const {
  if (known_period_ns_ > 0) return known_period_ns_;
  if (periods_.empty()) return 0;
  if (last_msc_ > 0) {  // exact per-vblank estimates: their median
    std::vector<double> v = periods_;
    std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
    return int64_t(v[v.size() / 2]);
  }
  return int64_t(*std::min_element(periods_.begin(), periods_.end()));
}

int64_t VblankClock::NextAtOrAfter(int64_t t_ns) const {
  const int64_t period = period_ns();
  if (period <= 0 || last_shown_ns_ == 0) return t_ns;
  if (t_ns <= last_shown_ns_) return last_shown_ns_;
  const int64_t k = (t_ns - last_shown_ns_ + period - 1) / period;
  return last_shown_ns_ + k * period;
}

}  // namespace cvbar
