// CalibDesk: the state machine, the one-frame slot and the worker that
// detects boards and calibrates; the uncertainty of a one-camera result.
#include "server/console/calib_desk.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "calib/bundle_adjustment.h"
#include "calib/rig_uncertainty.h"
#include "server/base/json.h"

namespace cvbar {

struct CalibDesk::Outcome {
  CameraCalibration calibration;
  std::string camera_name;
  // Projection uncertainty over the image (rig_uncertainty.h), px; NaN when
  // it could not be taken (rational model, a failed adjustment).
  double uncertainty_worst_px = std::numeric_limits<double>::quiet_NaN();
  double uncertainty_mean_px = std::numeric_limits<double>::quiet_NaN();
  double seconds = 0;
};

namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// The worst and mean cell of the projection uncertainty map of a
// one-camera bundle adjustment of the kept views, started at the Zhang
// result (camera 0's pose is the gauge, so only the intrinsics and the
// board poses move: the same problem). False when it cannot be taken.
bool ProjectionUncertainty(const CameraCalibration& c, const std::vector<BoardObservation>& views,
                           const BoardSpec& board, double distance_m, double* worst_px,
                           double* mean_px) {
  if (c.distortion_coefficients.total() != 5) return false;  // Intrinsics9: 5 coefficients
  Eigen::Matrix3d K;
  Vector5d d;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) K(i, j) = c.camera_matrix.at<double>(i, j);
  for (int i = 0; i < 5; ++i) d(i) = c.distortion_coefficients.at<double>(i);
  BaBoard ba_board;
  for (const cv::Point3f& p : BoardObjectPoints(board))
    ba_board.corners.emplace_back(p.x, p.y, p.z);
  std::vector<Rigid3d> camera_from_board;
  std::vector<BaObservation> observations;
  for (const BoardObservation& v : views) {
    if (std::find(c.views.begin(), c.views.end(), v.name) == c.views.end()) continue;
    cv::Mat rvec, tvec;
    try {
      if (!cv::solvePnP(ObjectPointsOf(board, v), v.corners, c.camera_matrix,
                        c.distortion_coefficients, rvec, tvec))
        return false;
    } catch (const cv::Exception&) {
      return false;
    }
    Pose6 pose;
    for (int i = 0; i < 3; ++i) pose(i) = rvec.at<double>(i), pose(3 + i) = tvec.at<double>(i);
    BaObservation o{v.name, 0, static_cast<int>(camera_from_board.size()), v.ids, {}};
    if (o.ids.empty())
      for (size_t i = 0; i < v.corners.size(); ++i) o.ids.push_back(static_cast<int>(i));
    for (const cv::Point2f& p : v.corners) o.pixels.emplace_back(p.x, p.y);
    observations.push_back(std::move(o));
    camera_from_board.push_back(FromPose6(pose));
  }
  BaCamera camera{"camera", c.image_size, ToIntrinsics9(K, d), Rigid3d()};
  Result<BaResult> ba =
      BundleAdjust(ba_board, {camera}, camera_from_board, observations, BaOptions{});
  if (!ba.ok() || ba->covariance.size() == 0) return false;
  const cv::Mat map = ProjectionUncertaintyMap(*ba, 0, distance_m, 32);
  double lo, hi;
  cv::minMaxLoc(map, &lo, &hi);
  *worst_px = hi;
  *mean_px = cv::mean(map)[0];
  return std::isfinite(hi) && hi > 0;
}

}  // namespace

Status CalibDeskOptions::Check() const {
  if (Status st = board.Check(); !st.ok()) return InvalidArgument("calib.board: " + st.message());
  if (views.still_frames < 1) return InvalidArgument("calib.views.still_frames: must be >= 1");
  if (!(views.still_px > 0)) return InvalidArgument("calib.views.still_px: must be > 0");
  if (!(views.min_motion_px >= 0))
    return InvalidArgument("calib.views.min_motion_px: must be >= 0");
  CameraCalibrationOptions c = calibration;
  c.board = board;
  if (Status st = c.Check(); !st.ok()) return InvalidArgument("calib.calibration: " + st.message());
  if (coverage_cols < 1 || coverage_cols > 64 || coverage_rows < 1 || coverage_rows > 64)
    return InvalidArgument("calib.coverage_cols, coverage_rows: must be in [1, 64]");
  if (!(uncertainty_distance_m > 0))
    return InvalidArgument("calib.uncertainty_distance_m: must be > 0");
  return OkStatus();
}

