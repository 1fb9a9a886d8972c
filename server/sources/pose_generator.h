// The load source (`source.kind: poses`): N objects moving on known paths,
// without cameras, images or the vision pipeline, so the pose service
// (store, stream, dump) can be loaded and measured alone.
//
// Paths are a pure function of (object i, time t), so a test or a benchmark
// checks every received pose against the truth. With t in seconds
// (t_ns * 1e-9, on whatever clock the frame carries) and the phase
// p = 2*pi*i/N of object i of N:
//   position  x = 0.20 sin(2 pi 0.25 t + p)           metres, world (canvas)
//             y = 0.15 sin(2 pi 0.40 t + 2 p)         frame: in front of the
//             z = 0.60 + 0.10 sin(2 pi 0.15 t + p)    canvas, z towards the viewer
//   rotation  dof-6 objects turn about world y by
//             a = 0.5 sin(2 pi 0.20 t + p) rad; dof-3 objects keep identity
// velocity and angular velocity are the exact derivatives. Object 0 is
// "head" (kind head, dof 6) and object 1 "wand" (point, dof 3), like the
// default config, so its world and the example clients work unchanged; the
// others are "object<i>", even i rigid (dof 6), odd i point (dof 3).
//
// PoseGeneratorSource is a FrameSource with no cameras: each FrameSet is
// empty but stamped; Poses(set) turns it into the PoseFrame the daemon's
// sinks consume. Realtime pacing uses absolute deadlines t0 + k / fps on
// CLOCK_MONOTONIC (clock_nanosleep TIMER_ABSTIME), so the rate does not drift;
// a consumer that falls more than one period behind skips the missed
// deadlines (counted in missed_deadlines()) instead of bursting. Not realtime
// (offline): a virtual clock from 0, as fast as the consumer runs.
//
//   PoseGeneratorSource src({.objects = 8, .fps = 1000, .realtime = true});
//   src.Start();
//   FrameSet set = src.Next().value();   // sleeps until the next deadline
//   PoseFrame poses = src.Poses(set);    // == PoseGenerator(8).Frame(...)
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "server/base/pose.h"
#include "server/base/service_types.h"
#include "server/sources/frame_source.h"

namespace cvbar {

// The paths alone: pure, thread-safe.
class PoseGenerator {
 public:
  explicit PoseGenerator(int objects) : objects_(objects) {}
  int objects() const { return objects_; }
  // Name, kind and dof of object i (see the header comment).
  ObjectInfo Info(int i) const;
  // The exact pose of object i at t_ns, tracked, raw == filtered.
  ObjectPose Pose(int i, int64_t t_ns) const;
  // Every object at t_ns; t_publish_ns is left 0 for the caller to stamp.
  PoseFrame Frame(uint64_t seq, int64_t t_ns) const;

 private:
  int objects_;
};

class PoseGeneratorSource final : public FrameSource {
 public:
  struct Options {
    int objects = 8;          // source.objects, [1, 1000]
    double fps = 60.0;        // source.fps, (0, 10000]
    bool realtime = true;     // false: virtual clock, no sleeping
    int64_t max_frames = -1;  // < 0: endless; else OUT_OF_RANGE after this many
  };
  explicit PoseGeneratorSource(Options options);
  ~PoseGeneratorSource() override { Stop(); }

  std::string Describe() const override;  // "poses(8 objects @ 1000 Hz, CLOCK_MONOTONIC)"
  int camera_count() const override { return 0; }
  Status Start() override;
  // An empty FrameSet at the next deadline: seq 0, 1, 2...; CANCELLED after
  // Stop() (which wakes a sleeping Next() within 50 ms).
  Result<FrameSet> Next() override;
  std::vector<CameraStatus> camera_status() const override { return {}; }
  // Also logs the missed deadlines, once, if there were any.
  void Stop() override;
  // No cameras: an empty rig, so no calibration file is needed.
  std::optional<Rig> BuiltinRig() const override { return Rig{}; }

  const PoseGenerator& generator() const { return generator_; }
  std::vector<ObjectInfo> Objects() const;
  // The poses of a set this source delivered (at its t_capture_ns).
  PoseFrame Poses(const FrameSet& set) const { return generator_.Frame(set.seq, set.t_capture_ns); }
  // Deadlines skipped because the consumer was more than a period late.
  uint64_t missed_deadlines() const { return missed_.load(); }

 private:
  Options options_;
  PoseGenerator generator_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> reported_{false};
  bool started_ = false;
  int64_t t0_ns_ = 0;
  int64_t period_ns_ = 0;
  uint64_t k_ = 0;                      // index of the next deadline
  std::atomic<uint64_t> delivered_{0};  // written by Next(), read by Stop()
  std::atomic<uint64_t> missed_{0};
};

}  // namespace cvbar
