// Frame sources: where the tracker's synchronised camera images come from.
//
// A FrameSource delivers FrameSets (server/vision/frame.h): one CameraFrame
// per rig camera, stamped with its mid-exposure time (int64 ns; CLOCK_MONOTONIC
// for live sources, the recorded or virtual clock for offline ones). The
// kinds:
//   synthetic  SyntheticSource: the synthetic rig (server/sim/synthetic_rig.h)
//              rendered on a virtual clock or in real time, with ground truth
//              (dynamic_cast<SyntheticSource*> for TruthFor(set))
//   images     ImageSequenceSource: printf-style file patterns per camera
//   video      VideoFileSource: one video file per camera (cv::VideoCapture)
//   v4l2       V4l2Source: live cameras through libv4l2
//   recording  RecordingSource: deterministic replay of a cvbar recording
//              (server/sources/recording.h, which also has the writer)
//   poses      PoseGeneratorSource (pose_generator.h): no cameras, N objects
//              on known paths, for loading the pose service alone
//
// Contract of every source:
//   - Start() once, then Next() repeatedly from one consumer thread; Next()
//     blocks until the next set. It returns OUT_OF_RANGE at the end of a
//     finite source, CANCELLED after Stop(), UNAVAILABLE when a live source
//     has had no camera delivering for a while (transient: call Next() again),
//     DATA_LOSS for a corrupt file or a missing frame (naming file and
//     frame). A source that is not live() is damaged for good after a
//     DATA_LOSS: its consumer ends the run with that error (the daemon exits
//     non-zero naming the frame); a live one may recover and is retried.
//   - A camera that delivered nothing for a set has an empty CameraFrame in
//     it, so the other cameras keep running; it is counted in camera_status().
//   - camera_status() and Stop() may be called from any thread.
//   - Two-phase teardown: Stop() ends the source's threads, unblocks Next()
//     and drops device references; the destructor frees (and calls Stop() if
//     needed). Images handed out are never written to again by the source
//     (cv::Mat shares them; consumers may keep them).
//
//   SourceConfig config;            // kind "synthetic", scenario "default"
//   config.realtime = true;         // paced at config.fps against CLOCK_MONOTONIC
//   CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<FrameSource> source, MakeFrameSource(config));
//   CVBAR_RETURN_IF_ERROR(source->Start());
//   while (true) {
//     Result<FrameSet> set = source->Next();
//     if (!set.ok()) break;          // OUT_OF_RANGE: end; others: report
//     tracker.Process(*set);
//   }
//   source->Stop();
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "server/base/option_table.h"
#include "server/base/status.h"
#include "server/vision/camera.h"
#include "server/vision/frame.h"

