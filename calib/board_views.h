// Board views from where users have them: image files, a video, a live V4L2
// camera, or a `cvbar-trackd --record` recording (recording.h).
//
// Each input gives BoardObservations named after their origin, so a rejected
// view can be found again:
//   images     the file name                      "views/0003.png"
//   video      "<file>#frame <k>" (k from 0)      "board.avi#frame 120"
//   V4L2       "<device>#view <k>" (k from 0)     "/dev/video0#view 3"
//   recording  "<file>#set <k>/<camera>"          "run.cvbrec#set 57/left"
// Views without a board are left out of video, V4L2 and recording inputs
// (they are mostly empty frames), but kept, without corners, for images (the
// calibration names them). Near-duplicates add nothing but weight: a video
// frame or a recording set whose corners moved less than min_motion_px RMS
// (over the corners both views share) from the last kept one is skipped.
//
//   cv::Size size;
//   auto views = DetectBoardVideo("board.avi", {.every = 5}, board, &size);
#pragma once

#include <functional>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/board_detector.h"
#include "server/base/status.h"

namespace cvbar {

// The files matching a glob(3) pattern, sorted; errors name the option:
// "--images 'v/*.png': no file matches".
Result<std::vector<std::string>> GlobImages(const std::string& flag, const std::string& pattern);
// Loads every file (grey) and detects the board; a view without a board has
// no corners. Fails naming the file when one cannot be read or its size
// differs from the first's (*size: the first image's size).
Result<std::vector<BoardObservation>> DetectBoardImages(const std::vector<std::string>& files,
                                                        const BoardSpec& board, cv::Size* size);

// RMS distance (px) between the corners two views share; *common: how many.
// Infinity when they share fewer than 4 (a different part of the board).
double CornerMotionRms(const BoardObservation& a, const BoardObservation& b, int* common = nullptr);

struct VideoViewOptions {
  int every = 1;               // look at every Nth frame, >= 1
  double min_motion_px = 3.0;  // near-duplicate below this RMS motion from the last kept view
  int max_frames = 1000000;    // refuse longer videos (frames read)
};
// Every `every`-th frame of a video file (cv::VideoCapture), boards only,
// near-duplicates skipped. NOT_FOUND "--video x.avi: cannot open"; frames of
// another size: INVALID_ARGUMENT naming the frame.
Result<std::vector<BoardObservation>> DetectBoardVideo(const std::string& path,
                                                       const VideoViewOptions& options,
                                                       const BoardSpec& board, cv::Size* size);

// Which frames of a live camera to keep, as a person waves the board: a
// frame is a candidate when the board is found and has been still (corners
// moved < still_px RMS frame to frame) for still_frames frames (no motion
// blur, no rolling-shutter skew); it is kept when it differs from every
// kept view by >= min_motion_px RMS (a new pose).
struct LiveViewOptions {
  int views = 20;             // stop after this many, [1, 1000]
  int still_frames = 3;       // consecutive still frames before a view is kept
  double still_px = 1.0;      // frame-to-frame RMS motion that counts as still
  double min_motion_px = 20;  // from every kept view
  double timeout_s = 5.0;     // V4L2: no frame this long: UNAVAILABLE
};
class LiveViewSelector {
 public:
  explicit LiveViewSelector(const LiveViewOptions& options) : options_(options) {}
  // One frame's detection (corners empty: no board). True when it was kept;
  // the kept view is renamed "<prefix>#view <k>".
  bool Offer(const BoardObservation& detection, const std::string& prefix);
  bool done() const { return static_cast<int>(kept_.size()) >= options_.views; }
  const std::vector<BoardObservation>& kept() const { return kept_; }
  // Consecutive still frames so far (0 after a move or a frame without a
  // board); a view is kept once it reaches options.still_frames.
  int still_frames() const { return still_; }

 private:
  LiveViewOptions options_;
  BoardObservation last_;
  int still_ = 0;
  std::vector<BoardObservation> kept_;
};
// A live V4L2 camera (640x480 YUYV, the V4l2Camera of server/sources) until
// options.views views are kept; progress(line) for every kept view. Errors
// name the device.
Result<std::vector<BoardObservation>> DetectBoardDevice(
    const std::string& device, const LiveViewOptions& options, const BoardSpec& board,
    cv::Size* size, const std::function<void(const std::string&)>& progress);

// N cameras' views of the board from a recording's synchronised sets.
struct BoardViewSets {
  std::vector<std::string> cameras;  // as asked (or all, in the recording's order)
  std::vector<cv::Size> sizes;       // per camera, its frames' size
  // sets[k][c]: camera c's view in kept set k (corners empty: no board
  // there). A set is kept when some camera sees the board and it is not a
  // near-duplicate of the last kept set (every camera within min_motion_px).
  std::vector<std::vector<BoardObservation>> sets;
};
// cameras empty: all. NOT_FOUND "run.cvbrec: no camera 'x' (cameras: left,
// right)"; DATA_LOSS of the reader (naming the set) for a damaged file.
Result<BoardViewSets> LoadRecordingViewSets(const std::string& path,
                                            const std::vector<std::string>& cameras,
                                            const BoardSpec& board, double min_motion_px = 3.0);
// The camera names in a recording's header (errors of RecordingReader::Open).
Result<std::vector<std::string>> RecordingCameraNames(const std::string& path);
// One camera of a recording: its views with a board (cameras empty: the
// recording must have exactly one).
Result<std::vector<BoardObservation>> DetectBoardRecording(const std::string& path,
                                                           const std::string& camera,
                                                           const BoardSpec& board, cv::Size* size);

// "A,B" -> {"A", "B"}; empty items are an error naming the flag ("--flag
// 'A,,B': an empty name"), or only the text when flag is empty (for the
// command-line layer, which names the flag itself).
Result<std::vector<std::string>> SplitNames(const std::string& flag, const std::string& text);

}  // namespace cvbar
