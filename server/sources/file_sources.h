// Offline sources: image sequences and video files, one per camera.
//
// Image sequences: each camera has a printf-style pattern with exactly one
// integer conversion ("data/left_%04d.png"); set k reads index
// start_index + k of every camera. The sequence ends (OUT_OF_RANGE) at the
// first index for which no camera has a file. An index where some cameras
// have their file and others do not, or a file that does not decode, is
// DATA_LOSS naming the file:
//   "frames/left_0007.png: missing while frames/right_0007.png exists"
//   "frames/left_0007.png: cannot decode image"
// These sources are not live(): the daemon ends the run on that DATA_LOSS
// (a gap in a recorded sequence would silently skew every later pose), and
// Next() repeats it. Images are read with cv::imread as 8-bit BGR (grey files
// are expanded). Each frame's origin is its file's path.
//
// Video files: cv::VideoCapture per camera, frame k of each. The source ends
// (OUT_OF_RANGE) when every file has ended at the same frame; a file that
// ends while another still has frames, or that throws while decoding, is
// DATA_LOSS naming it ("short.avi: ended after 3 frames while cam0.avi has
// frame 3"). A frame's origin is "<path> frame <k>".
//
// Timestamps: frame k is stamped round(k * 1e9 / fps) unless a timestamps
// file is given. Its format (text, '#' starts a comment line):
//   <index> <t_ns>                  one time for every camera, or
//   <index> <t_ns cam0> <t_ns cam1> ...
// where <index> is the image index (images) or the frame number from 0
// (video). A set whose index the file lacks fails with DATA_LOSS naming the
// timestamps file and the index ("ts.txt: no entry for index 7 (frames/
// left_0007.png)").
//
// realtime = true paces delivery: set k is returned no earlier than
// Start() + (t_k - t_0) on CLOCK_MONOTONIC.
#pragma once

#include <map>
#include <opencv2/videoio.hpp>

#include "server/sources/frame_source.h"
#include "server/sources/source_util.h"

namespace cvbar {

// OK when `pattern` has exactly one integer conversion (%d, %i or %u with
// optional flags/width such as %04d) and otherwise only literal text or "%%".
Status CheckFramePattern(const std::string& pattern);
// The path for index (pattern must pass CheckFramePattern).
std::string FormatFramePath(const std::string& pattern, int index);

// Per-frame capture times read from a timestamps file.
class TimestampTable {
 public:
  // Fails naming the file and line: "ts.txt:5: expected <index> <t_ns> ...".
  // camera_count: lines must give 1 or camera_count times.
  static Result<TimestampTable> Load(const std::string& path, int camera_count);
  // Times of index (one per camera); nullptr when the file lacks it.
  const std::vector<int64_t>* Find(int64_t index) const;
  size_t size() const { return times_.size(); }

 private:
  std::map<int64_t, std::vector<int64_t>> times_;
};

class ImageSequenceSource : public FrameSource {
 public:
  struct Options {
    std::vector<std::string> patterns;  // one per camera
    std::vector<std::string> names;     // optional labels
    int start_index = 0;
    double fps = 60.0;
    bool realtime = false;
    std::string timestamps_path;
    Status Check() const;  // "source.cameras[1].pattern: missing"
  };
  explicit ImageSequenceSource(Options options);  // aborts on bad options

  std::string Describe() const override;
  int camera_count() const override { return static_cast<int>(options_.patterns.size()); }
  Status Start() override;  // loads the timestamps file
  Result<FrameSet> Next() override;
  std::vector<CameraStatus> camera_status() const override { return board_.Snapshot(); }
  void Stop() override { stop_.Stop(); }

 private:
  Options options_;
  StatusBoard board_;
  StopSignal stop_;
  TimestampTable timestamps_;
  bool has_timestamps_ = false;
  bool started_ = false;
  int64_t k_ = 0;
  int64_t start_ns_ = 0, first_t_ns_ = 0;
};

class VideoFileSource : public FrameSource {
 public:
  struct Options {
    std::vector<std::string> paths;  // one per camera
    std::vector<std::string> names;
    double fps = 0.0;  // <= 0: the first file's frame rate (30 if it has none)
    bool realtime = false;
    std::string timestamps_path;
    Status Check() const;  // "source.cameras[0].path: missing"
  };
  explicit VideoFileSource(Options options);  // aborts on bad options
  ~VideoFileSource() override;

  std::string Describe() const override;
  int camera_count() const override { return static_cast<int>(options_.paths.size()); }
  Status Start() override;  // opens every file; NOT_FOUND naming the one that fails
  Result<FrameSet> Next() override;
  std::vector<CameraStatus> camera_status() const override { return board_.Snapshot(); }
  void Stop() override;

 private:
  Options options_;
  StatusBoard board_;
  StopSignal stop_;
  std::mutex mu_;  // guards captures_ against a concurrent Stop()
  std::vector<cv::VideoCapture> captures_;
  Status sticky_;  // the DATA_LOSS that ended the files, repeated by Next()
  TimestampTable timestamps_;
  bool has_timestamps_ = false;
  bool started_ = false;
  double fps_ = 30.0;
  int64_t k_ = 0;
  int64_t start_ns_ = 0, first_t_ns_ = 0;
};

}  // namespace cvbar
