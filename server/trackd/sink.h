// Sinks: the consumers the daemon fans each frame set out to.
//
// The daemon is a pipeline, source -> tracker -> sinks (Monado's frame sinks
// are the model). A consumer is one class in one file behind one of two small
// interfaces:
//   FrameSetSink   sees the raw synchronised camera images (the recorder, the
//                  teach desk that keeps the latest images to fit colours on)
//   TrackerSink    sees what the tracker made of them: poses and the
//                  pipeline's figures (the pose store answering queries, the
//                  world model, the network publisher, the pose dump, the
//                  health log)
// Adding a consumer (a UDP stream, a console, a predictor) is a new file and
// one line where the daemon lists its sinks.
//
// Threading: Push() is called on the tracking thread, in the order the sinks
// were listed, and must not block for long (hand slow work to a thread of
// your own). A non-OK status from Push() ends the run with that error (a
// recorder whose disk is full); a sink that can tolerate a failure logs it
// and returns OK.
//
// Teardown is two-phase: Stop() ends the sink's threads, flushes and closes
// its files and drops references to other parts of the daemon (returning the
// first error, e.g. a failed final write); after every sink has stopped the
// daemon destroys them. Stop() is called once, from the tracking thread,
// after the last Push().
#pragma once

#include "server/base/pose.h"
#include "server/base/status.h"
#include "server/vision/frame.h"
#include "server/vision/tracker.h"

namespace cvbar {

// One frame set's result, as the tracker left it. References are valid only
// during Push(); copy what you keep (cv::Mat copies share pixels).
struct TrackerOutput {
  const FrameSet& frames;
  const PoseFrame& poses;     // t_publish_ns is set: the time it is handed out
  const TrackerStats& stats;  // per-stage cost of this frame set
  // The tracker that made them (its blobs, masks and triangulated markers,
  // for the console); null for source.kind poses.
  const Tracker* tracker = nullptr;
};

class FrameSetSink {
 public:
  virtual ~FrameSetSink() = default;
  virtual Status Push(const FrameSet& frames) = 0;
  virtual Status Stop() { return OkStatus(); }
};

class TrackerSink {
 public:
  virtual ~TrackerSink() = default;
  virtual Status Push(const TrackerOutput& output) = 0;
  virtual Status Stop() { return OkStatus(); }
};

}  // namespace cvbar