namespace cvbar {

struct CameraStatus {
  std::string name;
  uint64_t frames_delivered = 0;  // frames handed out in sets
  uint64_t frames_dropped = 0;    // lost: missing/corrupt files, driver gaps, unmatched, late
  double fps = 0.0;               // measured delivery rate (wall clock, smoothed)
  bool connected = false;         // delivering (live) / open (files)
  std::string last_error;         // the latest problem, empty when none
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // One line: "synthetic(default, 2 x 640x480 @ 60 Hz, virtual clock)".
  virtual std::string Describe() const = 0;
  virtual int camera_count() const = 0;
  // Opens files/devices and starts threads. Fails naming the file/device.
  virtual Status Start() = 0;
  // The next synchronised set; see the contract above.
  virtual Result<FrameSet> Next() = 0;
  virtual std::vector<CameraStatus> camera_status() const = 0;
  // Ends threads, unblocks Next(), releases devices. Idempotent.
  virtual void Stop() = 0;
  // The exact calibration, for sources that have one (synthetic); others
  // need a rig file.
  virtual std::optional<Rig> BuiltinRig() const { return std::nullopt; }
  // True for cameras (V4L2), whose errors are transient; false for files,
  // recordings and the synthetic rig, whose errors are permanent.
  virtual bool live() const { return false; }
};

// ---------------------------------------------------------------------------
// Configuration: a plain struct the daemon fills from its YAML "source:" map
// (field names below are the YAML keys).
//
// Every numeric field has a physical range, declared once in the option
// tables of frame_source.cc (server/base/option_table.h) with its reason:
// SourceConfig::Check() checks each of them before anything is built or
// allocated from them, and the config reader reads the keys from the same
// tables. What MakeFrameSource builds from a config that passed Check()
// cannot abort. server/trackd/README.md (The config file) lists the ranges.

struct SourceCameraConfig {
  // Label in status and recordings; default "cam<i>" (v4l2: the device).
  // Synthetic sources use the rig's names ("left", "right") and only count
  // this list (empty: synthetic.cameras).
  std::string name;
  std::string pattern;  // images: printf pattern with one integer, "left_%04d.png"
  std::string path;     // video: the file
  std::string device;   // v4l2: "/dev/video0"
  // v4l2: controls set when the camera opens, by cvbar's names
  // (kV4l2ControlNames in v4l2_controls.h): {exposure_absolute: 156, gain: 10}.
  // Check() refuses an unknown name or a value outside 32 bits; the device's
  // own range is checked when it opens.
  std::map<std::string, int64_t> controls = {};
};

struct SyntheticSourceConfig {
  std::string scenario = "default";  // SceneNames() in server/sim/scenarios.h
  int cameras = 2;                   // used when source.cameras is empty
  uint64_t seed = 1;                 // sensor noise
  int64_t frame_count = -1;          // -1: endless; else OUT_OF_RANGE after this many sets
  double start_time_s = 0.0;         // scene time of the first set
  double noise_sigma = 2.0;          // grey levels
};

struct V4l2SourceConfig {
  int width = 640;
  int height = 480;
  std::string pixel_format = "YUYV";  // "YUYV" or "MJPEG"
  int buffers = 4;                    // mmap buffers per camera
  double pair_tolerance_ms = 0.0;     // max timestamp spread in a set; 0: half a frame period
  double max_wait_ms = 0.0;           // a late camera is left out after this; 0: 3 frame periods
  double frame_timeout_s = 1.0;       // no frame this long: the camera is reopened
  double reconnect_interval_s = 1.0;  // between reopen attempts
};

struct RecordingSourceConfig {
  std::string path;  // a .cvbrec file (recording.h)
};

struct SourceConfig {
  std::string kind = "synthetic";  // synthetic | images | video | v4l2 | recording | poses
  std::vector<SourceCameraConfig> cameras;
  double fps = 60.0;      // synthetic/images/poses: the clock; v4l2: asked; video: 0 = the file's
  bool realtime = false;  // pace delivery at the (recorded) rate against CLOCK_MONOTONIC
  int start_index = 0;    // images: first file index
  std::string timestamps_path;  // images/video: optional per-frame times (file_sources.h)
  SyntheticSourceConfig synthetic;
  V4l2SourceConfig v4l2;
  RecordingSourceConfig recording;
  int objects = 8;  // poses: how many objects

  // Names the first bad field: first the ranges of every section (also of
  // the sections the kind does not use: a bad value is a mistake wherever it
  // is), "source.v4l2.width: must be in [16, 4096] pixels, not 100000"; then
  // the kind's own rules, "source.cameras[1].pattern: missing".
  Status Check() const;
};

// The largest camera list: a rig of more than 16 cameras is more than one
// room needs, and each camera is a capture thread and an image per set.
inline constexpr int kMaxSourceCameras = 16;

// The option tables (frame_source.cc): the numeric fields of source.*,
// source.synthetic and source.v4l2 (seed, kind, names and paths are read by
// hand: a seed is any 64-bit value).
template <>
const std::vector<OptionField<SourceConfig>>& OptionFieldsOf();
template <>
const std::vector<OptionField<SyntheticSourceConfig>>& OptionFieldsOf();
template <>
const std::vector<OptionField<V4l2SourceConfig>>& OptionFieldsOf();

// Builds (does not start) the source the config describes; fails with the
// Check() message or when the scenario/rig cannot be built.
Result<std::unique_ptr<FrameSource>> MakeFrameSource(const SourceConfig& config);

}  // namespace cvbar
