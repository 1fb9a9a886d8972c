// CalibDesk: one camera's intrinsic calibration from the console's live
// frames, as a person waves a board in front of it (the "board" synthetic
// scenario shows one).
//
// The desk is a small state machine:
//   idle --Start--> collecting --(target views kept)--> ready
//   collecting|ready --Run--> calibrating --> done | failed
//   done --Accept--> done (written)      any --Discard--> idle
// While collecting, the console offers sampled frames of the camera
// (Offer); each is searched for the board (calib/board_detector.h) and the
// detections go through the LiveViewSelector of calib/board_views.h, which
// keeps a view when the board has been still for still_frames detections
// and differs from every kept view (a new pose), exactly as
// `cvbar-calib camera --device` does. Run calibrates the kept views with
// CalibrateCameraViews (calib/camera_calibration.h: Zhang, outlier views
// rejected) and then takes the result's projection uncertainty
// (calib/rig_uncertainty.h) from a one-camera bundle adjustment of the same
// views started at it; Accept writes the camera file cvbar-calib camera
// writes (WriteCameraCalibration: atomic, read back by its reader before the
// rename).
//
// Threading: every method may be called from any thread. The desk owns one
// worker thread that runs the detections and the calibration, so no call
// blocks for long: Offer copies the frame into a one-frame slot and returns;
// while a detection is pending or running, further frames are dropped (and
// counted), never queued, so a slow detection (tens of ms on VGA) costs
// frames, not memory or latency. Never call it from the tracking thread
// all the same (it copies the image). A detection or calibration that ends
// after Discard or a new Start is thrown away.
//
//   CalibDesk desk(CalibDeskOptions{.cameras = {"left", "right"}, .rig_path = "{camera}.yml"});
//   CVBAR_RETURN_IF_ERROR(desk.Start(/*camera=*/0, /*views=*/15, {640, 480}));
//   desk.Offer(0, frame_bgr, t_ns);            // at 10-15 Hz, from the console's worker
//   CVBAR_RETURN_IF_ERROR(desk.Run());          // once "kept" >= the calibration's min_views
//   // ... StateJson() says "done" ...
//   Result<std::string> written = desk.Accept();  // "left.yml"
#pragma once

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "calib/board_detector.h"
#include "calib/board_views.h"
#include "calib/camera_calibration.h"
#include "server/base/status.h"
#include "server/sim/board_spec.h"

namespace cvbar {

struct CalibDeskOptions {
  // The board waved: by default the 9x6 chessboard of 25 mm squares,
  // cvbar-calib's default and the one the "board" scenario shows.
  BoardSpec board;
  // Which frames become views (LiveViewOptions: still_frames, still_px,
  // min_motion_px; its `views` is Start's, its timeout_s unused).
  LiveViewOptions views;
  // The calibration: model, max_view_error_px, min_views (default 5: Run
  // needs that many kept views, Start at least that many as its target).
  // Its board and inputs are unused (the desk's board counts).
  CameraCalibrationOptions calibration;
  // The cameras by index (Start's camera): names for the views ("left#view
  // 3") and the file.
  std::vector<std::string> cameras;
  // Where Accept writes without a path of its own; "{camera}" is replaced
  // by the camera's name ("calib/{camera}.yml"). Empty: Accept needs a path.
  std::string rig_path;
  // The coverage grid over the image (kept views' corners per cell).
  int coverage_cols = 8, coverage_rows = 6;
  // The projection uncertainty is that of points this far along each
  // pixel's ray, metres (mrcal's convention, rig_uncertainty.h).
  double uncertainty_distance_m = 1.0;

  // kInvalidArgument naming the field: "calib.board: ...",
  // "calib.views.still_frames: must be >= 1", "calib.coverage_cols: must be
  // in [1, 64]", ...
  Status Check() const;
};

class CalibDesk {
 public:
  // Options must pass Check() (asserted; check user input first). Starts
  // the worker thread.
  explicit CalibDesk(CalibDeskOptions options);
  ~CalibDesk();  // Stop()
  CalibDesk(const CalibDesk&) = delete;
  CalibDesk& operator=(const CalibDesk&) = delete;