CalibDesk::CalibDesk(CalibDeskOptions options) : options_(std::move(options)) {
  CVBAR_CHECK(options_.Check().ok());
  worker_ = std::thread([this] { WorkerLoop(); });
}

CalibDesk::~CalibDesk() { Stop(); }

void CalibDesk::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  wake_.notify_all();
  if (worker_.joinable()) worker_.join();
}

const char* CalibDesk::StateName(State s) {
  switch (s) {
    case State::kIdle:
      return "idle";
    case State::kCollecting:
      return "collecting";
    case State::kReady:
      return "ready";
    case State::kCalibrating:
      return "calibrating";
    case State::kDone:
      return "done";
    case State::kFailed:
      return "failed";
  }
  return "idle";
}

Status CalibDesk::Start(int camera, int views, cv::Size image_size) {
  const int n_cameras = static_cast<int>(options_.cameras.size());
  if (camera < 0 || camera >= n_cameras)
    return InvalidArgument("calib start: camera " + std::to_string(camera) + ": must be in [0, " +
                           std::to_string(n_cameras) + ")");
  const int min_views = options_.calibration.min_views;
  if (views < min_views || views > 1000)
    return InvalidArgument("calib start: views " + std::to_string(views) + ": must be in [" +
                           std::to_string(min_views) + ", 1000]");
  if (image_size.width < 16 || image_size.height < 16 || image_size.width > 16384 ||
      image_size.height > 16384)
    return InvalidArgument("calib start: image size " + std::to_string(image_size.width) + "x" +
                           std::to_string(image_size.height) + ": must be in [16, 16384] px");
  std::lock_guard<std::mutex> lock(mu_);
  if (stop_) return FailedPrecondition("calib start: the desk is stopped");
  if (state_ == State::kCalibrating)
    return FailedPrecondition("calib start: a calibration is running (discard it first)");
  ++generation_;
  state_ = State::kCollecting;
  camera_ = camera;
  target_ = views;
  image_size_ = image_size;
  LiveViewOptions lo = options_.views;
  lo.views = views;
  selector_.emplace(lo);
  coverage_.assign(static_cast<size_t>(options_.coverage_cols * options_.coverage_rows), 0);
  pending_.release();
  corners_.clear();
  board_found_ = false;
  detect_ms_ = 0;
  t_capture_ns_ = 0;
  offered_ = detected_ = dropped_ = bad_ = 0;
  outcome_.reset();
  error_.clear();
  written_.clear();
  return OkStatus();
}

void CalibDesk::Offer(int camera, const cv::Mat& image, int64_t t_ns) {
  std::lock_guard<std::mutex> lock(mu_);
  if (stop_ || state_ != State::kCollecting || camera != camera_) return;
  ++offered_;
  if (image.size() != image_size_ || (image.type() != CV_8UC3 && image.type() != CV_8UC1)) {
    ++bad_;
    return;
  }
  if (!pending_.empty() || detecting_) {
    ++dropped_;
    return;
  }
  image.copyTo(pending_);
  pending_t_ns_ = t_ns;
  wake_.notify_all();
}

Status CalibDesk::Run() {
  std::lock_guard<std::mutex> lock(mu_);
  if (stop_) return FailedPrecondition("calib run: the desk is stopped");
  if (state_ != State::kCollecting && state_ != State::kReady)
    return FailedPrecondition(std::string("calib run: not collecting (state ") + StateName(state_) +
                              ")");
  const int kept = static_cast<int>(selector_->kept().size());
  if (kept < options_.calibration.min_views)
    return FailedPrecondition("calib run: " + std::to_string(kept) + " views kept, need at least " +
                              std::to_string(options_.calibration.min_views));
  state_ = State::kCalibrating;
  run_requested_ = true;
  job_views_ = selector_->kept();
  pending_.release();
  wake_.notify_all();
  return OkStatus();
}

Result<std::string> CalibDesk::Accept(const std::string& path) {
  std::shared_ptr<const Outcome> outcome;
  std::string target = path;
  uint64_t generation;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (state_ != State::kDone || !outcome_)
      return FailedPrecondition(std::string("calib accept: no calibration (state ") +
                                StateName(state_) + ")");
    outcome = outcome_;
    generation = generation_;
    if (target.empty()) {
      target = options_.rig_path;
      const std::string key = "{camera}";
      for (size_t at; (at = target.find(key)) != std::string::npos;)
        target.replace(at, key.size(), outcome->camera_name);
    }
  }
  if (target.empty()) return FailedPrecondition("calib accept: no path given and no rig_path set");
  // The write (fsyncs) runs outside the lock: Offer and StateJson go on.
  CVBAR_RETURN_IF_ERROR(WriteCameraCalibration(outcome->calibration, target));
  std::lock_guard<std::mutex> lock(mu_);
  if (generation_ == generation) written_ = target;
  return target;
}

