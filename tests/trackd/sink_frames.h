// What the daemon hands its sinks (server/trackd/sink.h), made up for the
// sink tests (header-only): frame sets of two small cameras whose pixels
// encode the set's number, pose frames with a tracked 6-dof head and a
// stale 3-dof wand, and a TrackerOutput over them.
//
//   SinkFrames f(7);                      // frame set 7, published at 7 frame periods
//   ASSERT_TRUE(sink.Push(f.output()).ok());
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "server/trackd/sink.h"
#include "server/vision/camera.h"

namespace cvbar::testing_util {

inline constexpr int kSinkCameraWidth = 64;
inline constexpr int kSinkCameraHeight = 48;
inline constexpr int64_t kSinkFramePeriodNs = 16'666'667;  // 60 Hz
inline constexpr int64_t kSinkLatencyNs = 5'000'000;       // capture -> publish

// Two cameras, "left" and "right", of the frames' size.
inline Rig SinkRig() {
  Rig rig;
  for (const char* name : {"left", "right"}) {
    CameraModel c;
    c.name = name;
    c.width = kSinkCameraWidth;
    c.height = kSinkCameraHeight;
    c.K << 60, 0, 32, 0, 60, 24, 0, 0, 1;
    rig.cameras.push_back(c);
  }
  return rig;
}

// Frame set `seq` at seq frame periods: camera i's pixels are (seq + 3i) % 256
// with a gradient, so sets and cameras differ.
inline FrameSet SinkFrameSet(uint64_t seq, int width = kSinkCameraWidth,
                             int height = kSinkCameraHeight) {
  FrameSet set;
  set.seq = seq;
  set.t_capture_ns = static_cast<int64_t>(seq + 1) * kSinkFramePeriodNs;
  for (int i = 0; i < 2; ++i) {
    CameraFrame f;
    f.image = cv::Mat(height, width, CV_8UC3);
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x)
        f.image.at<cv::Vec3b>(y, x) = cv::Vec3b(static_cast<uchar>((seq + 3 * i) % 256),
                                                static_cast<uchar>(x), static_cast<uchar>(y));
    f.t_capture_ns = set.t_capture_ns;
    f.seq = seq;
    set.frames.push_back(f);
  }
  return set;
}

// The poses of frame set `seq`: the head moves 1 mm per set along x.
inline PoseFrame SinkPoses(uint64_t seq) {
  PoseFrame p;
  p.seq = seq;
  p.t_capture_ns = static_cast<int64_t>(seq + 1) * kSinkFramePeriodNs;
  p.t_receive_ns = p.t_capture_ns + 1'000'000;
  p.t_publish_ns = p.t_capture_ns + kSinkLatencyNs;
  ObjectPose head;
  head.name = "head";
  head.dof = 6;
  head.tracked = true;
  head.world_from_object =
      Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitY())),
              Eigen::Vector3d(0.001 * static_cast<double>(seq), 0.0, 0.6));
  head.raw_world_from_object = head.world_from_object;
  head.velocity_in_world = {0.06, 0, 0};
  ObjectPose wand;
  wand.name = "wand";
  wand.dof = 3;
  wand.tracked = false;
  wand.stale_age_s = 0.25;
  wand.world_from_object = Rigid3d::Translation({0.1, -0.05, 0.4});
  wand.raw_world_from_object = wand.world_from_object;
  p.objects = {head, wand};
  return p;
}

// One frame set's TrackerOutput; stats name the set in total_ms.
struct SinkFrames {
  explicit SinkFrames(uint64_t seq) : frames(SinkFrameSet(seq)), poses(SinkPoses(seq)) {
    stats.frames = seq + 1;
    stats.motion_ms = 0.1;
    stats.colour_ms = 0.2;
    stats.blob_ms = 0.3;
    stats.total_ms = 1.0 + static_cast<double>(seq);
    stats.blobs = 6;
    stats.points = 4;
    stats.reprojection_rms_px = 0.25;
    stats.camera_missing_frames = {0, 2};
    stats.camera_bad_size_frames = {1, 0};
  }
  TrackerOutput output() const { return {frames, poses, stats}; }

  FrameSet frames;
  PoseFrame poses;
  TrackerStats stats;
};

}  // namespace cvbar::testing_util