  // Begins collecting `views` views of camera `camera` whose frames are
  // image_size; whatever was collected or calibrated before is dropped.
  // kInvalidArgument "calib start: camera 4: must be in [0, 2)" / "views:
  // must be in [5, 1000]" / "image size 0x0: ..."; kFailedPrecondition
  // while a calibration runs or after Stop().
  Status Start(int camera, int views, cv::Size image_size);
  // One sampled frame (CV_8UC3 BGR or CV_8UC1 grey) of camera `camera`,
  // captured at t_ns. Ignored unless collecting that camera; a frame of
  // another size than Start's is counted as bad, one arriving while a
  // detection is pending or running as dropped. Returns at once.
  void Offer(int camera, const cv::Mat& image, int64_t t_ns);
  // Starts the calibration of the views kept so far on the worker.
  // kFailedPrecondition "calib run: 3 views kept, need at least 5" (or
  // "... not collecting" when idle, calibrating or done).
  Status Run();
  // Writes the done calibration to `path`, or to options.rig_path when
  // empty, and returns where it went (also "written" in the state).
  // kFailedPrecondition when not done or with no path; the writer's error
  // (naming the file) otherwise, the old file then untouched.
  Result<std::string> Accept(const std::string& path = "");
  // Back to idle; a running detection or calibration is thrown away when it
  // ends.
  void Discard();
  // The state as one JSON object (the console's "calib" field):
  //   {"state":"idle|collecting|ready|calibrating|done|failed","camera":0,
  //    "camera_name","kept","target","min_views" (Run needs that many),
  //    "still_frames","still_needed",
  //    "board":"9x6","board_found":bool,"corners":[[x,y],...] (the last
  //    detection's, image pixels),"image":{"width","height"},
  //    "frames":{"offered","detected","dropped","bad"},"detect_ms" (the last
  //    detection),"t_capture_ns" (the last detected frame's),
  //    "coverage":{"cols","rows","cells":[row-major counts]},
  //    "views":[{"name","corners"}],
  //    "result":{"rms_px","fx","fy","cx","cy","distortion":[..],"views",
  //              "rejected":[{"name","reason"}],"uncertainty_px" (worst
  //              cell), "uncertainty_mean_px","uncertainty_distance_m",
  //              "seconds"} or null,
  //    "error":"..." or null,"written":"path" or null}
  // camera and camera_name are null when idle.
  std::string StateJson() const;
  // PNG bytes of DrawCalibrationReport for the done calibration;
  // kFailedPrecondition "calib report: no calibration (state collecting)".
  Result<std::string> ReportPng() const;
  // Blocks until no frame is pending or being detected (tests; a console
  // need not call it).
  void WaitIdle();
  // Stops and joins the worker (a running calibration first finishes).
  // Idempotent; afterwards Offer is ignored and Start fails.
  void Stop();

 private:
  enum class State { kIdle, kCollecting, kReady, kCalibrating, kDone, kFailed };
  struct Outcome;  // a calibration's result, calib_desk.cc

  void WorkerLoop();
  void Detect(cv::Mat frame, int64_t t_ns, uint64_t generation, std::unique_lock<std::mutex>* lock);
  void Calibrate(std::vector<BoardObservation> views, cv::Size size, std::string camera_name,
                 uint64_t generation, std::unique_lock<std::mutex>* lock);
  static const char* StateName(State s);

  const CalibDeskOptions options_;
  mutable std::mutex mu_;
  std::condition_variable wake_;  // the worker: a frame, a job or stop
  std::condition_variable idle_;  // WaitIdle: the frame slot emptied
  std::thread worker_;
  bool stop_ = false;
  uint64_t generation_ = 0;  // bumped by Start and Discard: older work is stale

  State state_ = State::kIdle;
  int camera_ = -1;
  int target_ = 0;
  cv::Size image_size_;
  std::optional<LiveViewSelector> selector_;
  std::vector<int> coverage_;  // coverage_rows x coverage_cols
  // The one-frame slot and what the worker is doing.
  cv::Mat pending_;
  int64_t pending_t_ns_ = 0;
  bool detecting_ = false;
  bool run_requested_ = false;
  std::vector<BoardObservation> job_views_;  // Run's views, for the worker
  // The last detection.
  std::vector<cv::Point2f> corners_;
  bool board_found_ = false;
  double detect_ms_ = 0;
  int64_t t_capture_ns_ = 0;
  uint64_t offered_ = 0, detected_ = 0, dropped_ = 0, bad_ = 0;
  // The calibration.
  std::shared_ptr<const Outcome> outcome_;
  std::string error_, written_;
};

}  // namespace cvbar
