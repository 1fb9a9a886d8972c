// SyntheticSource: the synthetic rig as a FrameSource, with ground truth.
//
// Two clocks:
//   virtual (realtime = false): set k is rendered at scene time
//     t = start_time_s + k / fps and stamped t_capture_ns = round(t * 1e9);
//     Next() returns as fast as the renderer runs. Deterministic: the same
//     options give the same bytes and stamps on every run.
//   real time (realtime = true): set k is exposed at origin + k / fps on
//     CLOCK_MONOTONIC (origin = Start()); Next() sleeps until then, renders the
//     scene at scene time start_time_s + (t_capture - origin) and stamps the
//     real mid-exposure time. A consumer slower than fps makes the source
//     skip sets (counted as dropped, seq jumps), like a camera's ring buffer.
// Both: FrameSet.seq = k = each CameraFrame's seq; the noise of set k is
// seeded by k.
//
//   SyntheticSource source(SyntheticRig(SyntheticRigOptions{}, BarScene(true)), {});
//   source.Start();
//   FrameSet set = source.Next().value();
//   GroundTruth truth = source.TruthFor(set);   // marker centres at that instant
#pragma once

#include <mutex>

#include "server/sim/synthetic_rig.h"
#include "server/sources/frame_source.h"
#include "server/sources/source_util.h"

namespace cvbar {

class SyntheticSource : public FrameSource {
 public:
  struct Options {
    double fps = 60.0;
    bool realtime = false;
    int64_t frame_count = -1;  // -1: endless
    double start_time_s = 0.0;
    // The ranges of source.fps, source.synthetic.frame_count and
    // .start_time_s (frame_source.h): "source.fps: must be in [0, 10000] Hz,
    // not 20000"; "source.fps: must be > 0".
    Status Check() const;
  };

  SyntheticSource(SyntheticRig rig, Options options);  // aborts on bad options
  // From the config's synthetic section (scenario by name, cameras, seed, noise).
  static Result<std::unique_ptr<SyntheticSource>> FromConfig(const SourceConfig& config);

  std::string Describe() const override;
  int camera_count() const override { return rig_.camera_count(); }
  Status Start() override;
  Result<FrameSet> Next() override;
  std::vector<CameraStatus> camera_status() const override { return board_.Snapshot(); }
  void Stop() override { stop_.Stop(); }
  std::optional<Rig> BuiltinRig() const override { return rig_.rig(); }

  const SyntheticRig& synthetic_rig() const { return rig_; }
  // Scene time of a set this source delivered (exactly the time rendered).
  double SceneTime(const FrameSet& set) const;
  GroundTruth TruthFor(const FrameSet& set) const { return rig_.Truth(SceneTime(set)); }

 private:
  SyntheticRig rig_;
  Options options_;
  StatusBoard board_;
  StopSignal stop_;
  bool started_ = false;
  int64_t origin_ns_ = 0;  // real-time mode: CLOCK_MONOTONIC of set 0
  int64_t next_k_ = 0;
  int64_t delivered_ = 0;
};

}  // namespace cvbar