void CalibDesk::Discard() {
  std::lock_guard<std::mutex> lock(mu_);
  ++generation_;
  state_ = State::kIdle;
  camera_ = -1;
  run_requested_ = false;
  job_views_.clear();
  selector_.reset();
  coverage_.clear();
  pending_.release();
  corners_.clear();
  board_found_ = false;
  outcome_.reset();
  error_.clear();
  written_.clear();
}

void CalibDesk::WaitIdle() {
  std::unique_lock<std::mutex> lock(mu_);
  idle_.wait(lock, [this] { return stop_ || (pending_.empty() && !detecting_); });
}

void CalibDesk::WorkerLoop() {
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    wake_.wait(lock, [this] { return stop_ || run_requested_ || !pending_.empty(); });
    if (run_requested_) {
      run_requested_ = false;
      Calibrate(std::move(job_views_), image_size_, options_.cameras[static_cast<size_t>(camera_)],
                generation_, &lock);
      job_views_.clear();
    } else if (!pending_.empty()) {
      cv::Mat frame = std::move(pending_);
      pending_ = cv::Mat();
      detecting_ = true;
      Detect(std::move(frame), pending_t_ns_, generation_, &lock);
      detecting_ = false;
      idle_.notify_all();
    } else if (stop_) {
      break;
    }
  }
  idle_.notify_all();
}

void CalibDesk::Detect(cv::Mat frame, int64_t t_ns, uint64_t generation,
                       std::unique_lock<std::mutex>* lock) {
  lock->unlock();
  const auto start = Clock::now();
  Result<BoardObservation> found = DetectBoardView(frame, options_.board, "frame");
  const double ms = 1e3 * SecondsSince(start);
  lock->lock();
  if (generation != generation_ || state_ != State::kCollecting) return;  // stale
  ++detected_;
  detect_ms_ = ms;
  t_capture_ns_ = t_ns;
  BoardObservation detection = found.ok() ? std::move(*found) : BoardObservation{};
  board_found_ = found.ok();
  corners_ = detection.corners;
  if (selector_->Offer(detection, options_.cameras[static_cast<size_t>(camera_)])) {
    const BoardObservation& kept = selector_->kept().back();
    for (const cv::Point2f& p : kept.corners) {
      const int col = std::clamp(static_cast<int>(p.x * options_.coverage_cols / image_size_.width),
                                 0, options_.coverage_cols - 1);
      const int row =
          std::clamp(static_cast<int>(p.y * options_.coverage_rows / image_size_.height), 0,
                     options_.coverage_rows - 1);
      ++coverage_[static_cast<size_t>(row * options_.coverage_cols + col)];
    }
    if (selector_->done()) state_ = State::kReady;
  }
}

void CalibDesk::Calibrate(std::vector<BoardObservation> views, cv::Size size,
                          std::string camera_name, uint64_t generation,
                          std::unique_lock<std::mutex>* lock) {
  lock->unlock();
  const auto start = Clock::now();
  CameraCalibrationOptions co = options_.calibration;
  co.board = options_.board;
  Result<CameraCalibration> c = CalibrateCameraViews(views, size, co);
  auto outcome = std::make_shared<Outcome>();
  if (c.ok()) {
    outcome->calibration = std::move(*c);
    outcome->camera_name = std::move(camera_name);
    ProjectionUncertainty(outcome->calibration, views, options_.board,
                          options_.uncertainty_distance_m, &outcome->uncertainty_worst_px,
                          &outcome->uncertainty_mean_px);
  }
  outcome->seconds = SecondsSince(start);
  lock->lock();
  if (generation != generation_ || state_ != State::kCalibrating) return;  // discarded
  if (c.ok()) {
    outcome_ = std::move(outcome);
    state_ = State::kDone;
  } else {
    error_ = c.status().message();
    state_ = State::kFailed;
  }
}

std::string CalibDesk::StateJson() const {
  std::lock_guard<std::mutex> lock(mu_);
  JsonWriter w;
  w.BeginObject().Key("state").String(StateName(state_));
  if (camera_ >= 0) {
    w.Key("camera").Int(camera_);
    w.Key("camera_name").String(options_.cameras[static_cast<size_t>(camera_)]);
  } else {
    w.Key("camera").Null().Key("camera_name").Null();
  }
  const int kept = selector_ ? static_cast<int>(selector_->kept().size()) : 0;
  w.Key("kept").Int(kept).Key("target").Int(target_);
  w.Key("min_views").Int(options_.calibration.min_views);
  w.Key("still_frames").Int(selector_ ? selector_->still_frames() : 0);
  w.Key("still_needed").Int(options_.views.still_frames);
  w.Key("board").String(options_.board.Text()).Key("board_found").Bool(board_found_);
  w.Key("corners").BeginArray();
  for (const cv::Point2f& p : corners_)
    w.BeginArray().Double(p.x, "%.2f").Double(p.y, "%.2f").EndArray();
  w.EndArray();
  w.Key("image").BeginObject().Key("width").Int(image_size_.width);
  w.Key("height").Int(image_size_.height).EndObject();
  w.Key("frames").BeginObject().Key("offered").Uint(offered_).Key("detected").Uint(detected_);
  w.Key("dropped").Uint(dropped_).Key("bad").Uint(bad_).EndObject();
  w.Key("detect_ms").Double(detect_ms_, "%.2f").Key("t_capture_ns").Int(t_capture_ns_);
  w.Key("coverage").BeginObject().Key("cols").Int(options_.coverage_cols);
  w.Key("rows").Int(options_.coverage_rows).Key("cells").BeginArray();
  for (int n : coverage_) w.Int(n);
  w.EndArray().EndObject();
  w.Key("views").BeginArray();
  if (selector_) {
    for (const BoardObservation& v : selector_->kept()) {
      w.BeginObject().Key("name").String(v.name);
      w.Key("corners").Int(static_cast<int64_t>(v.corners.size())).EndObject();
    }
  }
  w.EndArray();
  w.Key("result");
  if (outcome_) {
    const CameraCalibration& c = outcome_->calibration;
    const cv::Mat& K = c.camera_matrix;
    w.BeginObject().Key("rms_px").Double(c.rms, "%.4f");
    w.Key("fx").Double(K.at<double>(0, 0), "%.3f").Key("fy").Double(K.at<double>(1, 1), "%.3f");
    w.Key("cx").Double(K.at<double>(0, 2), "%.3f").Key("cy").Double(K.at<double>(1, 2), "%.3f");
    w.Key("distortion").BeginArray();
    for (size_t k = 0; k < c.distortion_coefficients.total(); ++k)
      w.Double(c.distortion_coefficients.at<double>(static_cast<int>(k)), "%.6f");
    w.EndArray().Key("views").Int(static_cast<int64_t>(c.views.size()));
    w.Key("rejected").BeginArray();
    for (const RejectedView& r : c.rejected)
      w.BeginObject().Key("name").String(r.name).Key("reason").String(r.reason).EndObject();
    w.EndArray();
    w.Key("uncertainty_px").Double(outcome_->uncertainty_worst_px, "%.4f");
    w.Key("uncertainty_mean_px").Double(outcome_->uncertainty_mean_px, "%.4f");
    w.Key("uncertainty_distance_m").Double(options_.uncertainty_distance_m, "%.3f");
    w.Key("seconds").Double(outcome_->seconds, "%.3f").EndObject();
  } else {
    w.Null();
  }
  for (const auto& [key, text] : {std::pair{"error", &error_}, std::pair{"written", &written_}}) {
    w.Key(key);
    if (text->empty()) {
      w.Null();
    } else {
      w.String(*text);
    }
  }
  w.EndObject();
  return w.str();
}

Result<std::string> CalibDesk::ReportPng() const {
  std::shared_ptr<const Outcome> outcome;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!outcome_)
      return FailedPrecondition(std::string("calib report: no calibration (state ") +
                                StateName(state_) + ")");
    outcome = outcome_;
  }
  std::vector<uchar> png;
  try {
    if (!cv::imencode(".png", DrawCalibrationReport(outcome->calibration), png))
      return Internal("calib report: cannot encode the PNG");
  } catch (const cv::Exception& e) {
    return Internal(std::string("calib report: cannot encode the PNG: ") + e.what());
  }
  return std::string(reinterpret_cast<const char*>(png.data()), png.size());
}

}  // namespace cvbar
